//! What a run reads: the split's timelines and narrated events, the held-out classes
//! removed, and the training events' memory.

use super::TrainOptions;
use super::run::RunConfig;
use crate::narrator::events::{CaptionEvent, caption_events, has_evidence, read_narrations};
use crate::narrator::hand::arm_activity;
use crate::narrator::memory::{MEMORY_FILE, Memory, Reading};
use crate::segmenter::data::Timelines;
use crate::segmenter::train::{Parts, split_parts};
use crate::split::SplitSpec;
use crate::{Error, Result};
use narrated_dataset::Taxonomy;
use std::collections::BTreeSet;
use std::path::Path;

/// The data of a run: timelines, taxonomy, the events of each part and their positions.
pub(super) struct Data {
    pub(super) timelines: Timelines,
    /// The export's taxonomy (`SHARDS/taxonomy.toml`; the shipped one where absent).
    pub(super) taxonomy: Taxonomy,
    pub(super) parts: [Vec<CaptionEvent>; 3],
    /// The split's sessions.
    pub(super) split: Parts,
    pub(super) positions: BTreeSet<String>,
    /// Classes held out of training and validation.
    pub(super) held_out: Vec<String>,
}

/// What a run's events are read from: the fields of [`TrainOptions`] that [`load_data`]
/// reads (also what `narrated eval tokens` is given, [`super::evidence`]).
#[derive(Clone, Copy, Debug)]
pub(super) struct Source<'a> {
    pub(super) tokens: &'a Path,
    pub(super) shards: &'a Path,
    pub(super) split: &'a SplitSpec,
    pub(super) positions: Option<&'a BTreeSet<String>>,
    pub(super) taxonomy: Option<&'a Path>,
    pub(super) held_out: &'a [String],
    /// Most chunks an event reads: an event with no token among them has no evidence.
    pub(super) max_chunks: usize,
}

impl TrainOptions {
    pub(super) fn source(&self) -> Source<'_> {
        Source {
            tokens: &self.tokens,
            shards: &self.shards,
            split: &self.split,
            positions: self.positions.as_ref(),
            taxonomy: self.taxonomy.as_deref(),
            held_out: &self.held_out,
            max_chunks: self.config.max_chunks,
        }
    }
}

pub(super) fn load_data(opts: &Source<'_>) -> Result<Data> {
    let mut timelines = Timelines::load(opts.tokens, Some(opts.shards), opts.positions)?;
    let parts = split_parts(&mut timelines, opts.split)?;
    let taxonomy_file = opts.shards.join("taxonomy.toml");
    let exported = if taxonomy_file.exists() {
        Taxonomy::load(&taxonomy_file)?
    } else {
        Taxonomy::default_v1()
    };
    let taxonomy = match opts.taxonomy {
        None => exported,
        Some(file) => {
            let own = Taxonomy::load(file)?;
            same_classes(&exported, &own, file)?;
            own
        }
    };
    hold_out(&mut timelines, &parts, &taxonomy, opts.held_out)?;
    let narrations = read_narrations(opts.shards)?;
    let (chunk_s, max_chunks) = (timelines.meta.chunk_s, opts.max_chunks);
    let events = |which: &[usize]| -> Vec<CaptionEvent> {
        caption_events(&timelines.sessions, which, &narrations, &timelines.classes)
            .into_iter()
            .filter(|e| has_evidence(&timelines.sessions[e.session], e, chunk_s, max_chunks))
            .collect()
    };
    let parts_events = [
        events(&parts.train),
        events(&parts.validation),
        events(&parts.test),
    ];
    for (name, list) in [
        ("training", &parts_events[0]),
        ("validation", &parts_events[1]),
    ] {
        if list.is_empty() {
            return Err(Error::Invalid(format!(
                "split {}: no narrated {name} interval with sensor tokens; stage 3 learns \
                 from the narrations of the export's intervals",
                opts.split
            )));
        }
    }
    let positions = parts
        .train
        .iter()
        .flat_map(|&i| {
            timelines.sessions[i]
                .tracks
                .iter()
                .map(|t| t.position.clone())
        })
        .collect();
    Ok(Data {
        timelines,
        taxonomy,
        parts: parts_events,
        split: parts,
        positions,
        held_out: opts.held_out.to_vec(),
    })
}

/// A closed-set view's taxonomy (`file`) must class as the export does: the same keys
/// under the same ids and the same fallback, so that the intervals' class ids read the
/// same in both; only the synonyms may differ.
pub(super) fn same_classes(exported: &Taxonomy, own: &Taxonomy, file: &Path) -> Result<()> {
    let keys = |t: &Taxonomy| {
        t.classes()
            .iter()
            .map(|c| c.key.clone())
            .collect::<Vec<_>>()
    };
    let (ours, theirs) = (keys(exported), keys(own));
    let differs = if ours.len() == theirs.len() {
        ours.iter()
            .zip(&theirs)
            .enumerate()
            .find(|(_, (a, b))| a != b)
            .map(|(id, (a, b))| format!("class {id} is `{b}`, the export's is `{a}`"))
    } else {
        Some(format!(
            "{} classes, the export has {}",
            theirs.len(),
            ours.len()
        ))
    }
    .or_else(|| {
        (exported.fallback().key != own.fallback().key).then(|| {
            format!(
                "fallback `{}`, the export's is `{}`",
                own.fallback().key,
                exported.fallback().key
            )
        })
    });
    match differs {
        None => Ok(()),
        Some(d) => Err(Error::Model {
            path: file.to_owned(),
            message: format!(
                "{d}: the closed-set view's taxonomy keeps the export's classes and changes \
                 only synonyms"
            ),
        }),
    }
}

/// Removes the intervals of the `held_out` classes from the training and validation
/// sessions (the release's held-out-classes split); the test sessions keep theirs.
pub(super) fn hold_out(
    timelines: &mut Timelines,
    parts: &Parts,
    taxonomy: &Taxonomy,
    held_out: &[String],
) -> Result<()> {
    let mut ids = Vec::with_capacity(held_out.len());
    for key in held_out {
        if taxonomy.id_of(key).is_none() || key == &taxonomy.fallback().key {
            return Err(Error::Invalid(format!(
                "held-out class `{key}`: not a class of the taxonomy other than its fallback \
                 `{}` (classes: {})",
                taxonomy.fallback().key,
                taxonomy
                    .classes()
                    .iter()
                    .map(|c| c.key.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        ids.extend(timelines.classes.iter().position(|c| c == key));
    }
    for &s in parts.train.iter().chain(&parts.validation) {
        timelines.sessions[s]
            .events
            .retain(|e| e.class.is_none_or(|c| !ids.contains(&c)));
    }
    Ok(())
}

/// The training events' memory ([`crate::narrator::memory`]), written to `RUN/memory.json`
/// (what `narrated narrate` recalls from).
pub(super) fn memory(data: &Data, run: &RunConfig, shards: &Path, out: &Path) -> Result<Memory> {
    let reading = Reading {
        codebook: run.codebook,
        chunk_s: run.chunk_s,
        max_chunks: run.narrator.max_chunks,
    };
    let memory = Memory::build(
        &data.timelines.sessions,
        &data.parts[0],
        reading,
        run.narrator.recall.length_weight,
        run.narrator.recall.kernel,
    )
    .with_mirror(run.narrator.recall.mirror);
    let memory = gated(memory, run.narrator.recall.hand, shards)?;
    memory.save(&out.join(MEMORY_FILE))?;
    Ok(memory)
}

/// `memory` with the handedness gate when `on`, every session's arm activity read from
/// the export at `shards` (the training sessions' for the entries, the others' for the
/// events asked about).
pub(super) fn gated(memory: Memory, on: bool, shards: &Path) -> Result<Memory> {
    if !on {
        return Ok(memory);
    }
    let memory = memory.with_hand(&arm_activity(shards)?);
    tracing::info!(
        "handedness gate: arms swapped in the left-dominant sessions {}",
        memory.swapped_sessions().join(", ")
    );
    Ok(memory)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// UCI HAPT's mapping file (`examples/hapt/taxonomy.toml`).
    fn hapt() -> (Taxonomy, std::path::PathBuf) {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/hapt/taxonomy.toml");
        (Taxonomy::load(&file).unwrap(), file)
    }

    #[test]
    fn hapts_mapping_file_classes_its_names_as_the_converter_does() {
        let (taxonomy, file) = hapt();
        same_classes(&Taxonomy::default_v1(), &taxonomy, &file).unwrap();
        // examples/hapt/convert.py: NAMES (lower case, spaces) and CLASSES.
        let expected = [
            ("walking", "walk"),
            ("walking upstairs", "walk"),
            ("walking downstairs", "walk"),
            ("sitting", "sit"),
            ("standing", "stand"),
            ("laying", "lie"),
            ("stand to sit", "other"),
            ("sit to stand", "other"),
            ("sit to lie", "other"),
            ("lie to sit", "other"),
            ("stand to lie", "other"),
            ("lie to stand", "other"),
        ];
        for (name, class) in expected {
            let m = taxonomy.map_narration(name);
            assert_eq!(
                taxonomy.classes()[usize::from(m.class_id)].key,
                class,
                "{name}"
            );
            assert!(!m.needs_review, "{name}");
        }
        // The default rules class seven of the twelve otherwise: the reason for the file.
        let default = Taxonomy::default_v1();
        let differ = expected
            .iter()
            .filter(|(name, class)| {
                default.classes()[usize::from(default.map_narration(name).class_id)].key != *class
            })
            .count();
        assert_eq!(differ, 7);
    }

    #[test]
    fn a_mapping_file_with_other_classes_is_refused_naming_the_class() {
        let (hapt, file) = hapt();
        let edited = hapt
            .edited(&narrated_dataset::TaxonomyEdit::RenameClass {
                from: "lie".into(),
                to: "rest".into(),
            })
            .unwrap();
        let e = same_classes(&hapt, &edited, &file).unwrap_err().to_string();
        assert!(
            e.contains("taxonomy.toml") && e.contains("class 8 is `rest`, the export's is `lie`"),
            "{e}"
        );
    }
}
