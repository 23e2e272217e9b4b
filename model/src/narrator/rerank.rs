//! Reranked decoding (`--decoding rerank`): each event's recalled captions, those of the
//! training events whose tokens look most like its own ([`super::memory`]), scored by the
//! trained model — the mean negative log-likelihood per token of each candidate after
//! the event's sensors and prompt ([`Narrator::caption_nll`]) — and the most likely one
//! said.
//!
//! Why: with the retrieval-augmented prompt the greedy captioner copies a recalled caption
//! most of the time, and where it departs from the nearest one it is wrong more often
//! than the copy would have been (`docs/notes/experiments.md`, the departures). Reranking
//! keeps the model's say over *which* recalled caption fits the sensors and removes the
//! free-form departures: a closed vocabulary (the memory's captions), chosen by the
//! model. It is the candidate-reranking step of retrieval-augmented captioners, without
//! their generation fallback. Ties go to the more similar candidate, so a model that
//! cannot tell them apart says the nearest caption.
//!
//! [`Narrator::caption_nll`]: super::model::Narrator::caption_nll

use super::events::{CaptionEvent, normalize_caption};
use super::prompt;
use super::score::Captioner;
use crate::Result;
use crate::lm::draft::Lookup;
use narrated_dataset::Progress;

impl Captioner<'_> {
    /// The most likely of each event's recalled captions under the model, normalized; an
    /// event that recalls nothing (an empty memory) is captioned greedily.
    pub(super) fn rerank(
        &self,
        events: &[CaptionEvent],
        progress: &dyn Progress,
    ) -> Result<Vec<String>> {
        let recalled = self.recalled(events);
        let prompts = self.prompts(events)?;
        let mut out = Vec::with_capacity(events.len());
        // One row per (event, candidate); a batch holds about `batch` rows.
        let k = recalled.iter().map(Vec::len).max().unwrap_or(1).max(1);
        let per = (self.batch / k).max(1);
        for (i, chunk) in events.chunks(per).enumerate() {
            let base = i * per;
            let (mut refs, mut ps, mut targets, mut owner) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            let mut candidates: Vec<Vec<String>> = Vec::with_capacity(chunk.len());
            for (j, e) in chunk.iter().enumerate() {
                let said: Vec<String> = recalled
                    .get(base + j)
                    .map_or(&[][..], Vec::as_slice)
                    .iter()
                    .map(|c| normalize_caption(c))
                    .collect();
                for c in &said {
                    refs.push(e);
                    ps.push(prompts[base + j].clone());
                    targets.push(prompt::target(&self.lm.tokenizer, c, self.end)?);
                    owner.push(j);
                }
                candidates.push(said);
            }
            let nll: Vec<f64> = if refs.is_empty() {
                Vec::new()
            } else {
                let sensors = self.sensors(&refs);
                let t = self
                    .narrator
                    .caption_nll(&self.lm.model, &sensors, &ps, &targets);
                Vec::<f64>::try_from(&t.to_kind(tch::Kind::Double))
                    .map_err(|e| crate::Error::Invalid(format!("reranking: {e}")))?
            };
            for (j, said) in candidates.into_iter().enumerate() {
                let rows = owner.iter().zip(&nll).filter(|(o, _)| **o == j);
                match best(rows.map(|(_, &v)| v)) {
                    Some(b) => out.push(said[b].clone()),
                    None => out.push(self.greedy_one(&chunk[j], &prompts[base + j])?),
                }
            }
            progress.advance(chunk.len() as u64);
        }
        Ok(out)
    }

    /// One event's greedy caption, normalized.
    fn greedy_one(&self, e: &CaptionEvent, p: &prompt::Prompt) -> Result<String> {
        let sensors = self.sensors(&[e]);
        let ids = self.narrator.caption(
            &self.lm.model,
            (&sensors, std::slice::from_ref(p)),
            (self.max_tokens, Some(self.end)),
            &Lookup::new(vec![Vec::new()], 0),
        );
        let first = ids.into_iter().next().unwrap_or_default();
        Ok(normalize_caption(&self.lm.tokenizer.decode(&first)?))
    }
}

/// The index of the lowest value, the first of equals (the more similar candidate).
fn best(values: impl Iterator<Item = f64>) -> Option<usize> {
    let mut out: Option<(usize, f64)> = None;
    for (i, v) in values.enumerate() {
        if out.is_none_or(|(_, b)| v < b - 1e-9) {
            out = Some((i, v));
        }
    }
    out.map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::best;

    #[test]
    fn the_lowest_loss_wins_and_ties_go_to_the_more_similar_candidate() {
        assert_eq!(best([2.0, 1.0, 3.0].into_iter()), Some(1));
        assert_eq!(best([1.0, 1.0, 0.5 + 0.5].into_iter()), Some(0));
        assert_eq!(best(std::iter::empty()), None);
    }
}
