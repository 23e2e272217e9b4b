//! The training events' prompts, with what each recalls and, under recall dropout,
//! without.

use super::data::Data;
use crate::Result;
use crate::lm::LanguageModel;
use crate::narrator::config::NarratorConfig;
use crate::narrator::memory::Memory;
use crate::narrator::prompt;
use crate::narrator::score::prompts;
use narrated_dataset::rng::SplitMix64;

/// The training events' prompts: with what each recalls from other participants and,
/// where recall dropout is on, without.
pub(super) struct TrainingPrompts {
    pub(super) recalled: Vec<prompt::Prompt>,
    /// The paper's prompt of each event; empty when no event's is ever drawn.
    pub(super) bare: Vec<prompt::Prompt>,
    /// Share of the events given their bare prompt, drawn per event and epoch.
    pub(super) dropout: f64,
}

impl TrainingPrompts {
    pub(super) fn new(
        lm: &LanguageModel,
        data: &Data,
        cfg: &NarratorConfig,
        memory: &Memory,
    ) -> Result<Self> {
        let (sessions, events) = (&data.timelines.sessions, &data.parts[0]);
        let recalled = match cfg.recall.k {
            0 => Vec::new(),
            k => prompt::shown(
                memory.recall_scored(sessions, events, k, true, cfg.recall.narrations),
                cfg.recall.similarity,
            ),
        };
        let dropout = cfg.recall.dropout;
        Ok(Self {
            recalled: prompts(lm, cfg.prompt, sessions, events, &recalled)?,
            bare: if dropout > 0.0 {
                prompts(lm, cfg.prompt, sessions, events, &[])?
            } else {
                Vec::new()
            },
            dropout,
        })
    }

    /// The prompts of a batch's events, each bare with the dropout's probability.
    pub(super) fn pick(&self, batch: &[usize], rng: &mut SplitMix64) -> Vec<prompt::Prompt> {
        batch
            .iter()
            .map(|&i| {
                if self.dropout > 0.0 && rng.chance(self.dropout) {
                    self.bare[i].clone()
                } else {
                    self.recalled[i].clone()
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prompts(tag: u32, n: usize) -> Vec<prompt::Prompt> {
        (0..n)
            .map(|i| prompt::Prompt {
                before: vec![tag],
                after: vec![u32::try_from(i).unwrap()],
            })
            .collect()
    }

    fn picked(dropout: f64, seed: u64) -> Vec<prompt::Prompt> {
        let p = TrainingPrompts {
            recalled: prompts(1, 400),
            bare: prompts(0, 400),
            dropout,
        };
        let batch: Vec<usize> = (0..400).collect();
        p.pick(&batch, &mut SplitMix64::new(seed))
    }

    #[test]
    fn recall_dropout_gives_the_bare_prompt_to_its_share_of_the_events() {
        let bare = |v: &[prompt::Prompt]| v.iter().filter(|p| p.before == [0]).count();
        assert_eq!(bare(&picked(0.0, 3)), 0);
        assert_eq!(bare(&picked(1.0, 3)), 400);
        let half = picked(0.5, 3);
        assert!((160..240).contains(&bare(&half)), "{}", bare(&half));
        // Each event keeps its own prompt, and the draws are the seed's.
        assert!(
            half.iter()
                .enumerate()
                .all(|(i, p)| p.after == [u32::try_from(i).unwrap()])
        );
        assert_eq!(half, picked(0.5, 3));
        assert_ne!(half, picked(0.5, 4));
    }
}
