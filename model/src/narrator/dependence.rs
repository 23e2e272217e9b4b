//! Does a caption depend on the sensors? The caption loss of events with their own
//! tokens against the same captions, prompts and headers with another event's tokens.
//!
//! A stage 3 that has learned only the captions' prior — what the frozen LM says after
//! the header whatever the prefix holds, the collapse "the same caption everywhere" — has
//! no gain: swapping the tokens changes nothing. One that reads the sensors loses when it
//! is given someone else's. The header (interval and positions) stays the event's own,
//! and so do the captions a retrieval-augmented prompt recalls ([`super::memory`]), so
//! the gain is what the soft prefix adds beyond them.
//!
//! The other event is the one half the list away (event `i` reads the tokens of event
//! `(i + n/2) mod n`): deterministic, and in a part spread over its sessions mostly
//! another moment of another session. Each event's target is its first reference.

use super::events::{CaptionEvent, sensor_batch};
use super::model::Narrator;
use super::prompt::{self, Prompt};
use super::score::Captioner;
use crate::Result;
use crate::lm::llama::Llama;
use crate::segmenter::model::Batch;
use serde::{Deserialize, Serialize};

/// Mean caption loss, nats per caption token, with the events' own tokens and with
/// another event's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorDependence {
    /// Events scored.
    pub events: usize,
    /// With their own tokens.
    pub own: f64,
    /// With the tokens of the event half the list away.
    pub swapped: f64,
}

impl SensorDependence {
    /// `swapped − own`: what the sensor tokens are worth to the caption, nats a token.
    #[must_use]
    pub fn gain(&self) -> f64 {
        self.swapped - self.own
    }
}

/// The two losses over `events`, with the captioner's model, prompt layout and batch;
/// `None` for fewer than two events (there is no other event to swap with).
pub fn measure(x: &Captioner<'_>, events: &[CaptionEvent]) -> Result<Option<SensorDependence>> {
    if events.len() < 2 {
        return Ok(None);
    }
    let prompts = x.prompts(events)?;
    let targets = events
        .iter()
        .map(|e| {
            let reference = e.references.first().map_or("", String::as_str);
            prompt::target(&x.lm.tokenizer, reference, x.end)
        })
        .collect::<Result<Vec<_>>>()?;
    let sensors = |idx: &[usize]| {
        let readers: Vec<&CaptionEvent> = idx.iter().map(|&i| &events[i]).collect();
        sensor_batch(
            x.timelines,
            &readers,
            x.chunk_s,
            x.max_chunks,
            x.codebook,
            x.device,
        )
    };
    Ok(Some(losses(
        x.narrator,
        &x.lm.model,
        &sensors,
        &prompts,
        &targets,
        x.batch,
    )))
}

/// The two losses of the events whose `prompts` and caption `targets` are given (at
/// least two), `sensors(idx)` being the sensor batch of the events `idx`, `batch` events
/// a forward.
pub(crate) fn losses(
    narrator: &Narrator,
    lm: &Llama,
    sensors: &dyn Fn(&[usize]) -> Batch,
    prompts: &[Prompt],
    targets: &[Vec<u32>],
    batch: usize,
) -> SensorDependence {
    let n = targets.len();
    let _guard = tch::no_grad_guard();
    let mut sums = [0.0f64; 2];
    let mut tokens = 0usize;
    for start in (0..n).step_by(batch.max(1)) {
        let idx: Vec<usize> = (start..n.min(start + batch.max(1))).collect();
        let count: usize = idx.iter().map(|&i| targets[i].len()).sum();
        let prompts: Vec<Prompt> = idx.iter().map(|&i| prompts[i].clone()).collect();
        let captions: Vec<Vec<u32>> = idx.iter().map(|&i| targets[i].clone()).collect();
        for (k, shift) in [0, n / 2].into_iter().enumerate() {
            let readers: Vec<usize> = idx.iter().map(|&i| (i + shift) % n).collect();
            let (loss, _) = narrator.loss(lm, &sensors(&readers), &prompts, &captions, false);
            sums[k] += f64::try_from(&loss).unwrap_or(f64::NAN) * count as f64;
        }
        tokens += count;
    }
    let per = |s: f64| s / tokens.max(1) as f64;
    SensorDependence {
        events: n,
        own: per(sums[0]),
        swapped: per(sums[1]),
    }
}
