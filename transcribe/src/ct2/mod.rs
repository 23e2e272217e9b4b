//! The CTranslate2 engine (through ct2rs), faster-whisper's: the CT2 model folder read as
//! it ships (no conversion), int8 weights on CPU, greedy or beam search, word times from
//! CTranslate2's DTW over the model's alignment heads.
//!
//! One pass: log-mel features of the pass's audio ([`mel`], fitted to the audio like the
//! whisper.cpp engine's `audio_ctx`, or a padded 30 s), encoded once; the encoder output
//! feeds both `generate` (timestamps on, so the sequence can be [`tokens::cut`] into
//! segments) and `align` (the text tokens against the encoder frames: the path's entry
//! into each token is its time, 20 ms resolution).

pub mod mel;
pub mod tokens;

use crate::decode::{
    DecodeOptions, FULL_CONTEXT, MIN_CS_PER_WORD, Pass, Segment, Token, fitted_context, passes,
    segment, spoken_words,
};
use crate::windows::Window;
use crate::{Error, Result};
use ct2rs::sys::{ComputeType, Config, Device, StorageView, Whisper, WhisperOptions};
use mel::{HOP, Mel};
use narrated_weights::ct2::WhisperFolder;
use std::path::{Path, PathBuf};
use tokens::{Cuts, Vocabulary};

/// Width of the median filter over the alignment heads' attention (faster-whisper's and
/// openai/whisper's default).
const MEDIAN_FILTER_WIDTH: i64 = 7;

/// Mel frames per encoder frame (the encoder's second convolution has stride 2).
const MEL_PER_ENCODER_FRAME: usize = 2;

/// Centiseconds per encoder frame (20 ms).
const CS_PER_ENCODER_FRAME: i64 = 2;

/// A loaded CTranslate2 Whisper model.
pub struct Decoder {
    model: Whisper,
    vocab: Vocabulary,
    mel: Mel,
    multilingual: bool,
    path: PathBuf,
}

impl Decoder {
    /// Loads a CTranslate2 Whisper folder with int8 weights on `threads` CPU threads
    /// (CTranslate2 fixes its thread pool at load).
    pub fn load(dir: &Path, threads: usize) -> Result<Self> {
        if !dir.is_dir() {
            return Err(Error::File {
                path: dir.to_owned(),
                message: if dir.is_file() {
                    "a file: CTranslate2 reads a model folder (a ggml file runs with --engine whispercpp)".into()
                } else {
                    "no such CTranslate2 model folder (run `narrated models install whisper-tiny-en-ct2`, or pass a folder with model.bin)".into()
                },
            });
        }
        let folder = WhisperFolder::check(dir)?;
        let vocab = Vocabulary::new(&folder)?;
        let config = Config {
            device: Device::CPU,
            compute_type: ComputeType::INT8,
            num_threads_per_replica: threads.max(1),
            ..Config::default()
        };
        let model = Whisper::new(dir, config).map_err(|e| Error::File {
            path: dir.join("model.bin"),
            message: format!("CTranslate2 cannot load it: {e}"),
        })?;
        Ok(Self {
            multilingual: model.is_multilingual(),
            mel: Mel::new(folder.n_mels),
            model,
            vocab,
            path: dir.to_owned(),
        })
    }

    /// The model folder.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn fail(&self, what: &str, e: &impl std::fmt::Display) -> Error {
        Error::File {
            path: self.path.clone(),
            message: format!("CTranslate2 {what} failed: {e}"),
        }
    }

    /// Decodes one window of `source` (16 kHz mono) after the text in `history`; times
    /// come back in source samples.
    pub fn decode(
        &self,
        history: &mut History,
        window: &Window,
        source: &[f32],
        rate: u32,
        opts: &DecodeOptions,
    ) -> Result<Vec<Segment>> {
        passes(window, source, rate, |rest, audio| {
            self.pass(history, rest, audio, rate, opts)
        })
    }

    /// One encoder pass over `audio` (the samples of `window`).
    fn pass(
        &self,
        history: &mut History,
        window: &Window,
        audio: &[f32],
        rate: u32,
        opts: &DecodeOptions,
    ) -> Result<Pass> {
        let context = if opts.fit_context {
            fitted_context(audio.len(), rate)
        } else {
            FULL_CONTEXT
        };
        let frames = context as usize * MEL_PER_ENCODER_FRAME;
        let mut features = self.mel.features(audio, frames);
        let input = StorageView::new(&[1, self.mel.n_mels(), frames], &mut features, Device::CPU)
            .map_err(|e| self.fail("input", &e))?;
        let encoded = self
            .model
            .encode(&input, false)
            .map_err(|e| self.fail("encode", &e))?;
        let start = self.start_sequence(&encoded, opts)?;
        let prompt = if opts.previous_text {
            history.prompt(&start, &self.vocab)
        } else {
            start.clone()
        };
        let options = WhisperOptions {
            beam_size: opts.beam.max(1),
            patience: 1.0,
            return_scores: true,
            return_no_speech_prob: true,
            ..WhisperOptions::default()
        };
        let generated = self
            .model
            .generate(
                &encoded,
                &[prompt
                    .iter()
                    .map(|&i| self.vocab.string(i))
                    .collect::<Vec<_>>()],
                &options,
            )
            .map_err(|e| self.fail("generate", &e))?;
        let Some(result) = generated.into_iter().next() else {
            return Err(self.fail("generate", &"no result"));
        };
        let ids = result.sequences_ids.into_iter().next().unwrap_or_default();
        let content_cs = (audio.len() as f64 / f64::from(rate) * 100.0) as i64;
        let cuts = tokens::cut(&ids, &self.vocab, content_cs);
        let verdicts = self.timed_segments(
            &encoded,
            &start,
            &cuts,
            window,
            audio.len(),
            rate,
            result.no_speech_prob,
        )?;
        if opts.previous_text {
            history.record(&cuts, &verdicts, &self.vocab);
        }
        let segments = verdicts
            .into_iter()
            .filter_map(|v| match v {
                Verdict::Kept(s) => Some(s),
                Verdict::Empty | Verdict::Unheard => None,
            })
            .collect();
        let reached = cuts.resume_cs.map_or(audio.len(), |cs| {
            (cs as f64 * 0.01 * f64::from(rate)) as usize
        });
        Ok(Pass {
            segments,
            reached,
            more: cuts.resume_cs.is_some(),
        })
    }

    /// The start sequence: `<|startoftranscript|>`, and for a multilingual model the
    /// language (given, or detected from the audio) and `<|transcribe|>`.
    fn start_sequence(&self, encoded: &StorageView, opts: &DecodeOptions) -> Result<Vec<usize>> {
        let mut prompt = vec![self.vocab.sot];
        if !self.multilingual {
            return Ok(prompt);
        }
        let language = match &opts.language {
            Some(l) => format!("<|{l}|>"),
            None => self
                .model
                .detect_language(encoded)
                .map_err(|e| self.fail("language detection", &e))?
                .into_iter()
                .next()
                .and_then(|d| d.into_iter().next())
                .map(|d| d.language)
                .ok_or_else(|| self.fail("language detection", &"no language"))?,
        };
        let lang = self.vocab.id(&language).ok_or_else(|| Error::File {
            path: self.path.join("vocabulary.txt"),
            message: format!("no `{language}` token: the model does not know that language"),
        })?;
        prompt.push(lang);
        prompt.extend(self.vocab.id("<|transcribe|>"));
        Ok(prompt)
    }

    /// What became of each cut segment, with word times from CTranslate2's alignment of
    /// all their text tokens at once against the pass's encoder frames (after the start
    /// sequence alone, as faster-whisper aligns: the previous text is not aligned).
    #[allow(clippy::too_many_arguments)] // one pass's pieces, all needed here
    fn timed_segments(
        &self,
        encoded: &StorageView,
        start: &[usize],
        cuts: &Cuts,
        window: &Window,
        samples: usize,
        rate: u32,
        no_speech_prob: f32,
    ) -> Result<Vec<Verdict>> {
        let text: Vec<usize> = cuts
            .segments
            .iter()
            .flat_map(|c| c.tokens.iter().copied())
            .collect();
        if text.is_empty() {
            return Ok(Vec::new());
        }
        let aligned = self
            .model
            .align(
                encoded,
                start,
                std::slice::from_ref(&text),
                &[samples / HOP],
                MEDIAN_FILTER_WIDTH,
            )
            .map_err(|e| self.fail("alignment", &e))?;
        let Some(a) = aligned.into_iter().next() else {
            return Err(self.fail("alignment", &"no result"));
        };
        // Where the path enters each text token (and, last, the end of text), cs.
        let mut enter = vec![-1i64; text.len() + 1];
        for step in &a.alignments {
            if let Some(slot) = usize::try_from(step.token_x)
                .ok()
                .and_then(|i| enter.get_mut(i))
                && *slot < 0
            {
                *slot = step.frame_x * CS_PER_ENCODER_FRAME;
            }
        }
        // A token the path never entered (none in practice) takes the time before it.
        for i in 1..enter.len() {
            if enter[i] < 0 {
                enter[i] = enter[i - 1].max(0);
            }
        }
        let mut out = Vec::new();
        let mut k = 0;
        for c in &cuts.segments {
            let timed: Vec<Token> = c
                .tokens
                .iter()
                .enumerate()
                .map(|(j, &id)| {
                    let i = k + j;
                    // The path enters a segment's first token anywhere in the silence
                    // before it (it is aligned with the segment before); the model's own
                    // opening timestamp bounds it from below.
                    let t0 = if j == 0 {
                        enter[i].max(c.start_cs)
                    } else {
                        enter[i]
                    };
                    // Likewise the path can stay in a segment's last token through the
                    // pause after it, up to the next segment's first word; where it
                    // leaves over half a second past the segment's closing timestamp,
                    // that timestamp ends the word (openai/whisper's rule for a last word
                    // "too long").
                    let mut t1 = enter[i + 1];
                    if j + 1 == c.tokens.len() && t1 > c.end_cs + LAST_WORD_SLACK_CS {
                        t1 = c.end_cs;
                    }
                    Token {
                        text: self.vocab.text(&[id]),
                        p: a.text_token_probs.get(i).copied().unwrap_or(0.0),
                        t0: t0.max(0),
                        t1: t1.max(t0),
                        dtw: t1.max(t0),
                    }
                })
                .collect();
            k += c.tokens.len();
            let text = self.vocab.text(&c.tokens).trim().to_owned();
            out.push(if text.is_empty() {
                Verdict::Empty
            } else if unheard(&timed) {
                Verdict::Unheard
            } else {
                Verdict::Kept(segment(
                    window,
                    rate,
                    text,
                    (&timed, spoken_words(&timed)),
                    (c.start_cs, c.end_cs),
                    no_speech_prob,
                ))
            });
        }
        Ok(out)
    }
}

/// How far past its segment's closing timestamp the alignment may end a segment's last
/// word, centiseconds (openai/whisper and faster-whisper allow 0.5 s).
const LAST_WORD_SLACK_CS: i64 = 50;

/// Most previous-text tokens in a prompt: half the decoder's 448 positions, less the
/// `<|startofprev|>` token (openai/whisper's and faster-whisper's limit).
const MAX_PREVIOUS_TOKENS: usize = 223;

/// The text a recording's passes decoded so far, as the next pass's prompt: each kept
/// segment's timestamps and text tokens, as the reference decoder carries them.
#[derive(Clone, Debug, Default)]
pub struct History {
    tokens: Vec<usize>,
}

impl History {
    /// The prompt for the next pass: `<|startofprev|>` and the last
    /// [`MAX_PREVIOUS_TOKENS`] of the history, then `start`; `start` alone while the
    /// history is empty.
    fn prompt(&self, start: &[usize], vocab: &Vocabulary) -> Vec<usize> {
        let mut prompt = Vec::new();
        if let Some(prev) = vocab.sot_prev.filter(|_| !self.tokens.is_empty()) {
            prompt.push(prev);
            let from = self.tokens.len().saturating_sub(MAX_PREVIOUS_TOKENS);
            prompt.extend_from_slice(&self.tokens[from..]);
        }
        prompt.extend_from_slice(start);
        prompt
    }

    /// Adds a pass's kept segments; a pass with an unheard segment (the decoder said text
    /// there is no audio for) resets the history instead, so the next pass starts clean
    /// (faster-whisper's `prompt_reset_on_temperature`, where a fallback marks the same).
    fn record(&mut self, cuts: &Cuts, verdicts: &[Verdict], vocab: &Vocabulary) {
        if verdicts.iter().any(|v| matches!(v, Verdict::Unheard)) {
            self.tokens.clear();
            return;
        }
        for (c, v) in cuts.segments.iter().zip(verdicts) {
            if matches!(v, Verdict::Kept(_)) {
                self.tokens.push(vocab.timestamp_id(c.start_cs));
                self.tokens.extend_from_slice(&c.tokens);
                self.tokens.push(vocab.timestamp_id(c.end_cs));
            }
        }
        // Only the last MAX_PREVIOUS_TOKENS are ever sent; keep a bounded buffer.
        if self.tokens.len() > 4 * MAX_PREVIOUS_TOKENS {
            self.tokens.drain(..self.tokens.len() - MAX_PREVIOUS_TOKENS);
        }
    }
}

/// What became of one cut segment.
enum Verdict {
    /// Kept, timed.
    Kept(Segment),
    /// No text once decoded.
    Empty,
    /// Text the alignment found no audio for (see [`unheard`]).
    Unheard,
}

/// Whether a segment is text the alignment found no audio for: its tokens crossed in
/// less than [`MIN_CS_PER_WORD`] a word. That is how a repetition past the end of the
/// speech looks (the decoder, shown the context's trailing silence, says the last
/// sentence again; the path then runs through all of it in a frame or two).
fn unheard(tokens: &[Token]) -> bool {
    let words = tokens
        .iter()
        .filter(|t| t.text.starts_with(' '))
        .count()
        .max(1) as i64;
    match (tokens.first(), tokens.last()) {
        (Some(first), Some(last)) => last.t1 - first.t0 < MIN_CS_PER_WORD * words,
        _ => true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokens::Cut;

    fn kept() -> Verdict {
        Verdict::Kept(Segment {
            start: 0,
            end: 1,
            text: "a".into(),
            confidence: 0.9,
            no_speech_prob: 0.0,
            words: Vec::new(),
        })
    }

    #[test]
    fn history_carries_kept_text_with_its_timestamps_and_an_unheard_pass_resets_it() {
        let v = tokens::tests::vocab();
        let t = |cs| v.timestamp_id(cs);
        let cuts = Cuts {
            segments: vec![
                Cut {
                    start_cs: 0,
                    end_cs: 100,
                    tokens: vec![0, 1],
                },
                Cut {
                    start_cs: 100,
                    end_cs: 200,
                    tokens: vec![2],
                },
            ],
            resume_cs: None,
        };
        let mut h = History::default();
        h.record(&cuts, &[kept(), Verdict::Empty], &v);
        assert_eq!(
            h.tokens,
            [t(0), 0, 1, t(100)],
            "only kept segments are carried"
        );
        h.record(&cuts, &[kept(), kept()], &v);
        assert_eq!(h.tokens.len(), 4 + 4 + 3);
        h.record(&cuts, &[kept(), Verdict::Unheard], &v);
        assert!(h.tokens.is_empty(), "a hallucinated pass resets the prompt");
        // The buffer stays bounded; the newest tokens are the ones kept.
        for _ in 0..1000 {
            h.record(&cuts, &[kept(), kept()], &v);
        }
        assert!(h.tokens.len() <= 4 * MAX_PREVIOUS_TOKENS);
        assert_eq!(h.tokens[h.tokens.len() - 3..], [t(100), 2, t(200)]);
    }

    fn token(text: &str, t0: i64, t1: i64) -> Token {
        Token {
            text: text.into(),
            p: 0.9,
            t0,
            t1,
            dtw: t1,
        }
    }

    #[test]
    fn a_segment_the_path_crossed_in_a_frame_is_unheard() {
        // "I am going": 3 words in 24 cs is heard; the same in 2 cs is not.
        let heard = [
            token(" I", 0, 10),
            token(" am", 10, 16),
            token(" going", 16, 24),
        ];
        assert!(!unheard(&heard));
        let repeat = [
            token(" I", 100, 102),
            token(" am", 102, 102),
            token(" going", 102, 102),
        ];
        assert!(unheard(&repeat));
        assert!(unheard(&[]));
    }
}
