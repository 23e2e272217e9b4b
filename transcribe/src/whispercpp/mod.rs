//! The whisper.cpp engine (through whisper-rs): ggml model files, the fitted encoder
//! context driven one pass at a time, DTW word times over the alignment heads.

mod ffi;

use crate::decode::{
    DecodeOptions, MIN_CS_PER_WORD, Pass, Segment, TimedText, Token, fitted_context, passes,
    segment, spoken_words,
};
use crate::windows::Window;
use crate::{Error, Result};
use std::path::{Path, PathBuf};
use whisper_rs::{
    DtwMode, DtwModelPreset, DtwParameters, FullParams, SamplingStrategy, WhisperContext,
    WhisperContextParameters, WhisperState,
};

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
    /// source samples. With [`DecodeOptions::fit_context`] the encoder sees only the
    /// window plus the margin (whisper.cpp's `audio_ctx`) and [`passes`] drives the seek
    /// loop; without it whisper.cpp runs its own over a padded 30 s context.
    pub fn decode(
        &self,
        state: &mut WhisperState,
        window: &Window,
        source: &[f32],
        rate: u32,
        opts: &DecodeOptions,
    ) -> Result<Vec<Segment>> {
        if !opts.fit_context {
            let audio = window.samples(source);
            let params = full_params(opts, audio.len(), rate);
            state.full(params, &audio).map_err(|e| self.fail(&e))?;
            return Ok(self.segments(state, window, rate));
        }
        passes(window, source, rate, |rest, audio| {
            let params = full_params(opts, audio.len(), rate);
            let more = ffi::full_one_pass(state, params, audio).map_err(|e| self.fail(&e))?;
            Ok(Pass {
                segments: self.segments(state, rest, rate),
                reached: reached(state, rate),
                more,
            })
        })
    }

    /// The segments whisper.cpp left in `state` (its times: centiseconds of window time).
    fn segments(&self, state: &WhisperState, window: &Window, rate: u32) -> Vec<Segment> {
        let eot = self.ctx.token_eot();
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
            let words = spoken_words(&tokens);
            if unheard(&tokens, &words) {
                tracing::debug!(text, "segment the alignment found no audio for: dropped");
                continue;
            }
            out.push(segment(
                window,
                rate,
                text,
                (&tokens, words),
                (seg.start_timestamp(), seg.end_timestamp()),
                seg.no_speech_probability(),
            ));
        }
        out
    }
}

/// Whether a segment is text the alignment found no audio for, as the CT2 engine judges
/// it: its words crossed in less than [`MIN_CS_PER_WORD`] a word. whisper.cpp's DTW says
/// where the path leaves each token, not where it enters the first, so the time is
/// measured over the words after the first (from the first word's end to the last's).
/// That is how a repetition in the trailing silence looks: seed 2's P04 of `make
/// bench-transcribe-sessions`, "I'm going to lie down for a bit" decoded a second time in
/// the same pass, its last seven words aligned into 4 cs. Without DTW times (`dtw < 0`),
/// or with one word, nothing is judged. `words` are the tokens' [`spoken_words`].
fn unheard(tokens: &[Token], words: &[TimedText]) -> bool {
    if tokens.iter().any(|t| t.dtw < 0) {
        return false;
    }
    match (words.get(1), words.last()) {
        (Some(second), Some(last)) => {
            last.end_cs - second.start_cs < MIN_CS_PER_WORD * (words.len() as i64 - 1)
        }
        _ => false,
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
    // The state keeps the decoded text as the next call's prompt (`prompt_past`) unless
    // told not to; whisper.cpp leaves out the text of a pass it judged no speech.
    params.set_no_context(!opts.previous_text);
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

#[cfg(test)]
mod tests {
    use super::*;

    fn token(text: &str, t0: i64, dtw: i64) -> Token {
        Token {
            text: text.into(),
            p: 0.9,
            t0,
            t1: t0 + 10,
            dtw,
        }
    }

    /// The engine's judgment of a segment of `tokens`.
    fn judged(tokens: &[Token]) -> bool {
        unheard(tokens, &spoken_words(tokens))
    }

    #[test]
    fn a_repetition_aligned_into_a_few_frames_is_unheard() {
        // "I'm going to lie": heard over 2 s; said again, its last three words in 3 cs.
        let heard = [
            token(" I", 0, 40),
            token("'m", 40, 80),
            token(" going", 80, 120),
            token(" to", 120, 150),
            token(" lie", 150, 200),
        ];
        assert!(!judged(&heard));
        let again = [
            token(" I", 160, 190),
            token("'m", 190, 201),
            token(" going", 201, 201),
            token(" to", 201, 202),
            token(" lie", 202, 204),
        ];
        assert!(judged(&again));
        // One word, or no DTW times, is not judged.
        assert!(!judged(&again[..2]));
        let no_dtw: Vec<Token> = again
            .iter()
            .map(|t| Token {
                dtw: -1,
                ..t.clone()
            })
            .collect();
        assert!(!judged(&no_dtw));
    }
}
