//! Sensor → text retrieval for a captioner (paper Appendix A.2): each event's generated
//! caption, embedded by the sentence encoder, ranks every description of the part's
//! **candidate pool** by cosine similarity; Hit@1/5, MRR and nDCG@5 score the ranks of the
//! event's own expert descriptions.
//!
//! The pool is built the way the release builds a fold's (`narrated_release::splits`):
//! the sorted unique normalized descriptions (`normalize_description`: lower-case,
//! punctuation removed, whitespace collapsed) of the expert narrations of *every* event
//! of the part, whichever subset is captioned. The paper's `f(x_i)` is "the sensor-event
//! encoder"; a generative model's event representation is its caption, so `f` is the
//! text encoder applied to the caption — the representation every row of the table
//! shares, whatever produced the caption.

use super::events::CaptionEvent;
use crate::{Error, Result};
use narrated_dataset::normalize_description;
use narrated_eval::metrics::retrieval::{self, RetrievalQuery, RetrievalReport};
use narrated_eval::text::{TextEncoder, cosine};
use std::collections::BTreeSet;

/// The candidate pool of `part`: its events' normalized descriptions, sorted, unique.
#[must_use]
pub fn candidate_pool(part: &[CaptionEvent]) -> Vec<String> {
    part.iter()
        .flat_map(|e| e.references.iter().map(|r| normalize_description(r)))
        .filter(|d| !d.is_empty())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect()
}

/// Retrieval of `captions` (one per event of `events`) against `pool`; `None` when the
/// pool is empty.
pub fn retrieval(
    encoder: &TextEncoder,
    pool: &[String],
    events: &[CaptionEvent],
    captions: &[String],
) -> Result<Option<RetrievalReport>> {
    if pool.is_empty() {
        return Ok(None);
    }
    let embed = |t: &str| {
        encoder
            .embed(t)
            .map_err(|e| Error::Invalid(format!("retrieval: embedding {t:?}: {e}")))
    };
    let candidates: Vec<Vec<f32>> = pool.iter().map(|d| embed(d)).collect::<Result<_>>()?;
    let mut queries = Vec::with_capacity(events.len());
    for (e, caption) in events.iter().zip(captions) {
        let x = embed(caption)?;
        let relevant: BTreeSet<usize> = e
            .references
            .iter()
            .filter_map(|r| pool.binary_search(&normalize_description(r)).ok())
            .collect();
        queries.push(RetrievalQuery {
            scores: candidates
                .iter()
                .map(|c| f64::from(cosine(&x, c)))
                .collect(),
            relevant: relevant.into_iter().collect(),
        });
    }
    retrieval::evaluate(&queries, pool.len())
        .map(Some)
        .map_err(|e| Error::Invalid(format!("retrieval: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(refs: &[&str]) -> CaptionEvent {
        CaptionEvent {
            session: 0,
            start_s: 0.0,
            end_s: 1.0,
            references: refs.iter().map(|r| (*r).to_owned()).collect(),
            class: None,
        }
    }

    #[test]
    fn the_pool_is_the_parts_unique_normalized_descriptions() {
        let part = [
            event(&["Walking to the door.", "walking  to the door"]),
            event(&["sitting down", ""]),
            event(&["walking to the door"]),
        ];
        assert_eq!(
            candidate_pool(&part),
            ["sitting down", "walking to the door"]
        );
    }
}
