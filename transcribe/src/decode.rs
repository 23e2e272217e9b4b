//! Running whisper.cpp (through whisper-rs) over windows, and turning its tokens into
//! segments and words.

use super::ffi;
use super::windows::{Edge, Window};
use crate::{Error, Result};
use std::path::{Path, PathBuf};
use whisper_rs::{
    DtwMode, DtwModelPreset, DtwParameters, FullParams, SamplingStrategy, WhisperContext,
    WhisperContextParameters, WhisperState,
};

/// Decoding settings.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodeOptions {
    /// CPU threads for whisper.cpp.
    pub threads: usize,
    /// Spoken language (`en`; `None` = detect, multilingual models only).
    pub language: Option<String>,
    /// Beam width; 1 = greedy with temperature fallback (whisper.cpp's default strategy).
    pub beam: usize,
    /// Encode only the window (plus [`CONTEXT_MARGIN_S`]) instead of 30 s padded with
    /// silence: whisper.cpp's `audio_ctx`. On by default; see [`Decoder::decode`].
    pub fit_context: bool,
}

impl Default for DecodeOptions {
    fn default() -> Self {
        Self {
            threads: std::thread::available_parallelism().map_or(2, std::num::NonZero::get),
            language: Some("en".into()),
            beam: 1,
            fit_context: true,
        }
    }
}

/// Encoder frames per second of audio (Whisper: 1500 frames for 30 s).
const ENCODER_FRAMES_PER_S: f64 = 50.0;

/// Whisper's full encoder context, frames.
const FULL_CONTEXT: i32 = 1500;

/// Audio beyond a window's end that a fitted context still covers, seconds: the decoder
/// sees a little silence after the last word, as it would in a padded 30 s context.
pub const CONTEXT_MARGIN_S: f64 = 1.0;

/// Smallest fitted context, frames (4 s): shorter contexts make tiny.en hallucinate.
const MIN_CONTEXT: i32 = 200;

/// An undecoded tail shorter than this ends a window, seconds (below the VAD's padding
/// on both sides of a word, plus the shortest word).
const MIN_TAIL_S: f64 = 0.5;

/// Most passes over one window (a window is ≤ 28 s; each pass decodes at least a word).
const MAX_PASSES: usize = 8;

/// One decoded word, times in source samples.
#[derive(Clone, Debug, PartialEq)]
pub struct Word {
    /// Onset, source sample.
    pub start: usize,
    /// Offset, source sample.
    pub end: usize,
    /// The word with its punctuation, no leading space.
    pub text: String,
    /// Mean probability of its tokens.
    pub confidence: f32,
}

/// One decoded segment, times in source samples.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    /// Onset, source sample.
    pub start: usize,
    /// Offset, source sample.
    pub end: usize,
    /// The text, trimmed.
    pub text: String,
    /// Mean probability of its text tokens.
    pub confidence: f32,
    /// whisper's no-speech probability of the window the segment came from.
    pub no_speech_prob: f32,
    /// Its words.
    pub words: Vec<Word>,
}

/// A loaded whisper.cpp model.
pub struct Decoder {
    ctx: WhisperContext,
    path: PathBuf,
}

impl Decoder {
    /// Loads a ggml model file (the converted bundled tiny.en, or any whisper.cpp model).
    pub fn load(path: &Path) -> Result<Self> {
        if !path.is_file() {
            return Err(Error::File {
                path: path.to_owned(),
                message: "no such whisper model file (run `narrated models install whisper-tiny-en-ct2`, or pass a whisper.cpp ggml file)".into(),
            });
        }
        ffi::install_log_hook();
        let mut params = WhisperContextParameters::default();
        params.dtw_parameters(DtwParameters {
            mode: dtw_mode(&read_hparams(path)?),
            ..DtwParameters::default()
        });
        let ctx = WhisperContext::new_with_params(path, params).map_err(|e| Error::File {
            path: path.to_owned(),
            message: format!("whisper.cpp cannot load it as a ggml model: {e}"),
        })?;
        Ok(Self {
            ctx,
            path: path.to_owned(),
        })
    }

    /// The model file.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn fail(&self, e: &whisper_rs::WhisperError) -> Error {
        Error::File {
            path: self.path.clone(),
            message: format!("whisper.cpp failed: {e}"),
        }
    }

    /// Decoding state (whisper.cpp's compute buffers, ~130 MB for tiny): made once per
    /// recording and reused by every window.
    pub fn state(&self) -> Result<WhisperState> {
        self.ctx.create_state().map_err(|e| self.fail(&e))
    }

    /// Decodes one window of `source` (16 kHz mono) in `state`; times come back in
    /// source samples.
    ///
    /// With [`DecodeOptions::fit_context`] the encoder sees only the window plus
    /// [`CONTEXT_MARGIN_S`] (whisper.cpp's `audio_ctx`), so its cost follows the audio
    /// rather than a fixed 30 s. A fitted context makes the decoder stop before the end
    /// more often than a padded one; whisper.cpp would then re-encode a whole context for
    /// the tail, so this drives the seek loop itself: one encoder pass per call, and the
    /// undecoded tail, if whisper.cpp asked for more and it is long enough to hold a word,
    /// is decoded as a window of its own with a context fitted to it.
    pub fn decode(
        &self,
        state: &mut WhisperState,
        window: &Window,
        source: &[f32],
        rate: u32,
        opts: &DecodeOptions,
    ) -> Result<Vec<Segment>> {
        if !opts.fit_context {
            // whisper.cpp's own seek loop over a padded 30 s context.
            let audio = window.samples(source);
            let params = full_params(opts, audio.len(), rate);
            state.full(params, &audio).map_err(|e| self.fail(&e))?;
            return Ok(self.segments(state, window, rate));
        }
        let mut out = Vec::new();
        let mut rest = window.clone();
        for _ in 0..MAX_PASSES {
            let audio = rest.samples(source);
            let params = full_params(opts, audio.len(), rate);
            let more = ffi::full_one_pass(state, params, &audio).map_err(|e| self.fail(&e))?;
            let reached = reached(state, rate);
            out.extend(self.segments(state, &rest, rate));
            let tail = rest.len.saturating_sub(reached);
            if !more || reached == 0 || (tail as f64) < MIN_TAIL_S * f64::from(rate) {
                break;
            }
            rest = rest.tail(reached);
        }
        Ok(out)
    }

    fn segments(&self, state: &WhisperState, window: &Window, rate: u32) -> Vec<Segment> {
        let eot = self.ctx.token_eot();
        // whisper.cpp times are centiseconds of window time.
        let at = |cs: i64, edge: Edge| {
            window.to_source((cs.max(0) as f64 * 0.01 * f64::from(rate)) as usize, edge)
        };
        let mut out = Vec::new();
        for seg in state.as_iter() {
            let tokens: Vec<Token> = (0..seg.n_tokens())
                .filter_map(|i| seg.get_token(i))
                .filter(|t| t.token_id() < eot) // timestamps, <|endoftext|>, other specials
                .filter_map(|t| {
                    let d = t.token_data();
                    Some(Token {
                        text: t.to_str_lossy().ok()?.into_owned(),
                        p: d.p,
                        t0: d.t0,
                        t1: d.t1,
                        dtw: d.t_dtw,
                    })
                })
                .collect();
            let text = seg
                .to_str_lossy()
                .map(|t| t.trim().to_owned())
                .unwrap_or_default();
            if text.is_empty() {
                continue;
            }
            let words = group_words(&tokens)
                .into_iter()
                .map(|w| Word {
                    start: at(w.start_cs, Edge::Start),
                    end: at(w.end_cs, Edge::End),
                    text: w.text,
                    confidence: w.confidence,
                })
                .filter(|w| w.text.chars().any(char::is_alphanumeric))
                .collect::<Vec<_>>();
            // A segment spans its words: whisper's segment timestamps are coarser (a
            // segment often "starts" where the previous one ended, seconds before speech).
            let (start, end) = match (words.first(), words.iter().map(|w| w.end).max()) {
                (Some(first), Some(last)) => (first.start, last),
                _ => (
                    at(seg.start_timestamp(), Edge::Start),
                    at(seg.end_timestamp(), Edge::End),
                ),
            };
            out.push(Segment {
                start,
                end,
                text,
                confidence: mean(&tokens.iter().map(|t| t.p).collect::<Vec<_>>()),
                no_speech_prob: seg.no_speech_probability(),
                words,
            });
        }
        out
    }
}

/// whisper.cpp's settings for one call over `samples` of audio.
fn full_params(opts: &DecodeOptions, samples: usize, rate: u32) -> FullParams<'_, '_> {
    let strategy = if opts.beam > 1 {
        SamplingStrategy::BeamSearch {
            beam_size: opts.beam as i32,
            patience: -1.0,
        }
    } else {
        SamplingStrategy::Greedy { best_of: 1 }
    };
    let mut params = FullParams::new(strategy);
    params.set_n_threads(opts.threads as i32);
    params.set_language(opts.language.as_deref());
    params.set_token_timestamps(true);
    // Windows are independent: no prompt carried over (a hallucination cannot spread).
    params.set_no_context(true);
    params.set_print_special(false);
    params.set_print_progress(false);
    params.set_print_realtime(false);
    params.set_print_timestamps(false);
    if opts.fit_context {
        params.set_audio_ctx(fitted_context(samples, rate));
    }
    params
}

/// How far (window samples) the segments in `state` reach: where the next pass starts.
fn reached(state: &WhisperState, rate: u32) -> usize {
    let cs = state
        .as_iter()
        .map(|s| s.end_timestamp())
        .max()
        .unwrap_or(0);
    (cs.max(0) as f64 * 0.01 * f64::from(rate)) as usize
}

/// The encoder context for `samples` of audio at `rate`: the audio plus
/// [`CONTEXT_MARGIN_S`], at least [`MIN_CONTEXT`], at most Whisper's 30 s, in whole
/// multiples of 8 frames.
fn fitted_context(samples: usize, rate: u32) -> i32 {
    let s = samples as f64 / f64::from(rate) + CONTEXT_MARGIN_S;
    let frames = (s * ENCODER_FRAMES_PER_S).ceil() as i32;
    ((frames + 7) / 8 * 8).clamp(MIN_CONTEXT, FULL_CONTEXT)
}

/// A text token of a segment, times in centiseconds of window time.
#[derive(Clone, Debug, PartialEq)]
struct Token {
    text: String,
    p: f32,
    /// Start and end from whisper's timestamp-token heuristic.
    t0: i64,
    t1: i64,
    /// Where the DTW path over the alignment heads leaves the token (-1 = not computed).
    dtw: i64,
}

/// A word assembled from tokens, centiseconds of window time.
#[derive(Clone, Debug, PartialEq)]
struct TimedText {
    start_cs: i64,
    end_cs: i64,
    text: String,
    confidence: f32,
}

/// Groups tokens into words — a token starting with a space opens a word, punctuation
/// joins the word before it — and times them.
///
/// The DTW time of a token marks where the alignment path *leaves* it (measured against
/// the simulator's known word onsets: a word begins where the previous token ends, within
/// a few tens of milliseconds, while whisper's heuristic `t0` runs 200–350 ms early). So a
/// word starts at the DTW time of the token before it and ends at the DTW time of its own
/// last token. The first word of a segment has no token before it and keeps the
/// heuristic `t0`; without DTW (`dtw < 0`) the heuristic times are used throughout.
fn group_words(tokens: &[Token]) -> Vec<TimedText> {
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for (i, t) in tokens.iter().enumerate() {
        let is_punct = t.text.trim().chars().all(|c| c.is_ascii_punctuation());
        match groups.last_mut() {
            Some(g) if !t.text.starts_with(' ') || is_punct => g.push(i),
            _ => groups.push(vec![i]),
        }
    }
    groups
        .iter()
        .map(|g| {
            let (first, last) = (&tokens[g[0]], &tokens[g[g.len() - 1]]);
            let before = g[0].checked_sub(1).map(|i| &tokens[i]);
            let start_cs = match before {
                Some(b) if b.dtw >= 0 => b.dtw,
                _ => first.t0,
            };
            let end_cs = if last.dtw >= 0 { last.dtw } else { last.t1 };
            TimedText {
                start_cs,
                end_cs: end_cs.max(start_cs),
                text: g
                    .iter()
                    .map(|&i| tokens[i].text.as_str())
                    .collect::<String>()
                    .trim()
                    .to_owned(),
                confidence: mean(&g.iter().map(|&i| tokens[i].p).collect::<Vec<_>>()),
            }
        })
        .collect()
}

/// The hyper-parameters in a ggml Whisper file's header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Hparams {
    /// Vocabulary size (51 864 for English-only models).
    pub n_vocab: i32,
    /// Encoder layers.
    pub n_audio_layer: i32,
    /// Decoder layers.
    pub n_text_layer: i32,
}

/// Reads the header of a whisper.cpp ggml file (magic, then 11 little-endian i32).
pub fn read_hparams(path: &Path) -> Result<Hparams> {
    use std::io::Read as _;
    let mut head = [0u8; 48];
    fs_err::File::open(path)?
        .read_exact(&mut head)
        .map_err(|e| Error::File {
            path: path.to_owned(),
            message: format!("too short for a ggml header: {e}"),
        })?;
    let word = |i: usize| {
        i32::from_le_bytes([
            head[4 * i],
            head[4 * i + 1],
            head[4 * i + 2],
            head[4 * i + 3],
        ])
    };
    if word(0) as u32 != 0x6767_6d6c {
        return Err(Error::File {
            path: path.to_owned(),
            message: "not a whisper.cpp ggml file (magic 0x67676d6c missing at offset 0)".into(),
        });
    }
    Ok(Hparams {
        n_vocab: word(1),
        n_audio_layer: word(5),
        n_text_layer: word(9),
    })
}

/// Word timestamps come from dynamic time warping over the cross-attention of the
/// alignment heads (the reference Whisper's method; whisper.cpp ships the head lists of the
/// standard models). The model is recognized by its layer counts; an unknown architecture uses
/// the top half of the decoder layers.
fn dtw_mode(h: &Hparams) -> DtwMode<'static> {
    let en = h.n_vocab == 51_864;
    let preset = match (h.n_audio_layer, h.n_text_layer, en) {
        (4, 4, true) => DtwModelPreset::TinyEn,
        (4, 4, false) => DtwModelPreset::Tiny,
        (6, 6, true) => DtwModelPreset::BaseEn,
        (6, 6, false) => DtwModelPreset::Base,
        (12, 12, true) => DtwModelPreset::SmallEn,
        (12, 12, false) => DtwModelPreset::Small,
        (24, 24, true) => DtwModelPreset::MediumEn,
        (24, 24, false) => DtwModelPreset::Medium,
        (32, 4, _) => DtwModelPreset::LargeV3Turbo,
        (32, 32, _) if h.n_vocab >= 51_866 => DtwModelPreset::LargeV3,
        (32, 32, _) => DtwModelPreset::LargeV2,
        _ => {
            return DtwMode::TopMost {
                n_top: (h.n_text_layer / 2).max(1),
            };
        }
    };
    DtwMode::ModelPreset {
        model_preset: preset,
    }
}

fn mean(x: &[f32]) -> f32 {
    if x.is_empty() {
        0.0
    } else {
        x.iter().sum::<f32>() / x.len() as f32
    }
}
