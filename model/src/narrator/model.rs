//! Stage 3's forward: the Q-Former's semantic tokens between the prompt's text
//! embeddings, through the frozen LM, scored on the caption tokens only (training), or
//! continued greedily with the KV cache (inference).
//!
//! The prompt start the events of a batch share (the chat template's user turn, and the
//! positions where the layout names them first) is run once, without gradients, and
//! every event continues it from the LM's KV cache. What follows differs in length (the
//! header, the caption, the `Preserve` form's token count); each event's rest is laid
//! out from the shared start on and right-padded.
//! Under causal attention a padded tail cannot reach the positions before it, so no
//! attention mask is needed, and only the positions that predict a caption token are
//! projected onto the vocabulary (the output projection of a 49k vocabulary over every
//! position would cost more than the blocks).

use super::prompt::Prompt;
use super::qformer::{Prefix, QFormer};
use crate::lm::draft::Lookup;
use crate::lm::llama::Llama;
use crate::segmenter::model::{Batch, Segmenter};
use tch::{Kind, Tensor};

/// What [`Narrator::caption_logits`] gives: one row per caption token.
struct CaptionLogits {
    /// `[N, vocabulary]`.
    logits: Tensor,
    /// `[N]`, the tokens.
    targets: Tensor,
    /// The caption of each row.
    owner: Vec<i64>,
    /// Mean semantic tokens per event.
    semantic: f64,
}

/// The trainable part of stage 3 (the LM is borrowed, frozen).
#[derive(Debug)]
pub struct Narrator {
    /// The Q-Former and its bridge.
    pub qformer: QFormer,
    /// Stage 2, where the two are trained jointly: the Q-Former then reads its encoder's
    /// output for the event's tokens (and the segmenter's own losses train it beside).
    pub segmenter: Option<Segmenter>,
    /// The alignment objective's head ([`super::align`]), in a run that trains it; never
    /// needed to caption.
    pub align: Option<super::align::AlignHead>,
}

impl Narrator {
    /// The semantic tokens of a batch of events.
    #[must_use]
    pub fn prefix(&self, sensors: &Batch, train: bool) -> Prefix {
        match &self.segmenter {
            None => self.qformer.forward(sensors, train),
            Some(seg) => {
                self.qformer
                    .forward_memory(&seg.encode(sensors, train), &sensors.padding, train)
            }
        }
    }
}

/// The prompt start every event of a batch shares (`before`, when all are equal), which
/// is then run once, without gradients, instead of once per event: nothing trained
/// reaches it, and under causal attention it cannot see what follows.
fn shared_before(prompts: &[Prompt]) -> Option<&[u32]> {
    let first = &prompts.first()?.before;
    (!first.is_empty() && prompts.iter().all(|p| p.before == *first)).then_some(first.as_slice())
}

/// Each event's input embeddings `[T_i, D]` up to the caption, the Q-Former's tokens in
/// place, without the shared start `shared` (when given), and how many semantic tokens
/// it holds.
fn inputs(
    lm: &Llama,
    sensors: &Batch,
    prompts: &[Prompt],
    narrator: &Narrator,
    train: bool,
    shared: bool,
) -> Vec<(Tensor, i64)> {
    let prefix = narrator.prefix(sensors, train);
    let keep = prefix.keep.to_kind(Kind::Int64);
    prompts
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let i = i as i64;
            let rows = keep.get(i).nonzero().squeeze_dim(1);
            let z = prefix.embeds.get(i).index_select(0, &rows);
            let m = z.size()[0];
            let mut parts = Vec::with_capacity(3);
            if !shared {
                parts.push(lm.embed(&p.before).squeeze_dim(0));
            }
            parts.push(z);
            parts.push(lm.embed(&p.after).squeeze_dim(0));
            (Tensor::cat(&parts, 0), m)
        })
        .collect()
}

impl Narrator {
    /// Mean next-token loss over the caption tokens of every event (`captions[i]` ends
    /// with the end-of-turn id), and the batch's semantic tokens per event.
    pub fn loss(
        &self,
        lm: &Llama,
        sensors: &Batch,
        prompts: &[Prompt],
        captions: &[Vec<u32>],
        train: bool,
    ) -> (Tensor, f64) {
        self.loss_with(lm, sensors, prompts, captions, train, true)
    }

    /// [`Narrator::loss`], the shared prompt start run once when `share` (the same loss:
    /// the test below holds the two paths together).
    fn loss_with(
        &self,
        lm: &Llama,
        sensors: &Batch,
        prompts: &[Prompt],
        captions: &[Vec<u32>],
        train: bool,
        share: bool,
    ) -> (Tensor, f64) {
        let scored = self.caption_logits(lm, sensors, prompts, captions, train, share);
        let loss = scored.logits.cross_entropy_for_logits(&scored.targets);
        (loss, scored.semantic)
    }

    /// Each caption's mean negative log-likelihood per token (its end included) given its
    /// event's sensors and prompt, `[B]`, without gradients: how the trained model ranks
    /// candidate captions ([`super::rerank`]).
    pub fn caption_nll(
        &self,
        lm: &Llama,
        sensors: &Batch,
        prompts: &[Prompt],
        captions: &[Vec<u32>],
    ) -> Tensor {
        let _guard = tch::no_grad_guard();
        let scored = self.caption_logits(lm, sensors, prompts, captions, false, true);
        let nll = -scored
            .logits
            .log_softmax(-1, Kind::Float)
            .gather(1, &scored.targets.unsqueeze(1), false)
            .squeeze_dim(1);
        let device = nll.device();
        let owner = Tensor::from_slice(&scored.owner).to_device(device);
        let b = captions.len() as i64;
        let sum = Tensor::zeros([b], (Kind::Float, device)).index_add(0, &owner, &nll);
        let count =
            Tensor::zeros([b], (Kind::Float, device)).index_add(0, &owner, &nll.ones_like());
        sum / count.clamp_min(1.0)
    }

    /// The vocabulary logits at every position that predicts a caption token, the tokens
    /// they predict, and which caption each belongs to; the shared prompt start run once
    /// when `share`.
    fn caption_logits(
        &self,
        lm: &Llama,
        sensors: &Batch,
        prompts: &[Prompt],
        captions: &[Vec<u32>],
        train: bool,
        share: bool,
    ) -> CaptionLogits {
        let shared = shared_before(prompts).filter(|_| share);
        let parts = inputs(lm, sensors, prompts, self, train, shared.is_some());
        let mut seqs = Vec::with_capacity(parts.len());
        let mut at = Vec::new();
        let mut targets = Vec::new();
        let mut owner = Vec::new();
        let mut semantic = 0i64;
        for ((x, m), caption) in parts.into_iter().zip(captions) {
            semantic += m;
            let context = x.size()[0];
            let shown = &caption[..caption.len().saturating_sub(1)];
            seqs.push(Tensor::cat(&[x, lm.embed(shown).squeeze_dim(0)], 0));
            for (k, &t) in caption.iter().enumerate() {
                // Position context − 1 + k (after the shared start) predicts caption token k.
                at.push((seqs.len() - 1, context - 1 + k as i64));
                targets.push(i64::from(t));
                owner.push(seqs.len() as i64 - 1);
            }
        }
        let t_max = seqs.iter().map(|s| s.size()[0]).max().unwrap_or(1);
        let d = lm.config.n_embd;
        let padded: Vec<Tensor> = seqs
            .iter()
            .map(|s| {
                let pad = t_max - s.size()[0];
                if pad == 0 {
                    s.shallow_clone()
                } else {
                    Tensor::cat(
                        &[s, &s.zeros_like().narrow(0, 0, 1).expand([pad, d], true)],
                        0,
                    )
                }
            })
            .collect();
        let x = Tensor::stack(&padded, 0);
        let hidden = match shared {
            Some(ids) => {
                let mut cache = lm
                    .prefill(&lm.embed(ids).squeeze_dim(0))
                    .repeat(x.size()[0]);
                lm.hidden_cached(&x, &mut cache)
            }
            None => lm.hidden(&x),
        }
        .view([-1, d]);
        let flat: Vec<i64> = at.iter().map(|&(b, t)| b as i64 * t_max + t).collect();
        let device = hidden.device();
        let rows = hidden.index_select(0, &Tensor::from_slice(&flat).to_device(device));
        CaptionLogits {
            logits: lm.project(&rows),
            targets: Tensor::from_slice(&targets).to_device(device),
            owner,
            semantic: semantic as f64 / captions.len().max(1) as f64,
        }
    }

    /// Each event's whole input embeddings to the LM up to its caption, `[T_i, D]`: the
    /// prompt start (shared or not), the semantic tokens and the rest of the prompt, as
    /// [`Narrator::caption`] continues them. What a plain PyTorch peer is given
    /// (`benches/narrate.rs`).
    #[must_use]
    pub fn lm_inputs(&self, lm: &Llama, sensors: &Batch, prompts: &[Prompt]) -> Vec<Tensor> {
        let _guard = tch::no_grad_guard();
        inputs(lm, sensors, prompts, self, false, false)
            .into_iter()
            .map(|(x, _)| x)
            .collect()
    }

    /// Greedy captions (token ids, the end of turn excluded) of a batch of events,
    /// checking `drafts` on the way (the same tokens, in fewer forwards when they are
    /// right: [`crate::lm::draft`]).
    #[must_use]
    pub fn caption(
        &self,
        lm: &Llama,
        (sensors, prompts): (&Batch, &[Prompt]),
        (max_new, eos): (usize, Option<u32>),
        drafts: &Lookup,
    ) -> Vec<Vec<u32>> {
        let _guard = tch::no_grad_guard();
        let shared = shared_before(prompts);
        let rests: Vec<Tensor> = inputs(lm, sensors, prompts, self, false, shared.is_some())
            .into_iter()
            .map(|(x, _)| x)
            .collect();
        match shared {
            Some(ids) => lm.generate_shared_drafted(
                &lm.embed(ids).squeeze_dim(0),
                &rests,
                max_new,
                eos,
                drafts,
            ),
            None => lm.generate_drafted(&rests, max_new, eos, drafts),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lm::llama::LlamaConfig;
    use crate::narrator::config::{NarratorConfig, QFormerForm};
    use crate::narrator::qformer::Input;
    use crate::nn::adam::{Adam, AdamConfig};
    use tch::Device;
    use tch::nn::VarStore;

    fn sensors(tokens: &[[i64; 3]]) -> Batch {
        let b = tokens.len() as i64;
        let flat: Vec<i64> = tokens.iter().flatten().copied().collect();
        Batch {
            tokens: Tensor::from_slice(&flat).view([b, 1, 3]),
            body: Tensor::zeros([b, 1], (Kind::Int64, Device::Cpu)),
            padding: Tensor::from_slice(&flat).view([b, 1, 3]).eq(8),
        }
    }

    /// Events seen by two positions (body 0 and 1), three chunks each, token 8 masked.
    fn sensors_at(tokens: &[[[i64; 3]; 2]]) -> Batch {
        let b = tokens.len() as i64;
        let flat: Vec<i64> = tokens.iter().flatten().flatten().copied().collect();
        let ids = Tensor::from_slice(&flat).view([b, 2, 3]);
        Batch {
            padding: ids.eq(8),
            tokens: ids,
            body: Tensor::from_slice(&[0i64, 1]).view([1, 2]).repeat([b, 1]),
        }
    }

    /// The test Q-Former's own token input: a codebook of 8 (id 8 masked), 15 positions.
    const TOKENS: Input = Input::Tokens {
        codebook: 8,
        positions: 15,
    };

    /// A small stage 2 of that codebook, events of 3 chunks.
    fn small_segmenter(p: &tch::nn::Path<'_>) -> Segmenter {
        Segmenter::new(
            p,
            crate::segmenter::model::SegmenterConfig {
                codebook: 8,
                positions: 15,
                chunks: 3,
                width: crate::nn::attention::Width {
                    d_model: 16,
                    heads: 2,
                    ffn: 32,
                    dropout: 0.0,
                },
                encoder_layers: 1,
                decoder_layers: 1,
                queries: 2,
                identity_dim: 4,
                classes: 0,
                dense: false,
                refine: true,
            },
        )
    }

    /// After a backward pass: every Q-Former variable has a finite, non-zero gradient,
    /// and so does every variable of stage 2's encoder when `joint` (whole variables:
    /// rows such as the time embedding's unused one may be zero). Stage 2's decoder and
    /// heads are not on the caption's path: the segmenter's own losses train them.
    fn check_gradients(vs: &VarStore, form: QFormerForm, joint: bool) {
        let mut reached = 0;
        for (name, var) in vs.variables() {
            let seg = name.strip_prefix("segmenter.");
            if seg.is_some_and(|n| {
                !["token.", "body.", "time.", "encoder."]
                    .iter()
                    .any(|p| n.starts_with(p))
            }) {
                continue;
            }
            reached += usize::from(seg.is_some());
            let g = var.grad();
            assert!(g.defined(), "{form}: {name} has no gradient");
            let finite = g.isfinite().all().int64_value(&[]) == 1;
            let norm = g.abs().sum(Kind::Float).double_value(&[]);
            assert!(finite && norm > 0.0, "{form}: {name} gradient |g| = {norm}");
        }
        assert_eq!(
            reached > 0,
            joint,
            "{form}: the segmenter's encoder is trained"
        );
    }

    /// On a trained two-event narrator, the captions come from the sensors: each event's
    /// caption given the other's tokens costs nats (the header is the same for both); in
    /// reranking each event's own caption is the more likely of the two; and a caption's
    /// mean NLL is the loss of that caption alone.
    fn check_sensors_decide(
        narrator: &Narrator,
        lm: &Llama,
        sensors_of: &dyn Fn(&[usize]) -> Batch,
        prompts: &[Prompt],
        captions: &[Vec<u32>],
        form: QFormerForm,
    ) {
        let d = super::super::dependence::losses(narrator, lm, sensors_of, prompts, captions, 2);
        assert!(d.gain() > 1.0, "{form}: {d:?}");
        let events = [0, 0, 1, 1];
        let candidates = [0, 1, 0, 1].map(|c| captions[c].clone());
        let asked = events.map(|e| prompts[e].clone());
        let nll: Vec<f64> = Vec::try_from(
            narrator
                .caption_nll(lm, &sensors_of(&events), &asked, &candidates)
                .to_kind(Kind::Double),
        )
        .unwrap();
        assert!(nll[0] < nll[1] && nll[3] < nll[2], "{form}: {nll:?}");
        let (alone, _) = narrator.loss(lm, &sensors_of(&[1]), &prompts[1..], &captions[1..], false);
        assert!(
            (alone.double_value(&[]) - nll[3]).abs() < 1e-4,
            "{form}: {nll:?}"
        );
    }

    /// Two events with the same prompt whose tokens and captions differ, on a random tiny LM:
    /// a Q-Former that can read the tokens learns to say each one's caption, the LM's
    /// weights never change, and greedy decoding then says them. `joint`: the Q-Former
    /// reads stage 2's encoder, which the caption loss then trains too.
    fn learns_to_tell_events_apart(form: QFormerForm, joint: bool) {
        tch::manual_seed(11);
        let lm = Llama::random(&LlamaConfig::tiny(40), Device::Cpu);
        let before_lm = lm
            .project(&lm.embed(&[1, 2, 3]))
            .sum(Kind::Float)
            .double_value(&[]);
        let cfg = NarratorConfig {
            form,
            queries: 4,
            layers: 1,
            max_chunks: 3,
            width: crate::nn::attention::Width {
                d_model: 32,
                heads: 4,
                ffn: 64,
                dropout: 0.0,
            },
            ..NarratorConfig::default()
        };
        let vs = VarStore::new(Device::Cpu);
        // A pooling bridge's token per position: two positions for it (event 0's second
        // one sees tokens 3, 3 and a masked chunk; event 1's 4, 4, 4), one for the others.
        let pooled = matches!(form, QFormerForm::Mean | QFormerForm::Attention);
        let narrator = if joint {
            Narrator {
                qformer: QFormer::new(&vs.root(), &cfg, Input::Memory { width: 16 }, 32),
                segmenter: Some(small_segmenter(&(vs.root() / "segmenter"))),
                align: None,
            }
        } else {
            Narrator {
                qformer: QFormer::new(&vs.root(), &cfg, TOKENS, 32),
                segmenter: None,
                align: None,
            }
        };
        let mut adam = Adam::new(
            &vs,
            AdamConfig {
                lr: 3e-3,
                ..AdamConfig::default()
            },
        );
        // Event 0: tokens 1, 2, masked; event 1: 5, 6, 7.
        let batch = if pooled {
            sensors_at(&[[[1, 2, 8], [3, 3, 8]], [[5, 6, 7], [4, 4, 4]]])
        } else {
            sensors(&[[1, 2, 8], [5, 6, 7]])
        };
        let prompts = vec![
            Prompt {
                before: vec![30],
                after: vec![31, 32],
            },
            Prompt {
                before: vec![30],
                after: vec![31, 32],
            },
        ];
        let captions = vec![vec![10, 11, 12, 0], vec![20, 21, 22, 0]];
        let (first, semantic) = narrator.loss(&lm, &batch, &prompts, &captions, true);
        // Event 0 has 2 observed chunks, event 1 has 3; 4 queries; 2 pooled positions.
        let expected = match form {
            QFormerForm::Preserve => 2.5,
            QFormerForm::Queries => 4.0,
            QFormerForm::Mean | QFormerForm::Attention => 2.0,
        };
        assert_eq!(semantic, expected);
        first.backward();
        check_gradients(&vs, form, joint);
        let first = first.double_value(&[]);
        let mut last = first;
        // The joint path starts from an untrained encoder under the Q-Former: more steps.
        let steps = if joint { 400 } else { 200 };
        for _ in 0..steps {
            adam.zero_grad();
            let (loss, _) = narrator.loss(&lm, &batch, &prompts, &captions, true);
            loss.backward();
            adam.step();
            last = loss.double_value(&[]);
        }
        let said = narrator.caption(&lm, (&batch, &prompts), (6, Some(0)), &Lookup::default());
        assert_eq!(
            said,
            [vec![10, 11, 12], vec![20, 21, 22]],
            "{form}: loss {first} → {last}"
        );
        // The pooling bridges' loss settles higher (0.12–0.15 of the first here, the
        // captions already verbatim): one token per position, no attention across them.
        let factor = if pooled { 0.2 } else { 0.1 };
        assert!(last < factor * first, "{form}: loss {first} → {last}");
        let sensors_of = |idx: &[usize]| {
            let pick = Tensor::from_slice(&idx.iter().map(|&i| i as i64).collect::<Vec<_>>());
            Batch {
                tokens: batch.tokens.index_select(0, &pick),
                body: batch.body.index_select(0, &pick),
                padding: batch.padding.index_select(0, &pick),
            }
        };
        check_sensors_decide(&narrator, &lm, &sensors_of, &prompts, &captions, form);
        let after_lm = lm
            .project(&lm.embed(&[1, 2, 3]))
            .sum(Kind::Float)
            .double_value(&[]);
        assert_eq!(before_lm.to_bits(), after_lm.to_bits(), "the LM is frozen");
    }

    /// Running the shared prompt start once gives the loss and the captions of running
    /// every event's whole prompt (rests of different lengths, so both padding paths).
    #[test]
    fn the_shared_prompt_start_changes_nothing() {
        tch::manual_seed(12);
        let lm = Llama::random(&LlamaConfig::tiny(40), Device::Cpu);
        let cfg = NarratorConfig {
            queries: 3,
            layers: 1,
            max_chunks: 3,
            width: crate::nn::attention::Width {
                d_model: 16,
                heads: 2,
                ffn: 32,
                dropout: 0.0,
            },
            ..NarratorConfig::default()
        };
        let vs = VarStore::new(Device::Cpu);
        let narrator = Narrator {
            qformer: QFormer::new(&vs.root(), &cfg, TOKENS, 32),
            segmenter: None,
            align: None,
        };
        let batch = sensors(&[[1, 2, 8], [5, 6, 7], [3, 3, 3]]);
        let prompt = |after: &[u32]| Prompt {
            before: vec![30, 33, 34],
            after: after.to_vec(),
        };
        let prompts = vec![
            prompt(&[31, 32]),
            prompt(&[31, 35, 36, 32]),
            prompt(&[31, 32]),
        ];
        let captions = vec![vec![10, 11, 0], vec![20, 0], vec![12, 13, 14, 0]];
        let loss = |share| {
            narrator
                .loss_with(&lm, &batch, &prompts, &captions, false, share)
                .0
                .double_value(&[])
        };
        let (shared, whole) = (loss(true), loss(false));
        assert!((shared - whole).abs() < 1e-5, "{shared} vs {whole}");
        // The whole inputs a peer is given continue to the same captions.
        let full = narrator.lm_inputs(&lm, &batch, &prompts);
        let said = narrator.caption(&lm, (&batch, &prompts), (5, None), &Lookup::default());
        assert_eq!(said, lm.generate_batch(&full, 5, None));
    }

    #[test]
    fn the_token_preserving_q_former_learns_captions_through_the_frozen_lm() {
        learns_to_tell_events_apart(QFormerForm::Preserve, false);
    }

    #[test]
    fn the_query_q_former_learns_captions_through_the_frozen_lm() {
        learns_to_tell_events_apart(QFormerForm::Queries, false);
    }

    #[test]
    fn the_pooling_bridges_learn_captions_through_the_frozen_lm() {
        learns_to_tell_events_apart(QFormerForm::Mean, false);
        learns_to_tell_events_apart(QFormerForm::Attention, false);
    }

    #[test]
    fn a_q_former_on_stage_2s_encoder_learns_captions_and_trains_the_encoder() {
        learns_to_tell_events_apart(QFormerForm::Queries, true);
        learns_to_tell_events_apart(QFormerForm::Preserve, true);
    }

    #[test]
    fn an_attention_pooling_bridge_on_stage_2s_encoder_trains_the_encoder() {
        learns_to_tell_events_apart(QFormerForm::Attention, true);
    }
}
