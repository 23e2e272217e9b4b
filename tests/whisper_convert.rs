//! The CT2 → ggml converter: the converted Whisper tiny.en, in f16 and in `q8_0`, loaded by
//! whisper.cpp itself (pywhispercpp), transcribes an espeak-ng sentence.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::{python, run_ok};
use std::process::Command;

#[test]
fn converted_whisper_transcribes_speech_in_whisper_cpp() {
    for (precision, ftype) in [("f16", 1), ("q8_0", 7)] {
        converted_transcribes(precision, ftype);
    }
}

fn converted_transcribes(precision: &str, ftype: i32) {
    let dir = tempfile::tempdir().unwrap();
    let ggml = dir.path().join("tiny.en.ggml");
    run_ok(&[
        "models",
        "convert-whisper",
        "--precision",
        precision,
        "--out",
        ggml.to_str().unwrap(),
    ]);
    let bytes = fs_err::read(&ggml).unwrap();
    assert_eq!(&bytes[..4], b"lmgg", "ggml magic");
    let hp: Vec<i32> = bytes[4..48]
        .chunks_exact(4)
        .map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    // tiny.en: vocab, audio ctx/state/heads/layers, text ctx/state/heads/layers, mels, ftype
    assert_eq!(hp, [51864, 1500, 384, 6, 4, 448, 384, 6, 4, 80, ftype]);

    let (raw, wav) = (dir.path().join("say.wav"), dir.path().join("say16.wav"));
    let sentence = "please pour a glass of water and put it on the kitchen table";
    assert!(
        Command::new("espeak-ng")
            .args(["-w", raw.to_str().unwrap(), sentence])
            .status()
            .unwrap()
            .success()
    );
    assert!(
        Command::new("ffmpeg")
            .args([
                "-loglevel",
                "error",
                "-y",
                "-i",
                raw.to_str().unwrap(),
                "-ar",
                "16000",
                "-ac",
                "1"
            ])
            .arg(&wav)
            .status()
            .unwrap()
            .success()
    );
    let text = python(
        "whispercpp_transcribe.py",
        &[ggml.to_str().unwrap(), wav.to_str().unwrap()],
        "",
    );
    let norm = narrated_dataset::normalize_description(&text);
    let said: Vec<&str> = sentence.split(' ').collect();
    let heard: Vec<&str> = norm.split(' ').collect();
    let missing = said.iter().filter(|w| !heard.contains(w)).count();
    assert!(missing <= 1, "{precision}: heard `{text}` for `{sentence}`");
}
