//! Captioning events with a trained Q-Former and scoring the captions: what validation
//! (the early-stopping criterion), the closing report and `narrated narrate` share.
//!
//! The score is the paper's: BERTScore-F1 of each caption against the interval's
//! references (the best reference), averaged over events — here with the encoder the run
//! names (all-MiniLM-L6-v2 by default, last layer, no idf, no baseline rescaling; the
//! paper used roberta-large), so every figure is reported with its [`BertScoreConfig`].

use super::classes::{ClassFrom, ClassMapper};
use super::events::{CaptionEvent, normalize_caption, sensor_batch};
use super::model::Narrator;
use super::prompt::{self, Prompt, PromptLayout};
use crate::lm::LanguageModel;
use crate::segmenter::data::Timeline;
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
/// the LM's chat template.
pub fn prompts(
    lm: &LanguageModel,
    layout: PromptLayout,
    timelines: &[Timeline],
    events: &[CaptionEvent],
) -> Result<Vec<Prompt>> {
    events
        .iter()
        .map(|e| {
            let positions: Vec<&str> = timelines[e.session]
                .tracks
                .iter()
                .map(|t| t.position.as_str())
                .collect();
            prompt::event(&lm.tokenizer, layout, e.start_s, e.end_s, &positions)
        })
        .collect()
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
    /// Where tensors go.
    pub device: Device,
}

impl Captioner<'_> {
    /// Greedy captions of `events`, normalized.
    pub fn caption(&self, events: &[CaptionEvent], progress: &dyn Progress) -> Result<Vec<String>> {
        let prompts = prompts(self.lm, self.layout, self.timelines, events)?;
        let mut out = Vec::with_capacity(events.len());
        for (chunk, ps) in events
            .chunks(self.batch.max(1))
            .zip(prompts.chunks(self.batch.max(1)))
        {
            let refs: Vec<&CaptionEvent> = chunk.iter().collect();
            let sensors = sensor_batch(
                self.timelines,
                &refs,
                self.chunk_s,
                self.max_chunks,
                self.codebook,
                self.device,
            );
            let ids = self.narrator.caption(
                &self.lm.model,
                &sensors,
                ps,
                self.max_tokens,
                self.lm.tokenizer.eos,
            );
            for id in ids {
                out.push(normalize_caption(&self.lm.tokenizer.decode(&id)?));
            }
            progress.advance(chunk.len() as u64);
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
    /// Captions the taxonomy's rules mapped (the rest: by embedding or the fallback).
    pub by_rules: f64,
}

/// The closed-set view of `captions`.
pub fn closed_set(
    mapper: &ClassMapper<'_>,
    taxonomy: &Taxonomy,
    events: &[CaptionEvent],
    captions: &[String],
) -> Result<Option<ClosedSet>> {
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
    if truth.is_empty() {
        return Ok(None);
    }
    let (report, _) = classification::evaluate(&truth, &pred, taxonomy.len())
        .map_err(|e| Error::Invalid(format!("closed-set scores: {e}")))?;
    Ok(Some(ClosedSet {
        events: truth.len(),
        accuracy: report.accuracy.unwrap_or(0.0),
        macro_f1: report.macro_f1,
        by_rules: rules as f64 / truth.len() as f64,
    }))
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
