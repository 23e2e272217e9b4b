//! Mapping edits (the taxonomy's classes and verb synonyms changed in the editor):
//! previewed over every interval before they are accepted, then one journaled step.

use super::journal::{Kind, Put, TaxonomySwap};
use super::{Editor, Result};
use narrated_dataset::{Taxonomy, TaxonomyEdit};

/// What a mapping edit would do, shown before it is accepted.
#[derive(Clone, Debug, PartialEq)]
pub struct MappingPreview {
    /// The edit.
    pub edit: TaxonomyEdit,
    /// The taxonomy after it (version bumped).
    pub taxonomy: Taxonomy,
    /// Every interval whose class would change: id, old class, new class (roots follow
    /// the new mapping too, also on intervals classed by hand).
    pub changes: Vec<(u64, Option<String>, Option<String>)>,
    ops: Vec<Put>,
}

impl Editor {
    /// What `edit` would change: the new taxonomy and every interval (not set by hand)
    /// whose root or class its primary narration would now map to differently.
    pub fn preview_mapping(&self, edit: &TaxonomyEdit) -> Result<MappingPreview> {
        let taxonomy = self.taxonomy.edited(edit)?;
        let mut ops = Vec::new();
        let mut changes = Vec::new();
        for iv in &self.intervals {
            let mut after = iv.clone();
            if let Some(n) = iv.narrations.first() {
                let m = taxonomy.map_narration(&n.text);
                after.root.clone_from(&m.root);
                if !iv.class_override {
                    after.class_key = taxonomy.class(m.class_id).map(|c| c.key.clone());
                }
            }
            if let TaxonomyEdit::RenameClass { from, to } = edit
                && iv.class_key.as_deref() == Some(from.as_str())
            {
                after.class_key = Some(to.clone()); // hand-set classes follow a rename too
            }
            if after.class_key != iv.class_key {
                changes.push((iv.id, iv.class_key.clone(), after.class_key.clone()));
            }
            if after != *iv {
                ops.push(Put {
                    before: Some(iv.clone()),
                    after: Some(after),
                });
            }
        }
        Ok(MappingPreview {
            edit: edit.clone(),
            taxonomy,
            changes,
            ops,
        })
    }

    /// Accepts a previewed mapping edit: the taxonomy and the interval changes, one
    /// journaled, undoable step.
    pub fn apply_mapping(&mut self, preview: MappingPreview) -> Result<u64> {
        let swap = TaxonomySwap {
            before: self.taxonomy.to_toml_string(),
            after: preview.taxonomy.to_toml_string(),
        };
        self.commit("mapping", (Kind::Edit, None), preview.ops, Some(swap))
    }
}
