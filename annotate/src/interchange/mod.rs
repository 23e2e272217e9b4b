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

use narrated_dataset::AnnotatedInterval;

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
