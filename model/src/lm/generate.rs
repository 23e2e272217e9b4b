//! Greedy decoding with the KV cache: one prompt, or a batch of prompts of different
//! lengths in one pass per token.
//!
//! **Batches are left-padded.** Every prompt ends at the same position, so each step
//! appends one column for all rows; padded keys are masked out of attention (see
//! `KvCache::mask`). A row's real tokens then sit at positions `p..` instead of `0..`,
//! which changes nothing: `RoPE` makes attention depend on position *differences* only.
//! Batched and one-by-one decoding agree up to float rounding (the test below checks the
//! tokens). On this project's 2-core CPU a step of 8 rows costs about 2.3 times one row's
//! (`make bench-lm-decode`: 16 prompts take 1.6 s a prompt one at a time, 0.46 s at
//! batch 8), so batches pay but rows are not free.
//!
//! **A finished row leaves the batch.** Once a row has said the end token its cache rows
//! are dropped (`KvCache::keep_rows`) and the remaining steps run on the rows still
//! decoding; the rows never read each other, so nothing else changes, and a batch's last
//! long caption no longer carries the finished ones along.
//!
//! **A shared prompt start is run once.** Stage 3's prompts of one batch begin with the
//! same text (the chat template's user turn, and the positions where the prompt names
//! them first); [`Llama::generate_shared`] computes its keys and values once and
//! continues every row from them.
//!
//! **Drafts.** The `_drafted` forms take a [`Lookup`]: each step then checks the tokens it
//! proposes per row in the same forward, keeping those greedy decoding agrees with
//! ([`super::draft`]); the plain forms draft nothing, one token a step.

use super::cache::KvCache;
use super::draft::Lookup;
use super::llama::Llama;
use tch::{Kind, Tensor};

impl Llama {
    /// Greedy continuation of `prompt` (token ids) by up to `max_new` tokens, stopping at
    /// `eos`: the prompt in one pass, then one token per step against the KV cache.
    #[must_use]
    pub fn generate(&self, prompt: &[u32], max_new: usize, eos: Option<u32>) -> Vec<u32> {
        self.generate_from(&self.embed(prompt), max_new, eos)
    }

    /// [`Llama::generate`] from prompt *embeddings* `[1, T, D]` (stage 3's sensor prompt
    /// and header), without gradients.
    #[must_use]
    pub fn generate_from(&self, prompt: &Tensor, max_new: usize, eos: Option<u32>) -> Vec<u32> {
        let prompts = [prompt.squeeze_dim(0)];
        self.generate_batch(&prompts, max_new, eos)
            .pop()
            .unwrap_or_default()
    }

    /// Greedy continuations of several prompt embeddings `[T_i, D]` at once, without
    /// gradients: row `i` of the result is what [`Llama::generate_from`] gives prompt `i`.
    #[must_use]
    pub fn generate_batch(
        &self,
        prompts: &[Tensor],
        max_new: usize,
        eos: Option<u32>,
    ) -> Vec<Vec<u32>> {
        self.generate_drafted(prompts, max_new, eos, &Lookup::default())
    }

    /// [`Llama::generate_batch`], checking `drafts` along the way: the same tokens, in
    /// fewer forwards where the drafts are right.
    #[must_use]
    pub fn generate_drafted(
        &self,
        prompts: &[Tensor],
        max_new: usize,
        eos: Option<u32>,
        drafts: &Lookup,
    ) -> Vec<Vec<u32>> {
        let _guard = tch::no_grad_guard();
        let Some(longest) = prompts.iter().map(|p| p.size()[0]).max() else {
            return Vec::new();
        };
        let device = self.device();
        let mut cache = self.cache();
        if prompts.len() > 1 {
            let pad: Vec<Tensor> = prompts
                .iter()
                .map(|p| Tensor::arange(longest, (Kind::Int64, device)).lt(longest - p.size()[0]))
                .collect();
            cache.extend_padding(&Tensor::stack(&pad, 0));
        }
        self.decode(left_pad(prompts, longest), cache, (max_new, eos), drafts)
    }

    /// Greedy continuations of prompts that all begin with `prefix` `[P, D]` and go on
    /// with `rests[i]` `[T_i, D]`, without gradients: row `i` is what
    /// [`Llama::generate_from`] gives prefix + rest `i`. The prefix is run once
    /// ([`Llama::prefill`]); the rests are left-padded after it, and each row's cached
    /// prefix keys are moved on by its padding ([`Llama::repeat_shifted`]), so padding
    /// changes no distance between a rest token and a prefix token.
    #[must_use]
    pub fn generate_shared(
        &self,
        prefix: &Tensor,
        rests: &[Tensor],
        max_new: usize,
        eos: Option<u32>,
    ) -> Vec<Vec<u32>> {
        self.generate_shared_drafted(prefix, rests, max_new, eos, &Lookup::default())
    }

    /// [`Llama::generate_shared`], checking `drafts` along the way.
    #[must_use]
    pub fn generate_shared_drafted(
        &self,
        prefix: &Tensor,
        rests: &[Tensor],
        max_new: usize,
        eos: Option<u32>,
        drafts: &Lookup,
    ) -> Vec<Vec<u32>> {
        let _guard = tch::no_grad_guard();
        let Some(longest) = rests.iter().map(|r| r.size()[0]).max() else {
            return Vec::new();
        };
        let shifts: Vec<i64> = rests.iter().map(|r| longest - r.size()[0]).collect();
        let mut cache = self.repeat_shifted(&self.prefill(prefix), &shifts);
        if shifts.iter().any(|&s| s > 0) {
            let device = self.device();
            let start = Tensor::zeros([rests.len() as i64, cache.len()], (Kind::Bool, device));
            let pad: Vec<Tensor> = shifts
                .iter()
                .map(|&s| Tensor::arange(longest, (Kind::Int64, device)).lt(s))
                .collect();
            cache.extend_padding(&Tensor::cat(&[start, Tensor::stack(&pad, 0)], 1));
        }
        self.decode(left_pad(rests, longest), cache, (max_new, eos), drafts)
    }

    /// The greedy loop: `input` `[B, T, D]` continues `cache`; each step feeds every row
    /// its pending tokens and its draft, and keeps the tokens greedy decoding says
    /// ([`super::draft`]: at least one a step), until every row has said `eos` or
    /// `max_new` tokens. A row that has said `eos` leaves the batch (its cache rows are
    /// dropped): a decode step costs in proportion to its rows on a CPU, and the rows
    /// never read each other.
    fn decode(
        &self,
        mut input: Tensor,
        mut cache: KvCache,
        (max_new, eos): (usize, Option<u32>),
        drafts: &Lookup,
    ) -> Vec<Vec<u32>> {
        let device = self.device();
        let mut out = vec![Vec::new(); input.size()[0] as usize];
        // The rows still decoding, by their index in `out`.
        let mut live: Vec<usize> = (0..out.len()).collect();
        while max_new > 0 && !live.is_empty() {
            let proposed: Vec<&[u32]> = live
                .iter()
                .map(|&r| drafts.propose(r, &out[r], max_new - out[r].len() - 1))
                .collect();
            let k = proposed.iter().map(|d| d.len()).max().unwrap_or(0);
            if k > 0 {
                // Short drafts are filled out with id 0: a row keeps no more draft tokens
                // than it proposed, so the filler is never kept.
                let ids: Vec<u32> = proposed
                    .iter()
                    .flat_map(|d| d.iter().copied().chain(std::iter::repeat_n(0, k - d.len())))
                    .collect();
                let e = self.embed(&ids).view([live.len() as i64, k as i64, -1]);
                input = Tensor::cat(&[input, e], 1);
            }
            cache.real_until(cache.len() + input.size()[1]);
            let h = self.hidden_cached(&input, &mut cache);
            let tail = h.narrow(1, h.size()[1] - 1 - k as i64, k as i64 + 1);
            let best = self
                .project(&tail)
                .argmax(-1, false)
                .flatten(0, -1)
                .to(tch::Device::Cpu);
            let (mut going, mut rejected, mut next) = (Vec::new(), Vec::new(), Vec::new());
            for (b, (&row, draft)) in live.iter().zip(&proposed).enumerate() {
                let said: Vec<u32> = (b * (k + 1)..(b + 1) * (k + 1))
                    .map(|i| best.int64_value(&[i as i64]) as u32)
                    .collect();
                let m = draft.iter().zip(&said).take_while(|(d, g)| d == g).count();
                let kept = said[..=m].iter().take_while(|&&t| Some(t) != eos);
                let before = out[row].len();
                out[row].extend(kept);
                if out[row].len() == before + m + 1 && out[row].len() < max_new {
                    going.push(b);
                    rejected.push((k - m) as i64);
                    next.push(said[m]);
                }
            }
            if going.is_empty() {
                break;
            }
            if going.len() < live.len() {
                let keep: Vec<i64> = going.iter().map(|&b| b as i64).collect();
                cache.keep_rows(&Tensor::from_slice(&keep).to_device(device));
                live = going.iter().map(|&b| live[b]).collect();
            }
            self.drop_rejected(&mut cache, &rejected);
            input = self.embed(&next).transpose(0, 1);
        }
        out
    }
}

/// `[B, longest, D]`: every sequence `[T_i, D]` after `longest − T_i` zero rows.
fn left_pad(seqs: &[Tensor], longest: i64) -> Tensor {
    let padded: Vec<Tensor> = seqs
        .iter()
        .map(|p| {
            let (t, d) = (p.size()[0], p.size()[1]);
            let pad = p
                .zeros_like()
                .narrow(0, 0, 1)
                .expand([longest - t, d], true);
            Tensor::cat(&[pad, p.shallow_clone()], 0)
        })
        .collect();
    Tensor::stack(&padded, 0)
}

#[cfg(test)]
pub(crate) mod tests {
    use crate::lm::llama::{Llama, LlamaConfig};
    use tch::Device;

    /// A llama, and a Gemma 3 whose sliding window (3) the prompts cross.
    pub(crate) fn models() -> [Llama; 2] {
        [
            Llama::random(&LlamaConfig::tiny(40), Device::Cpu),
            Llama::random(&LlamaConfig::tiny_gemma3(40, 3), Device::Cpu),
        ]
    }

    /// Prompts of three lengths decoded together give each one's own greedy tokens, and
    /// a row that reaches the end token stops while the others go on.
    #[test]
    fn a_left_padded_batch_decodes_like_each_prompt_alone() {
        tch::manual_seed(5);
        for lm in models() {
            left_padded_batch(&lm);
        }
    }

    fn left_padded_batch(lm: &Llama) {
        let prompts: [&[u32]; 3] = [&[4, 8, 15], &[16, 23, 2, 7, 1, 30], &[9]];
        let alone: Vec<Vec<u32>> = prompts.iter().map(|p| lm.generate(p, 8, None)).collect();
        let embeds: Vec<_> = prompts.iter().map(|p| lm.embed(p).squeeze_dim(0)).collect();
        assert_eq!(lm.generate_batch(&embeds, 8, None), alone);
        // The first row's third token as the end token: that row stops before its first
        // occurrence, and a row that never says it runs to the limit.
        let eos = alone[0][2];
        let cut = alone[0].iter().position(|&t| t == eos).unwrap();
        let with_eos: Vec<Vec<u32>> = prompts
            .iter()
            .map(|p| lm.generate(p, 8, Some(eos)))
            .collect();
        assert_eq!(with_eos[0], alone[0][..cut]);
        assert_eq!(lm.generate_batch(&embeds, 8, Some(eos)), with_eos);
        assert!(lm.generate_batch(&[], 8, None).is_empty());
    }

    /// A shared start computed once, then rests of two lengths: each row says what the
    /// whole prompt alone says.
    #[test]
    fn a_shared_prefix_decodes_like_each_whole_prompt() {
        tch::manual_seed(6);
        for lm in models() {
            shared_prefix(&lm);
        }
    }

    fn shared_prefix(lm: &Llama) {
        let prefix: &[u32] = &[3, 14, 15, 9];
        let rests: [&[u32]; 3] = [&[2, 6], &[5, 3, 5, 8], &[9, 7]];
        let alone: Vec<Vec<u32>> = rests
            .iter()
            .map(|r| lm.generate(&[prefix, r].concat(), 8, None))
            .collect();
        let embeds: Vec<_> = rests.iter().map(|r| lm.embed(r).squeeze_dim(0)).collect();
        let shared = lm.generate_shared(&lm.embed(prefix).squeeze_dim(0), &embeds, 8, None);
        assert_eq!(shared, alone);
        assert_ne!(
            alone[0], alone[2],
            "different rests, different continuations"
        );
    }
}
