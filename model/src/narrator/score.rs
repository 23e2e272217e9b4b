//! Captioning events with a trained Q-Former and scoring the captions: what validation
//! (the early-stopping criterion), the closing report and `narrated narrate` share.
//!
//! The score is the paper's: BERTScore-F1 of each caption against the interval's
//! references (the best reference), averaged over events — here with the encoder the run
//! names (all-MiniLM-L6-v2 by default, last layer, no idf, no baseline rescaling; the
//! paper used roberta-large), so every figure is reported with its [`BertScoreConfig`].

use super::classes::{ClassFrom, ClassMapper};
use super::config::{Decoding, RecallNarrations};
use super::events::{CaptionEvent, normalize_caption, sensor_batch};
use super::memory::Memory;
use super::model::Narrator;
use super::prompt::{self, Prompt, PromptLayout};
use crate::lm::LanguageModel;
use crate::lm::draft::Lookup;
use crate::segmenter::data::Timeline;
use crate::segmenter::model::Batch;
use crate::{Error, Result};
use narrated_dataset::Progress;
use narrated_dataset::Taxonomy;
use narrated_eval::metrics::bertscore::{BertScoreConfig, BertScorer};
use narrated_eval::metrics::classification;
use narrated_eval::metrics::retrieval::RetrievalReport;
use narrated_eval::text::TextEncoder;
use serde::{Deserialize, Serialize};
use tch::Device;

/// The prompt of every event in `layout`: its interval and its session's positions, in
/// the LM's chat template, with the captions `recalled` for it (none when `recalled` is
/// empty).
pub fn prompts(
    lm: &LanguageModel,
    layout: PromptLayout,
    timelines: &[Timeline],
    events: &[CaptionEvent],
    recalled: &[Vec<String>],
) -> Result<Vec<Prompt>> {
    events
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let positions: Vec<&str> = timelines[e.session]
                .tracks
                .iter()
                .map(|t| t.position.as_str())
                .collect();
            let said = recalled.get(i).map_or(&[][..], Vec::as_slice);
            prompt::recalled(
                &lm.tokenizer,
                layout,
                (e.start_s, e.end_s),
                &positions,
                said,
            )
        })
        .collect()
}

/// The memory a captioner recalls from, and how many captions a prompt gets.
#[derive(Clone, Copy, Debug)]
pub struct Recall<'a> {
    /// The training events.
    pub memory: &'a Memory,
    /// Captions per prompt.
    pub k: usize,
    /// Whether the prompt states their similarities ([`super::RecallConfig::similarity`]).
    pub similarity: bool,
    /// What it says of each ([`super::RecallConfig::narrations`]).
    pub narrations: RecallNarrations,
}

/// What [`caption_events`] needs besides the events.
pub struct Captioner<'a> {
    /// The trained part.
    pub narrator: &'a Narrator,
    /// The frozen LM.
    pub lm: &'a LanguageModel,
    /// The sessions the events index.
    pub timelines: &'a [Timeline],
    /// Chunk duration, s.
    pub chunk_s: f64,
    /// Chunks per position an event reads.
    pub max_chunks: usize,
    /// Codebook size (the masked id).
    pub codebook: usize,
    /// Caption length cap, tokens.
    pub max_tokens: usize,
    /// Events per forward.
    pub batch: usize,
    /// The prompt's layout (the run's).
    pub layout: PromptLayout,
    /// The id that ends a caption (the run's [`super::prompt::CaptionEnd`]).
    pub end: u32,
    /// Where tensors go.
    pub device: Device,
    /// The retrieval-augmented prompt's memory (none: the paper's prompt).
    pub recall: Option<Recall<'a>>,
    /// Most tokens of a recalled caption proposed per decoding step
    /// ([`crate::lm::draft`]; 0: one token a step). Only speed depends on it.
    pub draft: usize,
    /// Greedy decoding, or the recalled captions reranked ([`super::rerank`]).
    pub decoding: Decoding,
}

/// The default of [`Captioner::draft`]: room for a whole expert caption (under 16 tokens)
/// in one step; only a row that is copying a recalled caption drafts at all.
pub const DRAFT_TOKENS: usize = 16;

impl Captioner<'_> {
    /// The captions each of `events` recalls into its prompt (none without a memory).
    #[must_use]
    pub fn recalled(&self, events: &[CaptionEvent]) -> Vec<Vec<String>> {
        self.recall_both(events).0
    }

    /// Each event's recalled captions (every narration the prompt says, each once, the
    /// most similar entry's first: what reranking ranks and drafting proposes), and the
    /// recalled entries as its prompt states them (with their similarities where the run
    /// was trained so: [`prompt::shown`]).
    fn recall_both(&self, events: &[CaptionEvent]) -> (Vec<Vec<String>>, Vec<Vec<String>>) {
        let Some(r) = self.recall else {
            return (Vec::new(), Vec::new());
        };
        let scored = r
            .memory
            .recall_scored(self.timelines, events, r.k, false, r.narrations);
        let plain = scored
            .iter()
            .map(|recalled| {
                let mut plain: Vec<String> = Vec::new();
                for c in recalled.iter().flat_map(|r| &r.said) {
                    if !plain.contains(c) {
                        plain.push(c.clone());
                    }
                }
                plain
            })
            .collect();
        (plain, prompt::shown(scored, r.similarity))
    }

    /// The prompts of `events`, with what they recall.
    pub fn prompts(&self, events: &[CaptionEvent]) -> Result<Vec<Prompt>> {
        let shown = self.recall_both(events).1;
        prompts(self.lm, self.layout, self.timelines, events, &shown)
    }

    /// The sensor tokens of a batch of events.
    pub(super) fn sensors(&self, events: &[&CaptionEvent]) -> Batch {
        sensor_batch(
            self.timelines,
            events,
            self.chunk_s,
            self.max_chunks,
            self.codebook,
            self.device,
        )
    }

    /// The drafts of a batch: each event's recalled captions as caption targets are
    /// tokenized (their end included), the most similar first.
    fn drafts(&self, recalled: &[Vec<String>]) -> Result<Lookup> {
        let rows = recalled
            .iter()
            .map(|said| {
                said.iter()
                    .map(|c| prompt::target(&self.lm.tokenizer, &normalize_caption(c), self.end))
                    .collect::<Result<Vec<_>>>()
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Lookup::new(rows, self.draft))
    }

    /// The captions of `events` (greedy, or reranked: [`Captioner::decoding`]),
    /// normalized.
    pub fn caption(&self, events: &[CaptionEvent], progress: &dyn Progress) -> Result<Vec<String>> {
        if self.decoding == Decoding::Rerank {
            return self.rerank(events, progress);
        }
        let (recalled, shown) = self.recall_both(events);
        let prompts = prompts(self.lm, self.layout, self.timelines, events, &shown)?;
        let size = self.batch.max(1);
        let mut out = Vec::with_capacity(events.len());
        for (i, (chunk, ps)) in events.chunks(size).zip(prompts.chunks(size)).enumerate() {
            let said = recalled
                .get(i * size..)
                .map_or(&[][..], |r| &r[..r.len().min(size)]);
            let refs: Vec<&CaptionEvent> = chunk.iter().collect();
            let sensors = self.sensors(&refs);
            let ids = self.narrator.caption(
                &self.lm.model,
                (&sensors, ps),
                (self.max_tokens, Some(self.end)),
                &self.drafts(said)?,
            );
            for id in ids {
                out.push(normalize_caption(&self.lm.tokenizer.decode(&id)?));
            }
            progress.advance(chunk.len() as u64);
        }
        Ok(out)
    }

    /// The LM's input embeddings of every event (prompt, semantic tokens, prompt; `[T_i,
    /// D]`), batch by batch as [`Captioner::caption`] forms them: the work a PyTorch
    /// peer's `generate` is given to do the same decoding (`benches/narrate.rs`).
    pub fn lm_inputs(&self, events: &[CaptionEvent]) -> Result<Vec<tch::Tensor>> {
        let prompts = self.prompts(events)?;
        let size = self.batch.max(1);
        let mut out = Vec::with_capacity(events.len());
        for (chunk, ps) in events.chunks(size).zip(prompts.chunks(size)) {
            let refs: Vec<&CaptionEvent> = chunk.iter().collect();
            out.extend(
                self.narrator
                    .lm_inputs(&self.lm.model, &self.sensors(&refs), ps),
            );
        }
        Ok(out)
    }
}

/// Captioning scores of a set of events.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CaptionScores {
    /// Events scored.
    pub events: usize,
    /// Mean BERTScore-F1 against the best reference.
    pub bertscore_f1: f64,
    /// Fraction of captions equal to one of their references.
    pub exact: f64,
    /// Distinct captions said.
    pub distinct: usize,
    /// The closed-set view: each caption's class ([`ClassMapper`]) against the expert
    /// interval's, over the events with a class.
    #[serde(default)]
    pub closed_set: Option<ClosedSet>,
    /// Retrieval against the part's candidate pool ([`super::retrieval`]).
    #[serde(default)]
    pub retrieval: Option<RetrievalReport>,
    /// The caption loss with the events' own sensor tokens against another event's
    /// ([`super::dependence`]; the validation part).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_dependence: Option<super::dependence::SensorDependence>,
    /// What a linear probe on the same events' sensor tokens gets in the closed set
    /// ([`super::probe`]): the ceiling the tokens set, beside the captions' figures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub token_probe: Option<super::probe::TokenProbe>,
    /// The nearest-neighbour captioner on the same events: each one's most similar
    /// training event's caption ([`super::memory`]), scored the same way — what copying
    /// the memory gets without the model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nearest: Option<Box<CaptionScores>>,
    /// How the captions stand to the nearest training caption's ([`super::departures`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub departures: Option<super::departures::Departures>,
}

/// Accuracy and Macro-F1 of the captions' classes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ClosedSet {
    /// Events with an expert class.
    pub events: usize,
    /// Fraction whose caption maps to it.
    pub accuracy: f64,
    /// Macro-F1 over every class of the taxonomy (absent classes count as 0, as the
    /// paper's closed-set tables do).
    pub macro_f1: f64,
    /// Macro-F1 over the classes present in the events' expert classes (the issue's
    /// acceptance figure, and the closed-set baselines' `macro_f1_present`).
    #[serde(default)]
    pub macro_f1_present: f64,
    /// Captions the taxonomy's rules mapped (the rest: by embedding or the fallback).
    pub by_rules: f64,
    /// The held-out-classes protocol's figures, where the run held classes out of
    /// training.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub held_out: Option<HeldOut>,
}

/// Held-out accuracy and Macro-F1 (the paper's Table of unseen activities): over the
/// events whose expert class was held out of training, F1 averaged over those classes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HeldOut {
    /// The held-out class keys.
    pub classes: Vec<String>,
    /// Events of those classes scored.
    pub events: usize,
    /// Fraction whose caption maps to the expert class.
    pub accuracy: f64,
    /// Macro-F1 over the held-out classes.
    pub macro_f1: f64,
}

/// The classes of `captions` against the expert classes of `events` (the events
/// without one left out), as taxonomy ids, and how many captions the rules mapped.
pub(super) fn classes_of(
    mapper: &ClassMapper<'_>,
    taxonomy: &Taxonomy,
    events: &[CaptionEvent],
    captions: &[String],
) -> Result<(Vec<u16>, Vec<u16>, usize)> {
    let (mut truth, mut pred, mut rules) = (Vec::new(), Vec::new(), 0usize);
    for (e, c) in events.iter().zip(captions) {
        let Some(t) = e.class.as_deref().and_then(|k| taxonomy.id_of(k)) else {
            continue;
        };
        let mapped = mapper.map(c)?;
        rules += usize::from(mapped.from == ClassFrom::Rules);
        truth.push(t);
        pred.push(
            taxonomy
                .id_of(&mapped.key)
                .unwrap_or(taxonomy.fallback().id),
        );
    }
    Ok((truth, pred, rules))
}

fn scoring(e: &narrated_eval::Error) -> Error {
    Error::Invalid(format!("closed-set scores: {e}"))
}

/// The closed-set view of `captions`.
pub fn closed_set(
    mapper: &ClassMapper<'_>,
    taxonomy: &Taxonomy,
    events: &[CaptionEvent],
    captions: &[String],
) -> Result<Option<ClosedSet>> {
    let (truth, pred, rules) = classes_of(mapper, taxonomy, events, captions)?;
    if truth.is_empty() {
        return Ok(None);
    }
    let (accuracy, macro_f1, macro_f1_present) = classify(&truth, &pred, taxonomy.len())?;
    Ok(Some(ClosedSet {
        events: truth.len(),
        accuracy,
        macro_f1,
        macro_f1_present,
        by_rules: rules as f64 / truth.len() as f64,
        held_out: None,
    }))
}

/// Accuracy, Macro-F1 over the taxonomy's `classes` (absent ones 0) and Macro-F1 over
/// the classes present in `truth`, of predicted class ids against expert ones.
pub fn classify(truth: &[u16], pred: &[u16], classes: usize) -> Result<(f64, f64, f64)> {
    let (report, _) = classification::evaluate(truth, pred, classes).map_err(|e| scoring(&e))?;
    let present: Vec<u16> = truth
        .iter()
        .copied()
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let present_f1 = classification::ConfusionMatrix::new(truth, pred, classes)
        .map_err(|e| scoring(&e))?
        .report(&present)
        .macro_f1;
    Ok((report.accuracy.unwrap_or(0.0), report.macro_f1, present_f1))
}

/// The held-out figures of `captions` of `events`: over those whose expert class is one
/// of `classes`, F1 averaged over `classes`.
pub fn held_out(
    mapper: &ClassMapper<'_>,
    taxonomy: &Taxonomy,
    events: &[CaptionEvent],
    captions: &[String],
    classes: &[String],
) -> Result<HeldOut> {
    let (truth, pred, _) = classes_of(mapper, taxonomy, events, captions)?;
    let ids: Vec<u16> = classes.iter().filter_map(|k| taxonomy.id_of(k)).collect();
    let r = classification::evaluate_held_out(&truth, &pred, taxonomy.len(), &ids)
        .map_err(|e| scoring(&e))?;
    Ok(HeldOut {
        classes: classes.to_vec(),
        events: r.n,
        accuracy: r.accuracy.unwrap_or(0.0),
        macro_f1: r.macro_f1,
    })
}

/// Scores `captions` of `events` with `encoder`.
pub fn score(
    encoder: &TextEncoder,
    events: &[CaptionEvent],
    captions: &[String],
) -> Result<(CaptionScores, BertScoreConfig)> {
    let mut scorer = BertScorer::new(encoder, encoder.num_layers(), None, None)
        .map_err(|e| Error::Invalid(format!("BERTScore: {e}")))?;
    let (mut f, mut exact) = (0.0, 0usize);
    for (e, c) in events.iter().zip(captions) {
        f += scorer
            .score(c, &e.references)
            .map_err(|e| Error::Invalid(format!("BERTScore: {e}")))?
            .f;
        exact += usize::from(e.references.iter().any(|r| r == c));
    }
    let n = events.len().max(1) as f64;
    let distinct = captions
        .iter()
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    Ok((
        CaptionScores {
            events: events.len(),
            bertscore_f1: f / n,
            exact: exact as f64 / n,
            distinct,
            closed_set: None,
            retrieval: None,
            sensor_dependence: None,
            token_probe: None,
            nearest: None,
            departures: None,
        },
        scorer.config().clone(),
    ))
}

/// `n` events spread evenly over `events` (all when `n` is 0 or covers them): a fixed
/// validation subset, the same every epoch.
#[must_use]
pub fn spread(events: &[CaptionEvent], n: usize) -> Vec<CaptionEvent> {
    if n == 0 || n >= events.len() {
        return events.to_vec();
    }
    (0..n)
        .map(|i| events[i * events.len() / n].clone())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::narrator::events::class_event as event;

    /// Two classes present, three events: walk right twice, sit called walking. Over the
    /// present classes walk has F1 0.8 and sit 0, so 0.4; over the 23 classes the same
    /// sum divides by 23.
    #[test]
    fn closed_set_macro_f1_is_given_over_all_classes_and_over_those_present() {
        let taxonomy = Taxonomy::default_v1();
        let mapper = ClassMapper::new(&taxonomy, None).unwrap();
        let events = [event("walk"), event("walk"), event("sit")];
        let captions =
            ["walking to the door", "walking slowly", "walking around"].map(String::from);
        let c = closed_set(&mapper, &taxonomy, &events, &captions)
            .unwrap()
            .unwrap();
        assert_eq!(c.events, 3);
        assert!((c.accuracy - 2.0 / 3.0).abs() < 1e-12, "{c:?}");
        assert!((c.macro_f1_present - 0.4).abs() < 1e-12, "{c:?}");
        assert!((c.macro_f1 - 0.8 / 23.0).abs() < 1e-12, "{c:?}");
        assert!((c.by_rules - 1.0).abs() < 1e-12, "{c:?}");
        assert!(c.held_out.is_none());
        // Sit held out: its one event was called walking; walk (not held out) counts
        // only as a prediction, so the held-out figures are 0 over one event.
        let held = ["sit".to_owned(), "jump".to_owned()];
        let h = held_out(&mapper, &taxonomy, &events, &captions, &held).unwrap();
        assert_eq!((h.events, h.accuracy, h.macro_f1), (1, 0.0, 0.0), "{h:?}");
        let right = ["walking", "walking", "sitting down on the sofa"].map(String::from);
        let h = held_out(&mapper, &taxonomy, &events, &right, &held).unwrap();
        // Sit right (F1 1), jump absent (0): Macro-F1 over the two held-out classes 0.5.
        assert_eq!((h.events, h.accuracy, h.macro_f1), (1, 1.0, 0.5), "{h:?}");
    }
}
