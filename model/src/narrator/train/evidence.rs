//! What a split's sensor tokens say of its events before stage 3 is trained
//! (`narrated eval tokens`).
//!
//! A stage-3 run takes hours on a CPU, and its closed-set figures mix everything it is
//! made of: the tokens, the bridge, the frozen LM and the caption → class mapping. Two
//! captioners need no LM and no training beyond seconds, and a finished run's report
//! already gives both beside its captions: the linear token probe ([`super::super::probe`]:
//! the class, read from the event's token histograms) and the nearest training caption
//! (the caption of the most similar training event by its tokens, [`Memory::nearest`]).
//! Here they are computed alone, on the same events a run with the same tokens, export,
//! split, `max_chunks` and `report_events` would score, with the same scorers (BERTScore with the same
//! encoder, the closed-set view through the same taxonomy). So a user learns in a minute
//! whether a fold's tokens carry its classes — and which of several tokenizers' tokens
//! carry them better — before training stage 3 on them; a run's own `token_probe` and
//! `nearest` figures are these numbers, computed again (a test checks that they agree).

use super::data::{Source, gated, load_data};
use crate::narrator::classes::ClassMapper;
use crate::narrator::config::RecallKernel;
use crate::narrator::consensus::consensus;
use crate::narrator::events::CaptionEvent;
use crate::narrator::memory::{Memory, Reading};
use crate::narrator::probe::{ProbeInput, TokenProbe};
use crate::narrator::score::{CaptionScores, closed_set, score, spread};
use crate::split::SplitSpec;
use crate::{Error, Result};
use narrated_eval::metrics::bertscore::BertScoreConfig;
use narrated_eval::text::TextEncoder;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::PathBuf;

/// What `narrated eval tokens` was asked.
#[derive(Clone, Debug)]
pub struct EvidenceOptions {
    /// A `narrated tokenize` folder.
    pub tokens: PathBuf,
    /// The export whose narrated intervals are the events.
    pub shards: PathBuf,
    /// Split.
    pub split: SplitSpec,
    /// Positions to use (all when `None`).
    pub positions: Option<BTreeSet<String>>,
    /// The closed-set view's taxonomy (the export's when `None`), as `train narrator
    /// --taxonomy`.
    pub taxonomy: Option<PathBuf>,
    /// The sentence encoder of BERTScore and of the class mapping's fallback.
    pub text_model: PathBuf,
    /// Most chunks an event reads (stage 3's `max_chunks`).
    pub max_chunks: usize,
    /// The weight of the length term in the memory's similarity (stage 3's
    /// `recall.length_weight`).
    pub length_weight: f64,
    /// How the memory compares histograms (stage 3's `recall.kernel`).
    pub kernel: RecallKernel,
    /// Whether it compares events mirrored too (stage 3's `recall.mirror`).
    pub mirror: bool,
    /// Whether its handedness gate is on (stage 3's `recall.hand`).
    pub hand: bool,
    /// Score an evenly spread `events` of each part's events, as a run's report does
    /// with its `report_events` (0: every event).
    pub events: usize,
    /// Also score the consensus caption of each event's `k` nearest training events
    /// ([`crate::narrator::consensus`]), for each `k` here (none: skipped).
    pub consensus: Vec<usize>,
}

/// The two LM-free captioners on one part.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PartEvidence {
    /// Narrated events with sensor tokens.
    pub events: usize,
    /// The linear probe on the events' token histograms (none when no event has a class).
    pub token_probe: Option<TokenProbe>,
    /// The nearest training caption, scored as a run's captions are.
    pub nearest: CaptionScores,
    /// The consensus caption of the `k` nearest, for each `k` asked.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub consensus: Vec<ConsensusEvidence>,
}

/// The consensus captioner at one `k`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConsensusEvidence {
    /// Neighbours read.
    pub k: usize,
    /// Its captions, scored as a run's are.
    pub scores: CaptionScores,
}

/// [`evidence`]'s report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TokenEvidence {
    /// The split, as given.
    pub split: String,
    /// Training events (the probe's fit and the memory's entries).
    pub training_events: usize,
    /// The validation part.
    pub validation: PartEvidence,
    /// The test part (none when the split has none).
    pub test: Option<PartEvidence>,
    /// BERTScore's settings (scores compare only under the same ones).
    pub bertscore: BertScoreConfig,
    /// With the handedness gate, the sessions it read with their arms swapped (the
    /// left-dominant ones; absent without the gate).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub arms_swapped: Vec<String>,
}

/// The token probe, the nearest training caption and the consensus captions asked for, on
/// the validation and test events.
///
/// # Errors
/// The tokens or the export unreadable, a split with no narrated training or validation
/// event, the taxonomy file unreadable or classing otherwise than the export, the
/// encoder unreadable.
pub fn evidence(opts: &EvidenceOptions) -> Result<TokenEvidence> {
    let data = load_data(&Source {
        tokens: &opts.tokens,
        shards: &opts.shards,
        split: &opts.split,
        positions: opts.positions.as_ref(),
        taxonomy: opts.taxonomy.as_deref(),
        held_out: &[],
        max_chunks: opts.max_chunks,
    })?;
    let encoder = TextEncoder::load(&opts.text_model)
        .map_err(|e| Error::Invalid(format!("{}: {e}", opts.text_model.display())))?;
    let mapper = ClassMapper::new(&data.taxonomy, Some(&encoder))?;
    let meta = &data.timelines.meta;
    let memory = Memory::build(
        &data.timelines.sessions,
        &data.parts[0],
        Reading {
            codebook: meta.codebook,
            chunk_s: meta.chunk_s,
            max_chunks: opts.max_chunks,
        },
        opts.length_weight,
        opts.kernel,
    )
    .with_mirror(opts.mirror);
    let memory = gated(memory, opts.hand, &opts.shards)?;
    let probe = ProbeInput {
        timelines: &data.timelines.sessions,
        chunk_s: meta.chunk_s,
        max_chunks: opts.max_chunks,
        codebook: meta.codebook,
    };
    let part = |events: &[CaptionEvent]| -> Result<(PartEvidence, BertScoreConfig)> {
        let captioned = |captions: &[String]| -> Result<(CaptionScores, BertScoreConfig)> {
            let (mut scores, bertscore) = score(&encoder, events, captions)?;
            scores.closed_set = closed_set(&mapper, &data.taxonomy, events, captions)?;
            Ok((scores, bertscore))
        };
        let (nearest, bertscore) = captioned(&memory.nearest(&data.timelines.sessions, events))?;
        let consensus = opts
            .consensus
            .iter()
            .map(|&k| {
                let said = consensus(
                    &memory.neighbours(&data.timelines.sessions, events, k),
                    &encoder,
                )?;
                Ok(ConsensusEvidence {
                    k,
                    scores: captioned(&said)?.0,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let part = PartEvidence {
            events: events.len(),
            token_probe: probe.score(&data.taxonomy, &data.parts[0], events)?,
            nearest,
            consensus,
        };
        Ok((part, bertscore))
    };
    let (validation, bertscore) = part(&spread(&data.parts[1], opts.events))?;
    let test = if data.parts[2].is_empty() {
        None
    } else {
        Some(part(&spread(&data.parts[2], opts.events))?.0)
    };
    Ok(TokenEvidence {
        split: opts.split.to_string(),
        training_events: data.parts[0].len(),
        validation,
        test,
        bertscore,
        arms_swapped: memory.swapped_sessions(),
    })
}
