//! Prompt-lookup decoding: greedy decoding that checks several proposed tokens per
//! forward instead of computing one (Saxena 2023, "prompt lookup decoding"; the
//! assisted generation of Hugging Face transformers with `prompt_lookup_num_tokens`).
//!
//! **Why.** On a CPU a decode step of a small batch is mostly not arithmetic: a step of 8
//! rows through the 135M LM costs ≈ 165 ms on this project's 2 cores (≈ 13 GFLOP/s), so a
//! few more positions per row cost less than another step. Stage 3's prompts carry the
//! captions they recall (`narrator::memory`), and a trained model's caption is most
//! often one of them, word for word; so the recalled captions, tokenized as captions
//! are, are drafts that one forward can confirm (docs/notes/experiments.md: −10 % narrate
//! time with a trained recall model, where the prompt's forward is most of the rest).
//!
//! **Exactness.** A step feeds each row's pending token followed by its draft
//! `d_1..d_k` and takes the argmax `g_0..g_k` at every one of those positions. The row
//! keeps `g_0..g_m`, where `m` is the number of leading draft tokens equal to the
//! model's own choices (`d_j = g_{j-1}`): each of them is the greedy token given the ones
//! before it, so the kept tokens are those one-token-a-step greedy decoding says (up to
//! float rounding: a forward over several tokens sums in another order), and at least
//! one token is kept per step. The draft is a guess; it decides only how many tokens a
//! forward yields.
//!
//! **Rejected drafts in a batch.** The forward appended `k` draft positions to every
//! row's cache, and row `i` keeps only `m_i` of them. The positions all rows reject are
//! cut off the end; each row's remaining rejects move to its front as padding, the rest
//! of the row moving later by as many slots and its keys rotated by as many positions
//! (`RoPE` angles add), so that every row again ends at the same slot with every distance
//! between its real tokens unchanged — as left-padded batches stand
//! (`super::generate`).

use super::cache::KvCache;
use super::llama::Llama;
use tch::Tensor;

/// The drafts of a batch: per row, token sequences its continuation may copy, the most
/// likely first.
#[derive(Clone, Debug, Default)]
pub struct Lookup {
    rows: Vec<Vec<Vec<u32>>>,
    max_draft: usize,
}

impl Lookup {
    /// Row `i` of the batch drafts from `rows[i]` (rows beyond it draft nothing), at
    /// most `max_draft` tokens a step (0: one token a step, plain greedy decoding).
    #[must_use]
    pub fn new(rows: Vec<Vec<Vec<u32>>>, max_draft: usize) -> Self {
        Self { rows, max_draft }
    }

    /// At most `room` tokens to propose after row `row` has said `said`: the rest of the
    /// first candidate that begins with `said`, else nothing. Only a row that is copying
    /// a candidate drafts: a row that has left every candidate decodes one token a step,
    /// because a draft checked in vain still costs its positions in the forward (unlike
    /// prompt lookup over an arbitrary prompt, no search for its latest words elsewhere).
    #[must_use]
    pub fn propose(&self, row: usize, said: &[u32], room: usize) -> &[u32] {
        let cap = self.max_draft.min(room);
        self.rows
            .get(row)
            .and_then(|candidates| {
                candidates
                    .iter()
                    .find(|c| c.len() > said.len() && c.starts_with(said))
            })
            .map_or(&[], |c| {
                let rest = &c[said.len()..];
                &rest[..rest.len().min(cap)]
            })
    }
}

impl Llama {
    /// Forgets the last `rejected[i]` positions of row `i` of `cache` (see the module's
    /// *Rejected drafts*): those every row rejects are cut, and row `i`'s others become
    /// its leading padding, its real positions moved on by as many.
    pub(crate) fn drop_rejected(&self, cache: &mut KvCache, rejected: &[i64]) {
        let Some(&least) = rejected.iter().min() else {
            return;
        };
        if least > 0 {
            cache.truncate(cache.len() - least);
        }
        let shifts: Vec<i64> = rejected.iter().map(|&r| r - least).collect();
        if shifts.iter().any(|&s| s > 0) {
            cache.roll_rows(&Tensor::from_slice(&shifts).to_device(self.device()));
            self.move_keys_on(cache, &shifts);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Lookup;
    use crate::lm::generate::tests::models;

    #[test]
    fn a_draft_continues_the_candidate_that_begins_with_what_was_said() {
        let l = Lookup::new(
            vec![vec![vec![1, 2, 3, 4], vec![1, 5, 6], vec![7, 8, 9]]],
            8,
        );
        assert_eq!(
            l.propose(0, &[], 8),
            [1, 2, 3, 4],
            "nothing said: the first"
        );
        assert_eq!(l.propose(0, &[1, 5], 8), [6]);
        assert_eq!(l.propose(0, &[1, 2], 1), [3], "at most the room left");
        assert_eq!(l.propose(0, &[7], 8), [8, 9]);
        assert!(
            l.propose(0, &[1, 2, 3, 4], 8).is_empty(),
            "a candidate said in full"
        );
        assert!(l.propose(0, &[42], 8).is_empty(), "no candidate begins so");
        assert!(
            l.propose(0, &[2, 3], 8).is_empty(),
            "inside a candidate is not its start"
        );
        assert!(l.propose(1, &[], 8).is_empty(), "a row without candidates");
        assert!(
            Lookup::new(vec![vec![vec![1, 2]]], 0)
                .propose(0, &[], 8)
                .is_empty()
        );
    }

    /// Whatever the drafts — right, wrong after a few tokens, wrong from the start, said
    /// in full before the caption ends (then another candidate goes on), absent — every
    /// row says what plain greedy decoding says, alone, batched, and after a shared start;
    /// with an end token as well.
    #[test]
    fn drafted_decoding_says_what_greedy_decoding_says() {
        tch::manual_seed(7);
        for lm in models() {
            let prefix: &[u32] = &[3, 14, 15];
            let rests: [&[u32]; 4] = [&[2, 6], &[5, 3, 5, 8, 9], &[9, 7], &[1]];
            let whole: Vec<Vec<u32>> = rests.iter().map(|r| [prefix, r].concat()).collect();
            let greedy: Vec<Vec<u32>> = whole.iter().map(|p| lm.generate(p, 10, None)).collect();
            let wrong = |t: &[u32], at: usize| {
                let mut t = t.to_vec();
                t[at] = (t[at] + 1) % 40;
                t
            };
            let second = vec![wrong(&greedy[1], 3), greedy[1].clone()];
            let drafts = Lookup::new(
                vec![
                    vec![greedy[0].clone()],
                    second.clone(),
                    vec![wrong(&greedy[2], 0)],
                    vec![greedy[3][..4].to_vec(), wrong(&greedy[3], 6)],
                ],
                6,
            );
            let embeds: Vec<_> = whole.iter().map(|p| lm.embed(p).squeeze_dim(0)).collect();
            assert_eq!(lm.generate_drafted(&embeds, 10, None, &drafts), greedy);
            let one = lm.generate_drafted(&embeds[1..2], 10, None, &Lookup::new(vec![second], 6));
            assert_eq!(one, greedy[1..2]);
            let rest_e: Vec<_> = rests.iter().map(|r| lm.embed(r).squeeze_dim(0)).collect();
            let start = lm.embed(prefix).squeeze_dim(0);
            let shared = lm.generate_shared_drafted(&start, &rest_e, 10, None, &drafts);
            assert_eq!(shared, greedy);
            // An end token the drafts run past: rows stop before it.
            let eos = greedy[1][4];
            let cut: Vec<Vec<u32>> = whole
                .iter()
                .map(|p| lm.generate(p, 10, Some(eos)))
                .collect();
            assert_eq!(lm.generate_drafted(&embeds, 10, Some(eos), &drafts), cut);
            assert!(
                lm.generate_drafted(&embeds, 0, None, &drafts)
                    .iter()
                    .all(Vec::is_empty)
            );
        }
    }
}
