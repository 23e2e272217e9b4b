//! Annotation interchange: ELAN EAF 3.0, Praat TextGrid (long format), CSV and JSON lines,
//! and (import only) the simulator's truth.
//!
//! Export writes the primary narration of every interval on a `narration` tier (intervals
//! that overlap an earlier one go to `narration 2`, `narration 3`, ... since a tier cannot
//! hold overlapping annotations), further paraphrases on `paraphrase 2`, ..., and the class
//! on a `class` tier — in EAF a controlled vocabulary of the taxonomy's classes referenced
//! by `CVE_REF`. Import reads the same layout back (EAF times honour `TIME_ORIGIN`).

pub mod eaf;
pub mod table;
pub mod textgrid;
pub mod tiers;
pub mod truth;

use crate::{Error, FormatError, Result};
use narrated_dataset::truth::Truth;
use narrated_dataset::{AnnotatedInterval, SessionDir};
use std::path::Path;
use tiers::TierChoice;

/// The formats intervals are imported from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImportFormat {
    /// ELAN EAF 3.0 (own layout or another tool's tiers).
    Eaf,
    /// Praat TextGrid, long or short text format, UTF-8 or UTF-16.
    TextGrid,
    /// `id,start_s,end_s,class,narration,paraphrases`.
    Csv,
    /// One `AnnotatedInterval` per line.
    JsonLines,
    /// The simulator's `truth.json`, through the session's `sync.json`.
    Truth,
}

/// Reads the intervals of `path` in `format` for the session `dir` (whose clock a truth
/// file is mapped onto); `author` tags the narrations, `choice` names foreign tiers.
pub fn import(
    path: &Path,
    format: ImportFormat,
    dir: &SessionDir,
    author: &str,
    choice: &TierChoice,
) -> Result<Vec<AnnotatedInterval>> {
    let bytes = fs_err::read(path)?;
    let located = |source: FormatError| Error::Format {
        path: path.to_owned(),
        source,
    };
    let text = || {
        std::str::from_utf8(&bytes).map_err(|e| {
            located(FormatError::byte(
                e.valid_up_to() as u64,
                "not UTF-8".to_owned(),
            ))
        })
    };
    match format {
        ImportFormat::Eaf => eaf::read(text()?, author, choice).map_err(located),
        ImportFormat::TextGrid => textgrid::decode(&bytes)
            .and_then(|t| textgrid::read(&t, author, choice))
            .map_err(located),
        ImportFormat::Csv => table::read_csv(text()?, author).map_err(located),
        ImportFormat::JsonLines => table::read_jsonl(text()?).map_err(located),
        ImportFormat::Truth => {
            let sync = dir.require_sync("the truth import maps its times through it")?;
            let truth = Truth::parse(text()?, path)?;
            truth::read(&truth, &sync, author).map_err(|source| Error::Truth {
                path: path.to_owned(),
                source,
            })
        }
    }
}

/// Assigns each interval (sorted by start) to the first lane where it overlaps nothing.
pub(crate) fn lanes(intervals: &[&AnnotatedInterval]) -> Vec<usize> {
    let mut ends: Vec<i64> = Vec::new();
    intervals
        .iter()
        .map(|iv| {
            let lane = ends
                .iter()
                .position(|e| *e <= iv.interval.start.ns())
                .unwrap_or(ends.len());
            if lane == ends.len() {
                ends.push(iv.interval.end.ns());
            } else {
                ends[lane] = iv.interval.end.ns();
            }
            lane
        })
        .collect()
}

/// The tier name of narration lane `lane`.
pub(crate) fn narration_tier(lane: usize) -> String {
    if lane == 0 {
        "narration".into()
    } else {
        format!("narration {}", lane + 1)
    }
}
