//! What the sensor tokens alone say about an event's class: a linear probe on exactly
//! what the Q-Former reads, beside the captions' closed-set figures.
//!
//! The captions' Macro-F1 measures the whole of stage 3: tokens, bridge, frozen LM and
//! the caption → class mapping. When it is low, the question is where the class got
//! lost. The probe answers the first part: per event, the histogram of its stage-1
//! tokens over the chunks the Q-Former reads (`event_chunks`), one histogram per body
//! position (masked chunks in a bin of their own, each histogram divided by the event's
//! chunk count), and the log of the interval's length (which the prompt's header gives
//! the LM too), fitted on the training part's expert classes by the tokenizer's
//! deliberately weak multinomial logistic regression (`tokenizer::probe`: zero start,
//! full-batch Adam, 500 steps). A probe well above the captions means the tokens carry
//! the class and stage 3 has not learned to say it; a probe as low as the captions means
//! the tokens are the limit.

use super::events::CaptionEvent;
use super::memory::Reading;
use super::score::classify;
use crate::Result;
use crate::segmenter::data::Timeline;
use narrated_dataset::{BodyPosition, Taxonomy};
use serde::{Deserialize, Serialize};

/// The probe's closed-set figures on one part.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TokenProbe {
    /// Events scored (those with an expert class).
    pub events: usize,
    /// Training events it was fitted on.
    pub trained_on: usize,
    /// Fraction classified right.
    pub accuracy: f64,
    /// Macro-F1 over every taxonomy class (absent ones 0).
    pub macro_f1: f64,
    /// Macro-F1 over the classes present in the part.
    pub macro_f1_present: f64,
}

/// What the probe reads of the events.
#[derive(Clone, Copy, Debug)]
pub struct ProbeInput<'a> {
    /// The sessions' token timelines.
    pub timelines: &'a [Timeline],
    /// Chunk duration, s.
    pub chunk_s: f64,
    /// Most chunks an event reads.
    pub max_chunks: usize,
    /// Codebook size (the masked bin is `codebook`).
    pub codebook: usize,
}

impl ProbeInput<'_> {
    /// An event's features: per body position its token histogram, then the log length.
    #[must_use]
    pub fn features(&self, e: &CaptionEvent) -> Vec<f32> {
        let bins = self.codebook + 1;
        let mut x = vec![0f32; BodyPosition::ALL.len() * bins + 1];
        let reading = Reading {
            codebook: self.codebook,
            chunk_s: self.chunk_s,
            max_chunks: self.max_chunks,
        };
        for p in reading.counts(&self.timelines[e.session], e.start_s, e.end_s) {
            // Every position reads the event's chunks: its counts sum to their number.
            let share = 1.0 / p.counts.iter().map(|&(_, n)| f32::from(n)).sum::<f32>();
            for (code, n) in p.counts {
                x[p.body * bins + usize::from(code)] = f32::from(n) * share;
            }
        }
        x[BodyPosition::ALL.len() * bins] = ((e.end_s - e.start_s).max(1e-3)).ln() as f32;
        x
    }

    /// Fits the probe on `train`'s expert classes and scores it on `eval` (none when
    /// either has no event with a class).
    ///
    /// # Errors
    /// Scoring (a class outside the taxonomy).
    pub fn score(
        &self,
        taxonomy: &Taxonomy,
        train: &[CaptionEvent],
        eval: &[CaptionEvent],
    ) -> Result<Option<TokenProbe>> {
        let labelled = |events: &[CaptionEvent]| -> Vec<(String, Vec<f32>)> {
            events
                .iter()
                .filter_map(|e| Some((e.class.clone()?, self.features(e))))
                .collect()
        };
        let (fit, test) = (labelled(train), labelled(eval));
        if fit.is_empty() || test.is_empty() {
            return Ok(None);
        }
        let features: Vec<&[f32]> = test.iter().map(|(_, x)| x.as_slice()).collect();
        let predicted = crate::tokenizer::probe::predict(&fit, &features);
        let fallback = taxonomy.fallback().id;
        let id = |k: Option<&str>| k.and_then(|k| taxonomy.id_of(k)).unwrap_or(fallback);
        let truth: Vec<u16> = test.iter().map(|(k, _)| id(Some(k))).collect();
        let pred: Vec<u16> = predicted.iter().map(|p| id(p.as_deref())).collect();
        let (accuracy, macro_f1, macro_f1_present) = classify(&truth, &pred, taxonomy.len())?;
        Ok(Some(TokenProbe {
            events: test.len(),
            trained_on: fit.len(),
            accuracy,
            macro_f1,
            macro_f1_present,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segmenter::data::Track;

    /// Two sessions: a class whose chest says code 1 and a class whose chest says code 2,
    /// the wrist noise; the probe must tell them apart from the tokens alone.
    #[test]
    fn the_probe_reads_the_class_from_the_tokens_it_is_given() {
        let taxonomy = Taxonomy::default_v1();
        let (chest, wrist) = (0, 8);
        // 40 chunks of 2 s: events of 2 chunks alternate walk (code 1) and sit (code 2).
        let track = |body: usize, tokens: Vec<Option<u16>>| Track {
            position: BodyPosition::ALL[body].to_string(),
            body,
            tokens,
        };
        let timeline = Timeline {
            session: "s".into(),
            participant: "P01".into(),
            origin_ns: 0,
            chunks: 40,
            tracks: vec![
                track(
                    chest,
                    (0..40).map(|k| Some(1 + (k / 2 % 2) as u16)).collect(),
                ),
                track(wrist, (0..40).map(|k| Some((k * 7 % 5) as u16)).collect()),
            ],
            events: Vec::new(),
        };
        let events: Vec<CaptionEvent> = (0..20)
            .map(|i| CaptionEvent {
                session: 0,
                start_s: 4.0 * f64::from(i),
                end_s: 4.0 * f64::from(i) + 4.0,
                references: Vec::new(),
                class: Some(if i % 2 == 0 { "walk" } else { "sit" }.to_owned()),
            })
            .collect();
        let input = ProbeInput {
            timelines: std::slice::from_ref(&timeline),
            chunk_s: 2.0,
            max_chunks: 10,
            codebook: 8,
        };
        let x = input.features(&events[0]);
        assert_eq!(x.len(), 15 * 9 + 1);
        assert!(
            (x[chest * 9 + 1] - 1.0).abs() < 1e-6,
            "both chunks say code 1"
        );
        assert!((x[15 * 9] - 4f32.ln()).abs() < 1e-6);
        let probe = input
            .score(&taxonomy, &events[..14], &events[14..])
            .unwrap()
            .unwrap();
        assert_eq!((probe.events, probe.trained_on), (6, 14));
        assert!((probe.accuracy - 1.0).abs() < 1e-9, "{probe:?}");
        assert!((probe.macro_f1_present - 1.0).abs() < 1e-9, "{probe:?}");
    }
}
