//! Decoding windows with either engine, and what both share: the settings, the fitted
//! encoder context, the pass loop over a window, and turning timed tokens into words.
//!
//! Two engines run the same Whisper weights: [`crate::whispercpp`] (whisper.cpp through
//! whisper-rs, ggml files) and [`crate::ct2`] (CTranslate2 through ct2rs, the CT2 folder
//! itself). They differ in how a pass is run and where token times come from; everything
//! around them — VAD, windows, the pass loop, words, the transcript table — is one code
//! path, so the two produce the same outputs and are tested alike.

use crate::windows::Window;
use crate::{Error, Result, ct2, whispercpp};
use std::fmt;
use std::path::Path;
use std::str::FromStr;

/// Which implementation runs Whisper.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Engine {
    /// CTranslate2 (faster-whisper's engine and, by default, its very library build),
    /// int8 on CPU: reads a CT2 model folder. The default: on `make bench-transcribe` it
    /// decodes at faster-whisper's speed, faster than whisper.cpp, at a pooled WER no
    /// worse than either (README).
    #[default]
    Ct2,
    /// whisper.cpp: reads a ggml model file.
    WhisperCpp,
}

impl Engine {
    /// The engine a model path is for: a folder is a CTranslate2 model, a file a ggml one.
    #[must_use]
    pub fn for_model(path: &Path) -> Self {
        if path.is_dir() {
            Self::Ct2
        } else {
            Self::WhisperCpp
        }
    }

    /// The name used on the command line and in reports.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Ct2 => "ct2",
            Self::WhisperCpp => "whispercpp",
        }
    }
}

impl fmt::Display for Engine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.name()) // pad: honours width and alignment in tables
    }
}

impl FromStr for Engine {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "ct2" | "ctranslate2" => Ok(Self::Ct2),
            "whispercpp" | "whisper.cpp" => Ok(Self::WhisperCpp),
            other => Err(format!("unknown engine `{other}` (ct2 or whispercpp)")),
        }
    }
}

/// Decoding settings.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodeOptions {
    /// CPU threads for the engine.
    pub threads: usize,
    /// Spoken language (`en`; `None` = detect, multilingual models only).
    pub language: Option<String>,
    /// Beam width; 1 = greedy (whisper.cpp adds its temperature fallback).
    pub beam: usize,
    /// Encode only the window (plus [`CONTEXT_MARGIN_S`]) instead of 30 s padded with
    /// silence. On by default; see [`passes`].
    pub fit_context: bool,
    /// Prompt each pass with the text decoded before it in the recording (openai/whisper's
    /// and faster-whisper's `condition_on_previous_text`). Off by default, as in
    /// `WhisperX`: on `make bench-transcribe`'s five recordings the prompt raised the
    /// pooled WER of both engines (CT2 greedy 11.3 % → 12.1 %) by carrying one misheard
    /// word into every later sentence that has it, and over an hour of narration it is
    /// how a hallucination repeats. When on, a pass judged a hallucination resets it.
    pub previous_text: bool,
}

impl Default for DecodeOptions {
    fn default() -> Self {
        Self {
            threads: std::thread::available_parallelism().map_or(2, std::num::NonZero::get),
            language: Some("en".into()),
            beam: 1,
            fit_context: true,
            previous_text: false,
        }
    }
}

/// Encoder frames per second of audio (Whisper: 1500 frames for 30 s).
pub(crate) const ENCODER_FRAMES_PER_S: f64 = 50.0;

/// Whisper's full encoder context, frames.
pub(crate) const FULL_CONTEXT: i32 = 1500;

/// Audio beyond a window's end that a fitted context still covers, seconds: the decoder
/// sees a little silence after the last word, as it would in a padded 30 s context.
pub const CONTEXT_MARGIN_S: f64 = 1.0;

/// Smallest fitted context, frames (4 s): shorter contexts make tiny.en hallucinate.
const MIN_CONTEXT: i32 = 200;

/// An undecoded tail shorter than this ends a window, seconds (below the VAD's padding
/// on both sides of a word, plus the shortest word).
const MIN_TAIL_S: f64 = 0.5;

/// Shortest aligned time per word of a segment that has audio behind it, centiseconds:
/// even fast speech spends over 150 ms a word. Less is text the alignment found no audio
/// for (each engine's `unheard`).
pub(crate) const MIN_CS_PER_WORD: i64 = 5;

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

/// A loaded model of either engine.
pub enum Decoder {
    /// whisper.cpp.
    WhisperCpp(whispercpp::Decoder),
    /// CTranslate2 (boxed: its vocabulary and mel bank make it the larger).
    Ct2(Box<ct2::Decoder>),
}

/// Per-recording decoding state, carried from window to window in time order: the text
/// decoded so far (the previous-text prompt) and, for whisper.cpp, its compute buffers.
pub enum State {
    /// whisper.cpp's state (it keeps the prompt history itself).
    WhisperCpp(Box<whisper_rs::WhisperState>),
    /// The CTranslate2 engine's prompt history.
    Ct2(ct2::History),
}

impl Decoder {
    /// Loads `path` with `engine`: a ggml file for whisper.cpp, a CTranslate2 folder for
    /// CT2. `threads` is fixed at load for CT2 (its thread pool), per call for whisper.cpp.
    pub fn load(engine: Engine, path: &Path, threads: usize) -> Result<Self> {
        match engine {
            Engine::WhisperCpp => {
                if path.is_dir() {
                    return Err(Error::File {
                        path: path.to_owned(),
                        message: "a folder: whisper.cpp reads a ggml file (a CTranslate2 folder runs with --engine ct2)".into(),
                    });
                }
                Ok(Self::WhisperCpp(whispercpp::Decoder::load(path)?))
            }
            Engine::Ct2 => Ok(Self::Ct2(Box::new(ct2::Decoder::load(path, threads)?))),
        }
    }

    /// The engine.
    #[must_use]
    pub const fn engine(&self) -> Engine {
        match self {
            Self::WhisperCpp(_) => Engine::WhisperCpp,
            Self::Ct2(_) => Engine::Ct2,
        }
    }

    /// The model file or folder.
    #[must_use]
    pub fn path(&self) -> &Path {
        match self {
            Self::WhisperCpp(d) => d.path(),
            Self::Ct2(d) => d.path(),
        }
    }

    /// State for one recording, reused by every window.
    pub fn state(&self) -> Result<State> {
        match self {
            Self::WhisperCpp(d) => Ok(State::WhisperCpp(Box::new(d.state()?))),
            Self::Ct2(_) => Ok(State::Ct2(ct2::History::default())),
        }
    }

    /// Decodes one window of `source` (16 kHz mono); times come back in source samples.
    pub fn decode(
        &self,
        state: &mut State,
        window: &Window,
        source: &[f32],
        rate: u32,
        opts: &DecodeOptions,
    ) -> Result<Vec<Segment>> {
        match (self, state) {
            (Self::WhisperCpp(d), State::WhisperCpp(s)) => d.decode(s, window, source, rate, opts),
            (Self::Ct2(d), State::Ct2(h)) => d.decode(h, window, source, rate, opts),
            _ => Err(Error::File {
                path: self.path().to_owned(),
                message: "decoding state made by the other engine".into(),
            }),
        }
    }
}

/// What one encoder pass over (the rest of) a window gave.
pub(crate) struct Pass {
    /// Its segments, on the source clock.
    pub segments: Vec<Segment>,
    /// How far into the pass's audio its complete segments reach, samples.
    pub reached: usize,
    /// Whether the engine left audio undecoded after `reached`.
    pub more: bool,
}

/// Decodes a window pass by pass with `one_pass`.
///
/// With a fitted context (see [`fitted_context`]) the encoder's cost follows the audio
/// rather than a fixed 30 s. A fitted context makes the decoder stop before the end more
/// often than a padded one; whisper.cpp would then re-encode a whole context for the
/// tail, and CTranslate2 has no seek loop at all, so this drives it: one encoder pass per
/// call, and the undecoded tail, if the engine left one long enough to hold a word, is
/// decoded as a window of its own with a context fitted to it.
pub(crate) fn passes(
    window: &Window,
    source: &[f32],
    rate: u32,
    mut one_pass: impl FnMut(&Window, &[f32]) -> Result<Pass>,
) -> Result<Vec<Segment>> {
    let mut out = Vec::new();
    let mut rest = window.clone();
    for _ in 0..MAX_PASSES {
        let audio = rest.samples(source);
        let pass = one_pass(&rest, &audio)?;
        tracing::debug!(
            samples = rest.len,
            reached = pass.reached,
            more = pass.more,
            segments = pass.segments.len(),
            "decoder pass"
        );
        let min_tail = (MIN_TAIL_S * f64::from(rate)) as usize;
        let resume = if pass.more && pass.reached > 0 {
            Some(pass.reached)
        } else {
            skipped_speech(&rest, &pass.segments)
        }
        .filter(|&at| rest.len.saturating_sub(at) >= min_tail);
        out.extend(pass.segments);
        let Some(at) = resume else { break };
        rest = rest.tail(at);
    }
    Ok(out)
}

/// Where a pass that ended left speech undecoded: the window offset of the first piece
/// (a VAD speech region) that begins after the pass's last word, if the pass said any.
///
/// The decoder can close a window early: on seed 3's P04 of `make
/// bench-transcribe-sessions` whisper.cpp's last timestamp of a 21 s window of six
/// regions was 23.2 s, past the audio, with two regions and their nine words never
/// decoded. A piece starts in a silence the VAD found, so decoding again from there
/// cuts no word — unlike resuming after the last word's aligned end, which in dense
/// speech dropped a sentence (`docs/notes/experiments.md`).
fn skipped_speech(rest: &Window, segments: &[Segment]) -> Option<usize> {
    let last = segments
        .iter()
        .flat_map(|s| &s.words)
        .map(|w| w.end)
        .max()?;
    rest.pieces.iter().find(|p| p.src >= last).map(|p| p.at)
}

/// The encoder context for `samples` of audio at `rate`: the audio plus
/// [`CONTEXT_MARGIN_S`], at least [`MIN_CONTEXT`], at most Whisper's 30 s, in whole
/// multiples of 8 frames.
pub(crate) fn fitted_context(samples: usize, rate: u32) -> i32 {
    let s = samples as f64 / f64::from(rate) + CONTEXT_MARGIN_S;
    let frames = (s * ENCODER_FRAMES_PER_S).ceil() as i32;
    ((frames + 7) / 8 * 8).clamp(MIN_CONTEXT, FULL_CONTEXT)
}

/// A text token of a segment, times in centiseconds of window time.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Token {
    pub text: String,
    pub p: f32,
    /// Where the token starts and ends by the engine's first estimate (whisper.cpp: its
    /// timestamp-token heuristic; CT2: the alignment path's entry into it and the next).
    pub t0: i64,
    pub t1: i64,
    /// Where the alignment path leaves the token (-1 = not computed).
    pub dtw: i64,
}

/// A word assembled from tokens, centiseconds of window time.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct TimedText {
    pub start_cs: i64,
    pub end_cs: i64,
    pub text: String,
    pub confidence: f32,
}

/// Groups tokens into words — a token starting with a space opens a word, punctuation
/// joins the word before it — and times them.
///
/// The DTW time of a token marks where the alignment path *leaves* it (measured against
/// the simulator's known word onsets: a word begins where the previous token ends, within
/// a few tens of milliseconds, while whisper's heuristic `t0` runs 200–350 ms early). So a
/// word starts at the DTW time of the token before it and ends at the DTW time of its own
/// last token. The first word of a segment has no token before it and keeps `t0`; without
/// DTW (`dtw < 0`) the first estimates are used throughout.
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

/// A segment's timed words ([`group_words`]) that say something: those with a letter or
/// digit. Both engines judge a segment on these ([`segment`], their whole-segment rules).
pub(crate) fn spoken_words(tokens: &[Token]) -> Vec<TimedText> {
    group_words(tokens)
        .into_iter()
        .filter(|w| w.text.chars().any(char::is_alphanumeric))
        .collect()
}

/// A segment of `window` from its timed tokens and their [`spoken_words`] (centiseconds
/// of window time), spanning its words; `fallback` (centiseconds) when no word survives.
pub(crate) fn segment(
    window: &Window,
    rate: u32,
    text: String,
    (tokens, timed): (&[Token], Vec<TimedText>),
    fallback: (i64, i64),
    no_speech_prob: f32,
) -> Segment {
    use crate::windows::Edge;
    let sample = |cs: i64| (cs.max(0) as f64 * 0.01 * f64::from(rate)) as usize;
    let at = |cs: i64, edge: Edge| window.to_source(sample(cs), edge);
    let heard = without_unheard_runs(&timed);
    // Where words were dropped, the text is what is left of them.
    let text = if heard.len() < timed.len() {
        heard
            .iter()
            .map(|w| w.text.as_str())
            .collect::<Vec<_>>()
            .join(" ")
    } else {
        text
    };
    let words = heard
        .into_iter()
        .map(|w| {
            let (start, end) = window.to_source_span(sample(w.start_cs), sample(w.end_cs));
            Word {
                start,
                end,
                text: w.text,
                confidence: w.confidence,
            }
        })
        .collect::<Vec<_>>();
    // A segment spans its words: whisper's segment timestamps are coarser (a segment
    // often "starts" where the previous one ended, seconds before speech).
    let (start, end) = match (words.first(), words.iter().map(|w| w.end).max()) {
        (Some(first), Some(last)) => (first.start, last),
        _ => (at(fallback.0, Edge::Start), at(fallback.1, Edge::End)),
    };
    Segment {
        start,
        end,
        text,
        confidence: mean(&tokens.iter().map(|t| t.p).collect::<Vec<_>>()),
        no_speech_prob,
        words,
    }
}

/// Fewest consecutive words crossed in no time that make a run of unheard text.
const UNHEARD_RUN: usize = 3;

/// `words` without every run of [`UNHEARD_RUN`] or more consecutive words that the
/// alignment crossed in under [`MIN_CS_PER_WORD`] each: text the decoder wrote with no
/// audio behind it, inside a segment that also holds real words (beam search on seed 6
/// of the bench's recordings: "I have to answer an email from work" said twice more
/// after the real sentence, twelve words at two instants), which the whole-segment
/// rules of the engines do not see.
fn without_unheard_runs(words: &[TimedText]) -> Vec<TimedText> {
    let fleeting = |w: &TimedText| w.end_cs - w.start_cs < MIN_CS_PER_WORD;
    let mut keep = vec![true; words.len()];
    let mut i = 0;
    while i < words.len() {
        let run = words[i..].iter().take_while(|w| fleeting(w)).count();
        if run >= UNHEARD_RUN {
            keep[i..i + run].iter_mut().for_each(|k| *k = false);
        }
        i += run.max(1);
    }
    words
        .iter()
        .zip(keep)
        .filter(|&(_, k)| k)
        .map(|(w, _)| w.clone())
        .collect()
}

pub(crate) fn mean(x: &[f32]) -> f32 {
    if x.is_empty() {
        0.0
    } else {
        x.iter().sum::<f32>() / x.len() as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn word(text: &str, start_cs: i64, end_cs: i64) -> TimedText {
        TimedText {
            start_cs,
            end_cs,
            text: text.into(),
            confidence: 0.9,
        }
    }

    /// A pass that ends before the window's last speech regions is followed by one from
    /// the first region after its last word; a pass without words ends the window.
    #[test]
    fn speech_a_pass_skipped_is_decoded_from_its_region() {
        use crate::windows::Piece;
        let piece = |src, at| Piece {
            src,
            len: 1_000,
            at,
        };
        let window = Window {
            pieces: vec![piece(10_000, 0), piece(20_000, 1_300), piece(30_000, 2_600)],
            len: 3_600,
        };
        let said = |src: usize| Segment {
            start: src,
            end: src + 500,
            text: "word".into(),
            confidence: 0.9,
            no_speech_prob: 0.0,
            words: vec![Word {
                start: src,
                end: src + 500,
                text: "word".into(),
                confidence: 0.9,
            }],
        };
        let source = vec![0.0f32; 40_000];
        let mut calls = Vec::new();
        let segments = passes(&window, &source, 1_000, |rest, _| {
            calls.push(rest.pieces.first().map_or(0, |p| p.src));
            // The first pass stops after the first region, saying it is done.
            let segments = match calls.len() {
                1 => vec![said(10_100)],
                _ => vec![said(20_100), said(30_100)],
            };
            Ok(Pass {
                segments,
                reached: 4_000,
                more: false,
            })
        })
        .unwrap();
        assert_eq!(calls, [10_000, 20_000]);
        assert_eq!(segments.len(), 3);
        let mut calls = 0;
        let none = passes(&window, &source, 1_000, |_, _| {
            calls += 1;
            Ok(Pass {
                segments: Vec::new(),
                reached: 0,
                more: false,
            })
        })
        .unwrap();
        assert!(none.is_empty());
        assert_eq!(calls, 1);
    }

    #[test]
    fn a_run_of_words_crossed_in_no_time_is_dropped_and_short_words_are_not() {
        let said = [
            word("email", 100, 140),
            word("from", 140, 170),
            word("work", 170, 210),
            // Said again with no audio behind it.
            word("I", 210, 210),
            word("have", 210, 210),
            word("to", 210, 211),
            word("answer", 211, 230),
            // Two quick words in a row are speech, not a run.
            word("a", 230, 233),
            word("the", 233, 236),
            word("bit", 236, 260),
        ];
        let heard = without_unheard_runs(&said);
        let kept: Vec<&str> = heard.iter().map(|w| w.text.as_str()).collect();
        assert_eq!(kept, ["email", "from", "work", "answer", "a", "the", "bit"]);
        assert_eq!(without_unheard_runs(&said[..3]), said[..3].to_vec());
    }
}
