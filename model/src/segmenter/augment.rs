//! Token-space augmentations of stage-2 training (paper Appendix B.2): repeated-token
//! removal, token insertion (from the neighbourhood or the training distribution) and
//! local segment swap, each with its own probability. They run on training batches only;
//! validation and inference batches are built without them.
//!
//! Our tokens sit on a fixed time grid (one per 2 s chunk), and the targets are times.
//! An edit that changed a sequence's length would shift every later token off its time
//! and make the targets wrong, so each augmentation is applied in its grid-preserving form:
//!
//! - **removal** of a repeated token (one of a run of equal tokens) drops its evidence:
//!   the slot becomes masked, as a sensor gap is — the run still spans its time;
//! - **insertion** puts a token into a slot, displacing the one there: with probability ½
//!   a neighbour's token (the slot before or after: a boundary jittered by a chunk), else
//!   a token drawn from the training histogram (a chunk the tokenizer got wrong);
//! - **swap** exchanges two adjacent slots (local order noise, a boundary moved by 2 s).

use narrated_dataset::rng::SplitMix64;

/// Probabilities of the augmentations, per token slot (swap: per sequence).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AugmentConfig {
    /// Chance that a token repeating its predecessor is removed (masked).
    pub remove_repeated: f64,
    /// Chance that a slot receives an inserted token.
    pub insert: f64,
    /// Chance that a sequence has two adjacent slots swapped.
    pub swap: f64,
}

impl Default for AugmentConfig {
    /// Light noise: about one edit per 20 s window and position in ten.
    fn default() -> Self {
        Self {
            remove_repeated: 0.05,
            insert: 0.02,
            swap: 0.1,
        }
    }
}

impl AugmentConfig {
    /// No augmentation.
    #[must_use]
    pub const fn off() -> Self {
        Self {
            remove_repeated: 0.0,
            insert: 0.0,
            swap: 0.0,
        }
    }

    /// Whether every probability is zero.
    #[must_use]
    pub fn is_off(&self) -> bool {
        self.remove_repeated <= 0.0 && self.insert <= 0.0 && self.swap <= 0.0
    }
}

/// The augmentations with the training split's token distribution.
#[derive(Clone, Debug)]
pub struct Augment {
    /// Probabilities.
    pub config: AugmentConfig,
    /// Cumulative token counts of the training split (for insertion draws).
    cumulative: Vec<u64>,
}

impl Augment {
    /// `config` with insertion draws from `histogram` (count per token id).
    #[must_use]
    pub fn new(config: AugmentConfig, histogram: &[u64]) -> Self {
        let mut total = 0;
        let cumulative = histogram
            .iter()
            .map(|c| {
                total += c;
                total
            })
            .collect();
        Self { config, cumulative }
    }

    fn draw(&self, rng: &mut SplitMix64) -> Option<u16> {
        let total = *self.cumulative.last()?;
        if total == 0 {
            return None;
        }
        let x = rng.next_u64() % total;
        let k = self.cumulative.partition_point(|&c| c <= x);
        u16::try_from(k).ok()
    }

    /// Augments one position's window sequence in place.
    pub fn apply(&self, seq: &mut [Option<u16>], rng: &mut SplitMix64) {
        let c = &self.config;
        if c.remove_repeated > 0.0 {
            // Decide on the original sequence, so a run keeps at least its first token.
            let repeated: Vec<bool> = (0..seq.len())
                .map(|k| k > 0 && seq[k].is_some() && seq[k] == seq[k - 1])
                .collect();
            for (slot, rep) in seq.iter_mut().zip(repeated) {
                if rep && rng.chance(c.remove_repeated) {
                    *slot = None;
                }
            }
        }
        if c.insert > 0.0 {
            for k in 0..seq.len() {
                if seq[k].is_none() || !rng.chance(c.insert) {
                    continue;
                }
                let neighbour = if rng.chance(0.5) {
                    let j = if k == 0 || (k + 1 < seq.len() && rng.chance(0.5)) {
                        k + 1
                    } else {
                        k - 1
                    };
                    seq.get(j).copied().flatten()
                } else {
                    None
                };
                if let Some(t) = neighbour.or_else(|| self.draw(rng)) {
                    seq[k] = Some(t);
                }
            }
        }
        if c.swap > 0.0 && seq.len() >= 2 && rng.chance(c.swap) {
            let k = rng.below(seq.len() - 1);
            seq.swap(k, k + 1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_changes_nothing_and_each_edit_keeps_the_grid() {
        let seq: Vec<Option<u16>> = [1, 1, 1, 2, 2, 3, 4, 4, 4, 4].map(Some).to_vec();
        let mut rng = SplitMix64::new(3);
        let off = Augment::new(AugmentConfig::off(), &[1; 8]);
        let mut s = seq.clone();
        for _ in 0..100 {
            off.apply(&mut s, &mut rng);
        }
        assert_eq!(s, seq);

        // Removal only ever masks a repeat; a run's first token stays.
        let remove = Augment::new(
            AugmentConfig {
                remove_repeated: 1.0,
                ..AugmentConfig::off()
            },
            &[1; 8],
        );
        let mut s = seq.clone();
        remove.apply(&mut s, &mut rng);
        let kept: Vec<Option<u16>> = [1, 2, 3, 4].map(Some).to_vec();
        assert_eq!(s.iter().flatten().count(), 4);
        assert_eq!(
            s.iter()
                .filter(|t| t.is_some())
                .copied()
                .collect::<Vec<_>>(),
            kept
        );
        assert_eq!(s.len(), seq.len(), "the grid is kept");

        // Insertion draws from the histogram: only token 5 has mass.
        let mut hist = [0u64; 8];
        hist[5] = 10;
        let insert = Augment::new(
            AugmentConfig {
                insert: 1.0,
                ..AugmentConfig::off()
            },
            &hist,
        );
        let mut s = seq.clone();
        insert.apply(&mut s, &mut rng);
        assert!(s.iter().flatten().all(|t| [1, 2, 3, 4, 5].contains(t)));
        assert!(s.contains(&Some(5)), "{s:?}");

        // A swap is a permutation of adjacent slots.
        let swap = Augment::new(
            AugmentConfig {
                swap: 1.0,
                ..AugmentConfig::off()
            },
            &[1; 8],
        );
        let distinct: Vec<Option<u16>> = (0..10).map(Some).collect();
        let mut s = distinct.clone();
        swap.apply(&mut s, &mut rng);
        let moved: Vec<usize> = (0..10).filter(|&k| s[k] != distinct[k]).collect();
        assert_eq!(moved.len(), 2);
        assert_eq!(moved[1], moved[0] + 1);
    }
}
