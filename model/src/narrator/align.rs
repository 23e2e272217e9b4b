//! The alignment objective: BLIP-2's representation-learning stage for a sensor
//! Q-Former, before (and beside) the caption loss through the frozen LM.
//!
//! Why it exists: the caption loss reaches the Q-Former only through the frozen LM, and
//! what it teaches first is the LM's language prior. In the P03 acceptance the captions'
//! closed-set Macro-F1 was 0.13 at epoch 11 (every gesture, reach, pour and lift event
//! captioned "stand") while a linear probe on the very tokens the Q-Former reads gets
//! 0.79 (`docs/notes/experiments.md`): the evidence is there, stage 3 had not learned to
//! carry it. BLIP-2 trains its Q-Former first without the LM, contrasting the query
//! outputs with the caption's text embedding, and reports that generative learning
//! without that stage is much worse (Li et al. 2023, Section 3.2 and Figure 5).
//!
//! Here the text side is frozen: the sentence embeddings (all-MiniLM-L6-v2, the encoder
//! BERTScore already uses) of every distinct training caption form a [`CaptionBank`].
//! Each semantic token, at the Q-Former's width before the bridge, is projected to the
//! encoder's width and normalized; a caption's similarity to an event is the best over
//! the event's tokens (BLIP-2's image-text contrastive loss takes the maximum over the
//! queries), scaled by a learned inverse temperature (CLIP's, starting at 1/0.07). The
//! loss is the negative log of the softmax mass on the event's own paraphrases: an
//! `InfoNCE` with several positives over the whole bank. With a frozen text side every
//! caption of the bank is a negative in every step, so the loss needs no large batch
//! (BLIP-2's needs one because both sides train).
//!
//! A pass over the training events costs the Q-Former's forward and backward only — no
//! LM — so [`pretrain`] runs [`super::config::AlignConfig::epochs`] of them in seconds
//! to minutes before the first caption epoch, and the same loss can stay on beside the
//! caption loss with a weight. The head is saved with the run's weights (a resumed run
//! continues it) and is not part of inference: `narrate` builds the network without it
//! and leaves its tensors in the file unread.

use super::events::CaptionEvent;
use super::model::Narrator;
use crate::nn::adam::{Adam, AdamConfig};
use crate::segmenter::model::Batch;
use crate::{Error, Result};
use narrated_dataset::Progress;
use narrated_dataset::rng::SplitMix64;
use narrated_eval::text::TextEncoder;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use tch::nn;
use tch::{Device, Kind, Tensor};

/// What turns events into the sensor-token batch the Q-Former reads.
pub type Batcher<'a> = dyn Fn(&[&CaptionEvent]) -> Batch + 'a;

/// Every distinct caption of the training events, with its sentence embedding.
#[derive(Debug)]
pub struct CaptionBank {
    /// Caption → row of `embeds`.
    index: BTreeMap<String, usize>,
    /// Row → caption.
    texts: Vec<String>,
    /// `[C, E]` L2-normalized sentence embeddings.
    embeds: Tensor,
    /// Each caption's class: the most frequent among the training events it narrates
    /// (the first seen on a tie), none where those events have none.
    classes: Vec<Option<String>>,
}

impl CaptionBank {
    /// The bank of `events`' references (rows in first-seen order), embedded by `encoder`.
    ///
    /// # Errors
    /// When no event has a reference, or the encoder fails.
    pub fn new(encoder: &TextEncoder, events: &[CaptionEvent], device: Device) -> Result<Self> {
        let mut index = BTreeMap::new();
        let mut texts = Vec::new();
        let mut counts: Vec<Vec<(&str, usize)>> = Vec::new();
        for e in events {
            for r in &e.references {
                let k = *index.entry(r.clone()).or_insert_with(|| {
                    texts.push(r.as_str());
                    counts.push(Vec::new());
                    texts.len() - 1
                });
                if let Some(c) = &e.class {
                    match counts[k].iter_mut().find(|(name, _)| name == c) {
                        Some((_, n)) => *n += 1,
                        None => counts[k].push((c, 1)),
                    }
                }
            }
        }
        if texts.is_empty() {
            return Err(Error::Invalid(
                "the alignment objective needs training events with narrations".into(),
            ));
        }
        let mut flat = Vec::new();
        for t in &texts {
            flat.extend(
                encoder
                    .embed(t)
                    .map_err(|e| Error::Invalid(format!("sentence embedding of `{t}`: {e}")))?,
            );
        }
        let embeds = Tensor::from_slice(&flat)
            .view([texts.len() as i64, -1])
            .to_device(device);
        let classes = counts
            .iter()
            .map(|c| {
                // `max_by_key` keeps the last of equal keys: scan reversed for the first.
                c.iter()
                    .rev()
                    .max_by_key(|(_, n)| *n)
                    .map(|(name, _)| (*name).to_owned())
            })
            .collect();
        let texts = texts.into_iter().map(str::to_owned).collect();
        Ok(Self {
            index,
            texts,
            embeds,
            classes,
        })
    }

    /// Distinct captions.
    #[must_use]
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// Whether the bank is empty (never, once built).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// The sentence embeddings' width.
    #[must_use]
    pub fn dim(&self) -> i64 {
        self.embeds.size()[1]
    }

    /// `[B, C]` true where caption `c` is one of event `b`'s references.
    pub fn positives(&self, events: &[&CaptionEvent]) -> Tensor {
        let c = self.len();
        let mut mask = vec![false; events.len() * c];
        for (b, e) in events.iter().enumerate() {
            for r in &e.references {
                if let Some(&k) = self.index.get(r) {
                    mask[b * c + k] = true;
                }
            }
        }
        Tensor::from_slice(&mask)
            .view([events.len() as i64, c as i64])
            .to_device(self.embeds.device())
    }
}

/// The alignment head: the semantic tokens into the sentence encoder's space.
#[derive(Debug)]
pub struct AlignHead {
    proj: nn::Linear,
    log_scale: Tensor,
}

impl AlignHead {
    /// A fresh head under `p`, from the Q-Former's `width` to the bank's `text_dim`.
    #[must_use]
    pub fn new(p: &nn::Path<'_>, width: i64, text_dim: i64) -> Self {
        Self {
            proj: nn::linear(p / "proj", width, text_dim, nn::LinearConfig::default()),
            log_scale: p.var("log_scale", &[], nn::Init::Const((1.0f64 / 0.07).ln())),
        }
    }

    /// `[B, C]` scaled similarities of each event (`hidden` `[B, L, d]`, `keep` `[B, L]`)
    /// to each caption of the bank: the best over the event's kept tokens.
    pub fn logits(&self, hidden: &Tensor, keep: &Tensor, bank: &CaptionBank) -> Tensor {
        let z = hidden.apply(&self.proj);
        let z = &z
            / z.square()
                .sum_dim_intlist(-1, true, z.kind())
                .sqrt()
                .clamp_min(1e-6);
        let sim = z.matmul(&bank.embeds.to_kind(z.kind()).tr());
        let best = sim
            .masked_fill(&keep.logical_not().unsqueeze(-1), f64::NEG_INFINITY)
            .amax(1, false);
        // CLIP clips the learned scale at 100.
        best * self.log_scale.exp().clamp_max(100.0)
    }
}

/// The multi-positive `InfoNCE` of `logits` `[B, C]` with `positives` `[B, C]` (every
/// event has at least one).
pub fn info_nce(logits: &Tensor, positives: &Tensor) -> Tensor {
    let all = logits.logsumexp(1, false);
    let own = logits
        .masked_fill(&positives.logical_not(), f64::NEG_INFINITY)
        .logsumexp(1, false);
    (all - own).mean(Kind::Float)
}

impl Narrator {
    /// The alignment loss of a batch of events (training events: each has its references
    /// in the bank).
    ///
    /// # Panics
    /// On a narrator built without an alignment head.
    pub fn align_loss(
        &self,
        sensors: &Batch,
        bank: &CaptionBank,
        positives: &Tensor,
        train: bool,
    ) -> Tensor {
        let Some(head) = &self.align else {
            panic!("a narrator built without an alignment head");
        };
        let prefix = self.prefix(sensors, train);
        info_nce(&head.logits(&prefix.hidden, &prefix.keep, bank), positives)
    }

    /// Each event's best-scoring bank caption (its row), by the alignment head alone.
    ///
    /// # Panics
    /// On a narrator built without an alignment head.
    pub fn align_best(
        &self,
        events: &[&CaptionEvent],
        bank: &CaptionBank,
        batch: &Batcher<'_>,
        size: usize,
    ) -> Vec<usize> {
        let _guard = tch::no_grad_guard();
        let Some(head) = &self.align else {
            panic!("a narrator built without an alignment head");
        };
        let mut rows = Vec::with_capacity(events.len());
        for chunk in events.chunks(size.max(1)) {
            let prefix = self.prefix(&batch(chunk), false);
            let best = head
                .logits(&prefix.hidden, &prefix.keep, bank)
                .argmax(1, false);
            let best: Vec<i64> = Vec::try_from(&best).unwrap_or_default();
            rows.extend(best.into_iter().map(|k| k as usize));
        }
        rows
    }

    /// How well the alignment head alone retrieves `events`' captions from the bank.
    ///
    /// # Panics
    /// On a narrator built without an alignment head.
    pub fn align_retrieval(
        &self,
        events: &[&CaptionEvent],
        bank: &CaptionBank,
        batch: &Batcher<'_>,
        size: usize,
    ) -> BankRetrieval {
        BankRetrieval::of(bank, events, &self.align_best(events, bank, batch, size))
    }
}

impl CaptionBank {
    /// The caption of row `k`.
    #[must_use]
    pub fn text(&self, k: usize) -> &str {
        &self.texts[k]
    }
}

impl BankRetrieval {
    /// The figures of `best[i]`, the bank row retrieved for `events[i]`.
    #[must_use]
    pub fn of(bank: &CaptionBank, events: &[&CaptionEvent], best: &[usize]) -> Self {
        let mut r = Self::default();
        let (mut hits, mut right) = (0usize, 0usize);
        for (e, &k) in events.iter().zip(best) {
            if e.references.iter().any(|x| bank.index.contains_key(x)) {
                r.with_reference += 1;
                hits += usize::from(e.references.iter().any(|x| x == &bank.texts[k]));
            }
            if let Some(c) = &e.class {
                r.with_class += 1;
                right += usize::from(bank.classes[k].as_ref() == Some(c));
            }
        }
        r.hit1 = hits as f64 / r.with_reference.max(1) as f64;
        r.class_accuracy = right as f64 / r.with_class.max(1) as f64;
        r
    }
}

/// The alignment head's own retrieval over the bank: a diagnostic of what the Q-Former
/// carries before any caption is decoded.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BankRetrieval {
    /// Share of the events with a reference in the bank whose best bank caption is one
    /// of their references.
    pub hit1: f64,
    /// Those events.
    pub with_reference: usize,
    /// Share of the events with a class whose best bank caption has that class.
    pub class_accuracy: f64,
    /// Those events.
    pub with_class: usize,
    /// The retrieved captions through the same caption → class mapping as generated
    /// ones (nearest-neighbour captioning as a closed-set row), where scored.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub closed_set: Option<super::score::ClosedSet>,
}

/// One pretraining pass (a line of `RUN/align.jsonl`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AlignEpoch {
    /// 1-based pass.
    pub epoch: usize,
    /// Mean alignment loss over the pass.
    pub loss: f64,
    /// The validation events' retrieval over the bank.
    pub validation: BankRetrieval,
    /// Wall time, s.
    pub seconds: f64,
}

/// What [`pretrain`] trains on.
pub struct Pretraining<'a> {
    /// The training events.
    pub train: &'a [CaptionEvent],
    /// The validation events scored after each pass.
    pub validation: &'a [CaptionEvent],
    /// The bank of the training captions.
    pub bank: &'a CaptionBank,
    /// The events' sensor tokens as a batch.
    pub batch: &'a Batcher<'a>,
    /// Passes, events per step, Adam's settings and the seed.
    pub epochs: usize,
    /// Events per step.
    pub batch_size: usize,
    /// Adam's settings.
    pub adam: AdamConfig,
    /// Seed of the event order and dropout.
    pub seed: u64,
}

/// Trains the Q-Former (and, in a joint run, stage 2's encoder) with the alignment loss
/// alone, with its own Adam, for `p.epochs` passes over the training events.
///
/// # Panics
/// On a narrator built without an alignment head.
pub fn pretrain(
    narrator: &Narrator,
    vs: &nn::VarStore,
    p: &Pretraining<'_>,
    progress: &dyn Progress,
) -> Vec<AlignEpoch> {
    let mut adam = Adam::new(vs, p.adam);
    let mut rng = SplitMix64::new(p.seed).fork(0xa119);
    crate::nn::device::seed(p.seed ^ 0xa119);
    let validation: Vec<&CaptionEvent> = p.validation.iter().collect();
    let mut log = Vec::with_capacity(p.epochs);
    progress.start(
        "aligning the Q-Former with the captions",
        Some(p.epochs as u64),
    );
    for epoch in 1..=p.epochs {
        let t0 = std::time::Instant::now();
        let order = super::train::epoch_order(p.train.len(), 0, &mut rng);
        let (mut total, mut steps) = (0.0, 0usize);
        for chunk in order.chunks(p.batch_size.max(1)) {
            let events: Vec<&CaptionEvent> = chunk.iter().map(|&i| &p.train[i]).collect();
            let loss = narrator.align_loss(
                &(p.batch)(&events),
                p.bank,
                &p.bank.positives(&events),
                true,
            );
            total += f64::try_from(&loss).unwrap_or(f64::NAN);
            adam.zero_grad();
            loss.backward();
            adam.step();
            steps += 1;
        }
        let validation = narrator.align_retrieval(&validation, p.bank, p.batch, p.batch_size);
        let line = AlignEpoch {
            epoch,
            loss: total / steps.max(1) as f64,
            validation,
            seconds: t0.elapsed().as_secs_f64(),
        };
        tracing::info!(
            epoch,
            loss = line.loss,
            val_hit1 = line.validation.hit1,
            val_class_accuracy = line.validation.class_accuracy,
            "alignment pass"
        );
        log.push(line);
        progress.advance(1);
    }
    progress.finish();
    log
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::narrator::config::NarratorConfig;
    use crate::narrator::qformer::{Input, QFormer};
    use crate::nn::attention::Width;

    /// Three kinds of event, each with its own tokens (one position, three chunks), its
    /// kind in `session` and its caption `c{kind}`.
    fn event(kind: usize) -> CaptionEvent {
        CaptionEvent {
            session: kind,
            start_s: 0.0,
            end_s: 6.0,
            references: vec![format!("c{kind}")],
            class: Some(format!("k{kind}")),
        }
    }

    fn batch(events: &[&CaptionEvent]) -> Batch {
        let kinds = [[1i64, 2, 3], [4, 5, 6], [7, 7, 1]];
        let flat: Vec<i64> = events.iter().flat_map(|e| kinds[e.session]).collect();
        let b = events.len() as i64;
        let tokens = Tensor::from_slice(&flat).view([b, 1, 3]);
        Batch {
            padding: tokens.eq(8),
            tokens,
            body: Tensor::zeros([b, 1], (Kind::Int64, Device::Cpu)),
        }
    }

    #[test]
    fn pretraining_alone_teaches_the_q_former_which_caption_an_event_has() {
        let cfg = NarratorConfig {
            queries: 4,
            width: Width {
                d_model: 16,
                heads: 2,
                ffn: 32,
                dropout: 0.0,
            },
            ..NarratorConfig::default()
        };
        crate::nn::device::seed(3);
        let vs = nn::VarStore::new(Device::Cpu);
        let input = Input::Tokens {
            codebook: 8,
            positions: 15,
        };
        let narrator = Narrator {
            qformer: QFormer::new(&vs.root(), &cfg, input, 32),
            segmenter: None,
            align: Some(AlignHead::new(&(vs.root() / "align"), 16, 8)),
        };
        // Three captions at random unit vectors of the text side.
        let e = Tensor::randn([3, 8], (Kind::Float, Device::Cpu));
        let bank = CaptionBank {
            index: (0..3).map(|k| (format!("c{k}"), k)).collect(),
            texts: (0..3).map(|k| format!("c{k}")).collect(),
            embeds: &e / e.square().sum_dim_intlist(1, true, Kind::Float).sqrt(),
            classes: (0..3).map(|k| Some(format!("k{k}"))).collect(),
        };
        let train: Vec<CaptionEvent> = (0..12).map(|i| event(i % 3)).collect();
        let validation: Vec<CaptionEvent> = (0..3).map(event).collect();
        let before =
            narrator.align_retrieval(&validation.iter().collect::<Vec<_>>(), &bank, &batch, 4);
        let log = pretrain(
            &narrator,
            &vs,
            &Pretraining {
                train: &train,
                validation: &validation,
                bank: &bank,
                batch: &batch,
                epochs: 40,
                batch_size: 4,
                adam: AdamConfig {
                    lr: 1e-2,
                    ..AdamConfig::default()
                },
                seed: 0,
            },
            &narrated_dataset::NoProgress,
        );
        let last = log.last().unwrap();
        assert_eq!(
            (last.validation.with_reference, last.validation.with_class),
            (3, 3)
        );
        assert!(
            last.validation.hit1 > 0.99
                && last.validation.class_accuracy > 0.99
                && last.loss < 0.5 * log[0].loss,
            "Hit@1 {:.2} → {:.2}, loss {:.3} → {:.3}",
            before.hit1,
            last.validation.hit1,
            log[0].loss,
            last.loss
        );
    }

    #[test]
    fn info_nce_counts_every_positive_and_only_them() {
        // Two events, three captions: the first event's references are captions 0 and 1.
        let logits = Tensor::from_slice(&[2.0f32, 1.0, 0.0, 0.0, 0.0, 3.0]).view([2, 3]);
        let positives = Tensor::from_slice(&[true, true, false, false, false, true]).view([2, 3]);
        let got = f64::try_from(info_nce(&logits, &positives)).unwrap();
        let lse = |v: &[f64]| v.iter().map(|x| x.exp()).sum::<f64>().ln();
        let want = f64::midpoint(
            lse(&[2.0, 1.0, 0.0]) - lse(&[2.0, 1.0]),
            lse(&[0.0, 0.0, 3.0]) - 3.0,
        );
        assert!((got - want).abs() < 1e-5, "{got} against {want}");
    }

    #[test]
    fn an_events_similarity_to_a_caption_is_its_best_kept_token() {
        let vs = nn::VarStore::new(Device::Cpu);
        let mut head = AlignHead::new(&vs.root(), 2, 2);
        tch::no_grad(|| {
            head.proj
                .ws
                .copy_(&Tensor::eye(2, (Kind::Float, Device::Cpu)));
            let _ = head.proj.bs.as_mut().unwrap().zero_();
        });
        let bank = CaptionBank {
            index: [("a".to_owned(), 0), ("b".to_owned(), 1)].into(),
            embeds: Tensor::eye(2, (Kind::Float, Device::Cpu)),
            texts: vec!["a".into(), "b".into()],
            classes: vec![None, None],
        };
        // One event, two tokens: along caption a, and along b but masked out.
        let hidden = Tensor::from_slice(&[3.0f32, 0.0, 0.0, 5.0]).view([1, 2, 2]);
        let keep = Tensor::from_slice(&[true, false]).view([1, 2]);
        let logits = head.logits(&hidden, &keep, &bank);
        let v: Vec<f32> = Vec::try_from(logits.view([-1])).unwrap();
        let scale = (1.0f32 / 0.07).min(100.0);
        assert!((v[0] - scale).abs() < 1e-3 && v[1].abs() < 1e-3, "{v:?}");
    }
}
