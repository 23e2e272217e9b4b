//! `narrated transcribe` and ingest's transcription on simulated sessions: the words the
//! participants spoke (espeak-ng, word times known to the sample) against the Whisper
//! transcript — word error rate ≤ 8 % and median word-onset error ≤ 250 ms over the
//! sessions — and the transcript table's structure.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::run_ok;
use narrated_dataset::{SessionDir, TranscriptKind};
use serde_json::Value;

#[test]
#[allow(clippy::too_many_lines)] // one pipeline, then every check per session
fn transcripts_match_the_spoken_narration() {
    let dir = tempfile::tempdir().unwrap();
    let (raw, store) = (dir.path().join("raw"), dir.path().join("store"));
    let printed = common::simulate(
        &raw,
        &[
            "--participants",
            "6",
            "--minutes",
            "3",
            "--seed",
            "11",
            "--positions",
            "chest,pelvis,wrist_l,wrist_r",
            "--no-video",
        ],
    );
    let sessions: Vec<&str> = printed.lines().collect();
    let mut args = vec!["-q", "ingest", "--no-transcribe"];
    args.extend(&sessions);
    args.extend(["--out", store.to_str().unwrap()]);
    run_ok(&args);
    let dirs: Vec<String> = sessions
        .iter()
        .map(|s| {
            let name = std::path::Path::new(s).file_name().unwrap();
            store.join(name).display().to_string()
        })
        .collect();
    assert!(
        !store.join("P01_s1/transcript.arrow").exists(),
        "--no-transcribe"
    );

    let mut args = vec![
        "transcribe",
        "--threads",
        "2",
        "--truth-from",
        raw.to_str().unwrap(),
    ];
    args.extend(dirs.iter().map(String::as_str));
    let text = run_ok(&args);
    assert!(text.contains("WER"), "{text}");

    let (mut errors, mut words) = (0usize, 0usize);
    let mut medians = Vec::new();
    for d in &dirs {
        let report: Value = serde_json::from_str(
            &fs_err::read_to_string(format!("{d}/report/quality.json")).unwrap(),
        )
        .unwrap();
        assert!(
            report["streams"].is_array(),
            "ingest's report is kept: {report}"
        );
        let t = &report["transcript"];
        let q = &t["quality"];
        errors += (q["substitutions"].as_u64().unwrap()
            + q["deletions"].as_u64().unwrap()
            + q["insertions"].as_u64().unwrap()) as usize;
        words += q["reference_words"].as_u64().unwrap() as usize;
        medians.push(q["onset_error_median_ms"].as_f64().unwrap());
        assert!(t["real_time_factor"].as_f64().unwrap() > 0.0);
        assert!(t["speech_s"].as_f64().unwrap() < t["audio_s"].as_f64().unwrap());

        // The table: segments with their words inside them, confidences in [0, 1].
        let rows = SessionDir::open(std::path::Path::new(d))
            .unwrap()
            .read_transcript()
            .unwrap();
        let segments: Vec<_> = rows
            .iter()
            .filter(|r| r.kind == TranscriptKind::Segment)
            .collect();
        assert!(!segments.is_empty(), "{d}: no segments");
        for w in rows.iter().filter(|r| r.kind == TranscriptKind::Word) {
            let s = segments.iter().find(|s| s.segment == w.segment).unwrap();
            assert!(w.no_speech_prob.is_none());
            assert!((0.0..=1.0).contains(&w.confidence), "{w:?}");
            assert!(
                w.interval.start >= s.interval.start && w.interval.end <= s.interval.end,
                "{d}: word {w:?} outside its segment {s:?}"
            );
        }
        assert!(segments.iter().all(|s| s.no_speech_prob.is_some()));
    }
    let wer = errors as f64 / words as f64;
    assert!(words > 100, "{words} reference words");
    assert!(wer <= 0.08, "WER {:.1} % over {words} words", wer * 100.0);
    medians.sort_by(f64::total_cmp);
    eprintln!(
        "pooled WER {:.1} % over {words} words; median onset errors {medians:?} ms",
        wer * 100.0
    );
    for m in &medians {
        assert!(*m <= 250.0, "median word-onset errors {medians:?} ms");
    }

    // Ingest transcribes by itself when a model is installed, to the same table.
    let again = dir.path().join("again");
    run_ok(&[
        "-q",
        "ingest",
        sessions[0],
        "--out",
        again.to_str().unwrap(),
    ]);
    let first = SessionDir::open(std::path::Path::new(&dirs[0]))
        .unwrap()
        .read_transcript()
        .unwrap();
    let by_ingest = SessionDir::open(&again.join("P01_s1"))
        .unwrap()
        .read_transcript()
        .unwrap();
    assert_eq!(first, by_ingest, "transcription is deterministic");
}

#[test]
fn missing_or_foreign_models_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let fake = dir.path().join("model.bin");
    fs_err::write(
        &fake,
        b"not a model at all, but long enough for a header......",
    )
    .unwrap();
    let store = dir.path().join("store");
    let printed = common::simulate(
        &dir.path().join("raw"),
        &[
            "--minutes",
            "1",
            "--positions",
            "chest,pelvis",
            "--no-video",
            "--no-audio",
        ],
    );
    run_ok(&[
        "-q",
        "ingest",
        "--no-transcribe",
        printed.trim(),
        "--out",
        store.to_str().unwrap(),
    ]);
    let session = store.join("P01_s1");
    let out = common::run(&[
        "transcribe",
        session.to_str().unwrap(),
        "--model",
        fake.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("model.bin") && err.contains("0x67676d6c"),
        "{err}"
    );
    let missing = dir.path().join("nope.bin");
    let out = common::run(&[
        "transcribe",
        session.to_str().unwrap(),
        "--model",
        missing.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("nope.bin"), "{err}");
}
