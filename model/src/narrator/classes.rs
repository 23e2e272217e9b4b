//! The closed-set view of a caption: its class among the taxonomy's (23 by default).
//!
//! First the taxonomy's own rules — the head verb through its lemmas and synonyms,
//! exactly as `narrated taxonomy` maps an annotator's narration — and where they find
//! nothing, the class whose description is nearest the caption by sentence embedding
//! (all-MiniLM-L6-v2, cosine), when an encoder is given. Both steps are deterministic
//! (no sampling, ties to the lower class id), so a caption always maps to one class.

use crate::{Error, Result};
use narrated_dataset::Taxonomy;
use narrated_eval::text::{TextEncoder, cosine};
use serde::{Deserialize, Serialize};

/// How a caption's class was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClassFrom {
    /// The taxonomy's verb rules.
    Rules,
    /// The nearest class description by sentence embedding.
    Embedding,
    /// Neither: the taxonomy's fallback class (no encoder was given).
    Fallback,
}

/// A caption's class.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaptionClass {
    /// The class key.
    pub key: String,
    /// How it was found.
    pub from: ClassFrom,
}

/// Maps captions to classes.
pub struct ClassMapper<'a> {
    taxonomy: &'a Taxonomy,
    encoder: Option<(&'a TextEncoder, Vec<Vec<f32>>)>,
}

impl<'a> ClassMapper<'a> {
    /// A mapper over `taxonomy`; with `encoder`, the class descriptions are embedded once.
    pub fn new(taxonomy: &'a Taxonomy, encoder: Option<&'a TextEncoder>) -> Result<Self> {
        let encoder = encoder
            .map(|e| -> Result<_> {
                let vectors = taxonomy
                    .classes()
                    .iter()
                    .map(|c| e.embed(&c.description))
                    .collect::<std::result::Result<Vec<_>, _>>()
                    .map_err(|err| {
                        Error::Invalid(format!("embedding class descriptions: {err}"))
                    })?;
                Ok((e, vectors))
            })
            .transpose()?;
        Ok(Self { taxonomy, encoder })
    }

    /// The class of `caption`.
    pub fn map(&self, caption: &str) -> Result<CaptionClass> {
        let m = self.taxonomy.map_narration(caption);
        let key_of = |id: u16| {
            self.taxonomy
                .class(id)
                .map_or_else(|| self.taxonomy.fallback().key.clone(), |c| c.key.clone())
        };
        if !m.needs_review {
            return Ok(CaptionClass {
                key: key_of(m.class_id),
                from: ClassFrom::Rules,
            });
        }
        let Some((encoder, vectors)) = &self.encoder else {
            return Ok(CaptionClass {
                key: self.taxonomy.fallback().key.clone(),
                from: ClassFrom::Fallback,
            });
        };
        let v = encoder
            .embed(caption)
            .map_err(|e| Error::Invalid(format!("embedding `{caption}`: {e}")))?;
        let mut best = (0usize, f32::NEG_INFINITY);
        for (i, c) in vectors.iter().enumerate() {
            let s = cosine(&v, c);
            if s > best.1 {
                best = (i, s);
            }
        }
        Ok(CaptionClass {
            key: self.taxonomy.classes()[best.0].key.clone(),
            from: ClassFrom::Embedding,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_first_then_the_fallback_without_an_encoder() {
        let t = Taxonomy::default_v1();
        let m = ClassMapper::new(&t, None).unwrap();
        let walk = m.map("strolling over to the table").unwrap();
        assert_eq!((walk.key.as_str(), walk.from), ("walk", ClassFrom::Rules));
        let none = m.map("the head, chest, pelvis").unwrap();
        assert_eq!(none.from, ClassFrom::Fallback);
        assert_eq!(none.key, t.fallback().key);
        assert_eq!(
            m.map("strolling over to the table").unwrap(),
            walk,
            "deterministic"
        );
    }
}
