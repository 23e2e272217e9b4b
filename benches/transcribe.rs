//! Transcription speed and accuracy on 2 cores, side by side with faster-whisper (PyPI)
//! on the same Whisper tiny.en weights and the same audio (`benches/faster_whisper_peer.py`).
//!
//! `make bench-transcribe` (installs the pinned peer) or `cargo bench --bench transcribe`.
//! The audio is dense self-narration — espeak-ng sentences back to back with 0.4–0.9 s
//! pauses, room noise — so decoding, not silence skipping, dominates. Five such
//! recordings (≈100 s each), one per seed in [`SEEDS`]: on one recording a few words sit
//! on a decision boundary (tiny.en hears "water" or "wager" depending on where its 30 s
//! window starts), so a WER difference of two or three words is noise; the pooled WER over
//! all five, with its spread, is what compares. Every line transcribes each recording
//! once; RTF is its total time over the total audio.
//!
//! Both sides run VAD and word timestamps on 2 threads, greedy and beam 5, each with its
//! defaults (faster-whisper: a previous-text prompt and temperature fallback; ours:
//! neither); ours also runs in a padded 30 s context and greedy with the previous-text
//! prompt, for comparison. Both of our engines run (CTranslate2
//! and whisper.cpp); the ratio on the peer's lines is against our default engine at the
//! same beam.
//!
//! Every line's words (start time and text), the references and the WAVs are written to
//! `target/bench-transcribe/`, so a WER difference can be read word by word.
//!
//! ```sh
//! cargo bench --bench transcribe --profile dev -- [--seeds 3,1,2,4,5] [--beams 1,5]
//!     [--engines ct2,whispercpp] [--fitted-only] [--no-peer]
//! ```
//! `--seeds` draws other or more recordings (a narrower question over more audio: e.g.
//! `--seeds 1-15 --beams 5 --engines ct2 --fitted-only` for the default engine's beam 5
//! against the peer's); `--fitted-only` runs only our default context, no prompt;
//! `--no-peer` leaves faster-whisper out. Beside each peer line, our default engine's
//! paired WER difference and its 95 % interval over the recordings ([`paired`]).
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: a panic is its failure report

use narrated_dataset::NoProgress;
use narrated_simulate::audio::{AUDIO_RATE, SoundScene, Speech, Voice, speak_words};
use narrated_simulate::imu::Clock;
use narrated_transcribe::{
    self as transcribe, TranscribeOptions,
    decode::{DecodeOptions, Decoder, Engine},
    quality::{self, TimedWord},
};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// The recordings' seeds: 3, the audio the issue measured, and the next integers
/// around it, not chosen by any result.
const SEEDS: [u64; 5] = [3, 1, 2, 4, 5];

const SENTENCES: [&str; 12] = [
    "I'm going to get some water from the kitchen",
    "okay pouring some water into the glass",
    "now I'm walking over to the sofa",
    "time to sit down and relax for a bit",
    "let me check my laptop for new emails",
    "I have to answer an email from work",
    "now I'm picking up the phone to make a call",
    "I'll put this book back on the shelf",
    "the kitchen counter needs a quick wipe",
    "now a little workout on the mat",
    "and now a quick jog around the room",
    "I'm going to lie down and rest",
];

/// One benchmark recording.
struct Recording {
    seed: u64,
    samples: Vec<f32>,
    reference: Vec<TimedWord>,
    wav: PathBuf,
}

impl Recording {
    fn secs(&self) -> f64 {
        self.samples.len() as f64 / f64::from(AUDIO_RATE)
    }
}

/// A line's result over all recordings.
struct Pooled {
    rtf: f64,
    quality: quality::Quality,
    wer_min: f64,
    wer_max: f64,
    /// Per recording: word errors and reference words.
    errors: Vec<(usize, usize)>,
}

/// Resamples of the recordings for [`paired`]'s interval.
const RESAMPLES: usize = 10_000;

/// Pooled WER of `a` minus that of `b` on the same recordings (percentage points), and a
/// 95 % interval for it from resampling the recordings with replacement (each keeping its
/// pair of scores; a fixed seed, so the same runs print the same interval). Recordings
/// differ far more from each other than the two lines differ on one, so the recording is
/// the unit: an interval holding zero says these recordings cannot tell the two apart.
fn paired(a: &Pooled, b: &Pooled) -> (f64, [f64; 2]) {
    let pooled = |picks: &mut dyn Iterator<Item = usize>| {
        let (mut ea, mut eb, mut n) = (0, 0, 0);
        for i in picks {
            ea += a.errors[i].0;
            eb += b.errors[i].0;
            n += a.errors[i].1;
        }
        100.0 * (ea as f64 - eb as f64) / n.max(1) as f64
    };
    let m = a.errors.len();
    let mut rng = narrated_dataset::rng::SplitMix64::new(0x5eed);
    let mut draws: Vec<f64> = (0..RESAMPLES)
        .map(|_| pooled(&mut (0..m).map(|_| rng.below(m))))
        .collect();
    draws.sort_by(f64::total_cmp);
    let at = |q: f64| draws[((q * RESAMPLES as f64) as usize).min(RESAMPLES - 1)];
    (pooled(&mut (0..m)), [at(0.025), at(0.975)])
}

impl std::fmt::Display for Pooled {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "RTF {:.3}  WER {:.1} % pooled ({:.1}–{:.1} % per recording)  onset median {:.0} ms",
            self.rtf,
            self.quality.wer * 100.0,
            self.wer_min * 100.0,
            self.wer_max * 100.0,
            self.quality.onset_error_median_ms.unwrap_or(f64::NAN)
        )
    }
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return; // test harness discovery: this benchmark has no tests
    }
    let cache = narrated_weights::registry::default_cache_dir();
    let model = narrated_weights::registry::whisper_ggml(&cache)
        .unwrap()
        .expect("run `narrated models install whisper-tiny-en-ct2` first");
    let ct2 = narrated_weights::registry::installed(&cache, "whisper-tiny-en-ct2")
        .unwrap()
        .unwrap()
        .dir;
    let pick = Selection::from_args();
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench-transcribe");
    fs_err::create_dir_all(&out).unwrap();
    let recordings = recordings(&out, &pick.seeds);
    println!(
        "audio: {} recordings of dense narration, {:.1} s and {} words in all",
        recordings.len(),
        recordings.iter().map(Recording::secs).sum::<f64>(),
        recordings.iter().map(|r| r.reference.len()).sum::<usize>()
    );

    let mut ours: [Option<Pooled>; 2] = [None, None]; // the default engine, greedy and beam 5
    for (engine, path) in [(Engine::Ct2, &ct2), (Engine::WhisperCpp, &model)] {
        if !pick.engines.contains(&engine) {
            continue;
        }
        let began = Instant::now();
        let decoder = Decoder::load(engine, path, 2).unwrap();
        let load_s = began.elapsed().as_secs_f64();
        println!("{engine} model load {load_s:.2} s");
        // One untimed run, so no line pays for first-call allocations.
        transcribe::transcribe(
            &decoder,
            &recordings[0].samples,
            AUDIO_RATE,
            &TranscribeOptions::default(),
            &NoProgress,
        )
        .unwrap();
        for (beam, fit_context, previous_text) in [
            (1, true, false),
            (5, true, false),
            (1, false, false),
            (5, false, false),
            (1, true, true),
        ] {
            if !pick.beams.contains(&beam) || (pick.fitted_only && (!fit_context || previous_text))
            {
                continue;
            }
            let opts = TranscribeOptions {
                decode: DecodeOptions {
                    threads: 2,
                    beam,
                    fit_context,
                    previous_text,
                    ..DecodeOptions::default()
                },
                ..TranscribeOptions::default()
            };
            let name = format!(
                "{engine}-beam{beam}-{}{}",
                if fit_context { "fitted" } else { "30s" },
                if previous_text { "-prompt" } else { "" }
            );
            let (mut elapsed, mut words) = (0.0, Vec::new());
            for r in &recordings {
                let t =
                    transcribe::transcribe(&decoder, &r.samples, AUDIO_RATE, &opts, &NoProgress)
                        .unwrap();
                elapsed += t.stats.elapsed_s;
                words.push(transcribe::timed_words(&t.rows));
                dump(
                    &out.join(format!("{name}-seed{}.txt", r.seed)),
                    &words[words.len() - 1],
                );
            }
            let p = pool(&recordings, &words, elapsed);
            let context = if fit_context { "fitted" } else { "30 s" };
            let prompt = if previous_text { ", prompt" } else { "" };
            println!("narrated ({engine:<10}, beam {beam}, {context:<6} context{prompt:<8})  {p}");
            if engine == Engine::default() && fit_context && !previous_text {
                ours[usize::from(beam > 1)] = Some(p);
            }
        }
    }

    // The peer, same audio and weights.
    for (beam, ours) in [(1, &ours[0]), (5, &ours[1])] {
        if !pick.peer || !pick.beams.contains(&beam) {
            continue;
        }
        if !peer(&recordings, &ct2, beam, ours.as_ref(), &out) {
            return;
        }
    }
}

/// Which recordings and lines to run (the command line's options; all by default).
struct Selection {
    seeds: Vec<u64>,
    beams: Vec<usize>,
    engines: Vec<Engine>,
    fitted_only: bool,
    peer: bool,
}

impl Selection {
    fn from_args() -> Self {
        let args: Vec<String> = std::env::args().collect();
        let arg = |name: &str| {
            args.iter()
                .position(|a| a == name)
                .and_then(|i| args.get(i + 1))
                .map(String::as_str)
        };
        Self {
            seeds: arg("--seeds").map_or_else(|| SEEDS.to_vec(), list),
            beams: arg("--beams").map_or_else(
                || vec![1, 5],
                |v| {
                    list(v)
                        .into_iter()
                        .map(|b| usize::try_from(b).unwrap())
                        .collect()
                },
            ),
            engines: arg("--engines").map_or_else(
                || vec![Engine::Ct2, Engine::WhisperCpp],
                |v| v.split(',').map(|e| e.parse().unwrap()).collect(),
            ),
            fitted_only: args.iter().any(|a| a == "--fitted-only"),
            peer: !args.iter().any(|a| a == "--no-peer"),
        }
    }
}

/// Seeds as `3,1,2` or a range `1-15`.
fn list(v: &str) -> Vec<u64> {
    v.split(',')
        .flat_map(|part| match part.split_once('-') {
            Some((a, b)) => (a.parse::<u64>().unwrap()..=b.parse().unwrap()).collect(),
            None => vec![part.parse().unwrap()],
        })
        .collect()
}

/// The recordings of `seeds`, written to `out` with their references.
fn recordings(out: &Path, seeds: &[u64]) -> Vec<Recording> {
    seeds
        .iter()
        .map(|&seed| {
            let (pcm, reference) = dense_narration(seed);
            let wav = out.join(format!("narration-seed{seed}.wav"));
            fs_err::write(&wav, narrated_dataset::wav::encode_pcm16(&pcm, AUDIO_RATE)).unwrap();
            dump(&out.join(format!("reference-seed{seed}.txt")), &reference);
            Recording {
                seed,
                samples: pcm.iter().map(|&v| f32::from(v) / 32768.0).collect(),
                reference,
                wav,
            }
        })
        .collect()
}

/// One line's words on every recording, scored: pooled over all (the recordings laid
/// end to end, so onsets keep their meaning) and per recording for the spread.
fn pool(recordings: &[Recording], words: &[Vec<TimedWord>], elapsed_s: f64) -> Pooled {
    let (mut reference, mut hypothesis, mut offset) = (Vec::new(), Vec::new(), 0.0);
    let (mut wer_min, mut wer_max) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut errors = Vec::new();
    for (r, w) in recordings.iter().zip(words) {
        let q = quality::score(&r.reference, w);
        wer_min = wer_min.min(q.wer);
        wer_max = wer_max.max(q.wer);
        errors.push((
            q.substitutions + q.deletions + q.insertions,
            q.reference_words,
        ));
        let shift = |v: &[TimedWord]| {
            v.iter()
                .map(|x| TimedWord {
                    start_s: x.start_s + offset,
                    end_s: x.end_s + offset,
                    text: x.text.clone(),
                })
                .collect::<Vec<_>>()
        };
        reference.extend(shift(&r.reference));
        hypothesis.extend(shift(w));
        offset += r.secs();
    }
    Pooled {
        rtf: elapsed_s / offset,
        quality: quality::score(&reference, &hypothesis),
        wer_min,
        wer_max,
        errors,
    }
}

/// Two rounds of the sentences (pauses and noise drawn from `seed`), back to back with 0.4–0.9 s pauses, at 16 kHz with the
/// simulator's room noise; with every word's onset.
fn dense_narration(seed: u64) -> (Vec<i16>, Vec<TimedWord>) {
    let voice = Voice {
        name: "en-us".into(),
        speed_wpm: 155,
        pitch: 45,
    };
    let mut rng = narrated_dataset::rng::SplitMix64::new(seed);
    let (mut speech, mut reference, mut t) = (Vec::new(), Vec::new(), 0.5);
    for _ in 0..2 {
        for text in SENTENCES {
            let u = speak_words(text, &voice, &mut rng).unwrap();
            for (a, b, w) in &u.words {
                reference.push(TimedWord {
                    start_s: t + a,
                    end_s: t + b,
                    text: w.clone(),
                });
            }
            let sp = Speech {
                start: t,
                text: text.into(),
                words: u.words,
                samples: u.samples,
                rate: u.rate,
            };
            t = sp.end() + rng.range(0.4, 0.9);
            speech.push(sp);
        }
    }
    let scene = SoundScene {
        speech,
        claps: Vec::new(),
    };
    let clock = Clock {
        offset_s: 0.0,
        drift_ppm: 0.0,
    };
    let pcm = scene.record(&clock, t + 0.5, &mut rng);
    (pcm, reference)
}

/// Runs faster-whisper with `beam` over the recordings and prints its line, and beside it
/// our default engine's at the same beam (`ours`, where it ran): time and the paired WER
/// difference ([`paired`]); `false` when faster-whisper is not installed.
fn peer(
    recordings: &[Recording],
    ct2: &Path,
    beam: usize,
    ours: Option<&Pooled>,
    out: &Path,
) -> bool {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/faster_whisper_peer.py");
    let run = Command::new("python3")
        .arg(&script)
        .arg(ct2)
        .arg(beam.to_string())
        .args(recordings.iter().map(|r| &r.wav))
        .output()
        .unwrap();
    if !run.status.success() {
        println!(
            "faster-whisper unavailable ({}); `make bench-transcribe` installs the pinned version",
            String::from_utf8_lossy(&run.stderr)
                .lines()
                .last()
                .unwrap_or("")
        );
        return false;
    }
    let results: Vec<serde_json::Value> = serde_json::from_slice(&run.stdout).unwrap();
    let mut elapsed = 0.0;
    let mut words = Vec::new();
    for (r, result) in recordings.iter().zip(&results) {
        elapsed += result["elapsed_s"].as_f64().unwrap();
        let w: Vec<TimedWord> = result["words"]
            .as_array()
            .unwrap()
            .iter()
            .map(|w| TimedWord {
                start_s: w["start"].as_f64().unwrap(),
                end_s: w["end"].as_f64().unwrap(),
                text: w["word"].as_str().unwrap().to_owned(),
            })
            .collect();
        dump(
            &out.join(format!("faster-whisper-beam{beam}-seed{}.txt", r.seed)),
            &w,
        );
        words.push(w);
    }
    let p = pool(recordings, &words, elapsed);
    println!("faster-whisper (CT2 int8, beam {beam}, its defaults)                {p}");
    if let Some(ours) = ours {
        let (diff, [low, high]) = paired(ours, &p);
        println!(
            "  → narrated's default at beam {beam} takes {:.2}x its time; WER {diff:+.2} pp against it (95 % over the recordings: {low:+.2} to {high:+.2} pp{})",
            ours.rtf / p.rtf,
            if low <= 0.0 && high >= 0.0 {
                ": these recordings cannot tell the two apart"
            } else {
                ""
            }
        );
    }
    true
}

/// One word per line: start time (s) and text.
fn dump(path: &Path, words: &[TimedWord]) {
    use std::fmt::Write as _;
    let mut text = String::new();
    for w in words {
        writeln!(text, "{:.2}\t{}", w.start_s, w.text).unwrap();
    }
    fs_err::write(path, text).unwrap();
}
