//! Transcription speed on 2 cores, side by side with faster-whisper (PyPI) on the same
//! Whisper tiny.en weights and the same audio (`benches/faster_whisper_peer.py`).
//!
//! `make bench-transcribe` (installs the pinned peer) or `cargo bench --bench transcribe`.
//! The audio is dense self-narration — espeak-ng sentences back to back with 0.4–0.9 s
//! pauses, room noise — so decoding, not silence skipping, dominates. Both sides run VAD
//! and word timestamps, greedy decoding, 2 threads; faster-whisper is also run with its
//! default beam of 5 (the configuration the issue measured at RTF ≈ 0.35). Each side's
//! WER against the spoken text is printed, so speed is never bought with accuracy. Both of
//! our engines run (CTranslate2 and whisper.cpp), greedy and beam 5; the ratio on the
//! peer's lines is against the default engine at the same beam.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: a panic is its failure report

use narrated_dataset::NoProgress;
use narrated_simulate::audio::{AUDIO_RATE, SoundScene, Speech, Voice, speak_words};
use narrated_simulate::imu::Clock;
use narrated_transcribe::{
    self as transcribe, TranscribeOptions,
    decode::{DecodeOptions, Decoder, Engine},
    quality::{self, TimedWord},
};
use std::path::Path;
use std::process::Command;
use std::time::Instant;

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

    let (pcm, reference) = dense_narration();
    let samples: Vec<f32> = pcm.iter().map(|&v| f32::from(v) / 32768.0).collect();
    let audio_s = samples.len() as f64 / f64::from(AUDIO_RATE);
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("narration.wav");
    fs_err::write(&wav, narrated_dataset::wav::encode_pcm16(&pcm, AUDIO_RATE)).unwrap();
    println!(
        "audio: {audio_s:.1} s of dense narration, {} words",
        reference.len()
    );

    // Ours, both engines: energy VAD, fitted contexts, DTW word timestamps; greedy and
    // beam 5, and greedy in a padded 30 s context for comparison.
    let mut ours = [f64::NAN; 2]; // the default engine's RTF, greedy and beam 5
    for (engine, path) in [(Engine::Ct2, &ct2), (Engine::WhisperCpp, &model)] {
        let began = Instant::now();
        let decoder = Decoder::load(engine, path, 2).unwrap();
        let load_s = began.elapsed().as_secs_f64();
        for (beam, fit_context) in [(1, true), (5, true), (1, false)] {
            let opts = TranscribeOptions {
                decode: DecodeOptions {
                    threads: 2,
                    beam,
                    fit_context,
                    ..DecodeOptions::default()
                },
                ..TranscribeOptions::default()
            };
            let (best, words) = best_of_3(&decoder, &samples, &opts);
            let q = quality::score(&reference, &words);
            if engine == Engine::default() && fit_context {
                ours[usize::from(beam > 1)] = best / audio_s;
            }
            let context = if fit_context { "fitted" } else { "30 s" };
            println!(
                "narrated ({engine:<10}, beam {beam}, {context:<6} context) RTF {:.3}  ({best:.2} s, best of 3; model load {load_s:.2} s)  WER {:.1} %  onset median {:.0} ms",
                best / audio_s,
                q.wer * 100.0,
                q.onset_error_median_ms.unwrap_or(f64::NAN)
            );
        }
    }

    // The peer, same audio and weights.
    for (beam, ours) in [(1, ours[0]), (5, ours[1])] {
        if !peer(&wav, &ct2, beam, &reference, audio_s, ours) {
            return;
        }
    }
}

/// The fastest of three transcriptions (they are deterministic: the words are the same).
fn best_of_3(
    decoder: &Decoder,
    samples: &[f32],
    opts: &TranscribeOptions,
) -> (f64, Vec<TimedWord>) {
    let mut best = f64::INFINITY;
    let mut words = Vec::new();
    for _ in 0..3 {
        let t = transcribe::transcribe(decoder, samples, AUDIO_RATE, opts, &NoProgress).unwrap();
        best = best.min(t.stats.elapsed_s);
        words = transcribe::timed_words(&t.rows);
    }
    (best, words)
}

/// Two rounds of the sentences, back to back with 0.4–0.9 s pauses, at 16 kHz with the
/// simulator's room noise; with every word's onset.
fn dense_narration() -> (Vec<i16>, Vec<TimedWord>) {
    let voice = Voice {
        name: "en-us".into(),
        speed_wpm: 155,
        pitch: 45,
    };
    let mut rng = narrated_dataset::rng::SplitMix64::new(3);
    let (mut speech, mut reference, mut t) = (Vec::new(), Vec::new(), 0.5);
    for _ in 0..2 {
        for text in SENTENCES {
            let u = speak_words(text, &voice, &mut rng).unwrap();
            for (a, _, w) in &u.words {
                reference.push(TimedWord {
                    start_s: t + a,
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

/// Runs faster-whisper with `beam` and prints its line; `false` when it is not installed.
fn peer(
    wav: &Path,
    ct2: &Path,
    beam: usize,
    reference: &[TimedWord],
    audio_s: f64,
    ours: f64,
) -> bool {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/faster_whisper_peer.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(wav)
        .arg(ct2)
        .arg(beam.to_string())
        .output()
        .unwrap();
    if !out.status.success() {
        println!(
            "faster-whisper unavailable ({}); `make bench-transcribe` installs the pinned version",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        );
        return false;
    }
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let words: Vec<TimedWord> = r["words"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| TimedWord {
            start_s: w["start"].as_f64().unwrap(),
            text: w["word"].as_str().unwrap().to_owned(),
        })
        .collect();
    let q = quality::score(reference, &words);
    let elapsed = r["elapsed_s"].as_f64().unwrap();
    let rtf = elapsed / audio_s;
    println!(
        "faster-whisper (CT2 int8, beam {beam})           RTF {rtf:.3}  ({elapsed:.2} s, best of 3)  WER {:.1} %  onset median {:.0} ms   → narrated's default is {:.2}x faster",
        q.wer * 100.0,
        q.onset_error_median_ms.unwrap_or(f64::NAN),
        rtf / ours
    );
    true
}
