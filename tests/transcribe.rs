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
fn ct2_transcripts_match_the_spoken_narration() {
    transcripts_match_the_spoken_narration("ct2");
}

#[test]
fn whispercpp_transcripts_match_the_spoken_narration() {
    transcripts_match_the_spoken_narration("whispercpp");
}

/// Simulates six sessions, transcribes them with `engine`, and checks the acceptance
/// figures and the table; for the default engine, also that ingest transcribes by itself.
#[allow(clippy::too_many_lines)] // one pipeline, then every check per session
fn transcripts_match_the_spoken_narration(engine: &str) {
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
        "--engine",
        engine,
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
        // Word ends: a last word mapped into the next speech region ended tens of
        // seconds late (one word in five); measured here 150–220 ms at the p90.
        let end_p90 = q["end_error_p90_ms"].as_f64().unwrap();
        assert!(end_p90 < 1000.0, "{d}: word-end error p90 {end_p90} ms");
        assert!(t["real_time_factor"].as_f64().unwrap() > 0.0);
        assert_eq!(t["engine"], engine, "the engine is recorded: {t}");
        assert_eq!(
            t["previous_text"], false,
            "no previous-text prompt by default: {t}"
        );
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
        "{engine}: pooled WER {:.1} % over {words} words; median onset errors {medians:?} ms",
        wer * 100.0
    );
    for m in &medians {
        assert!(*m <= 250.0, "median word-onset errors {medians:?} ms");
    }

    if engine != narrated_transcribe::decode::Engine::default().name() {
        return;
    }
    // Ingest transcribes by itself when a model is installed (default engine), to the
    // same table.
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

/// A one-minute simulated session without audio, ingested into `dir`/store.
fn session_without_audio(dir: &std::path::Path) -> std::path::PathBuf {
    let store = dir.join("store");
    let printed = common::simulate(
        &dir.join("raw"),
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
    store.join("P01_s1")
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
    let session = session_without_audio(dir.path());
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

#[test]
fn corrupt_or_mismatched_models_name_the_file_on_both_engines() {
    let dir = tempfile::tempdir().unwrap();
    let session = session_without_audio(dir.path());
    let fake = dir.path().join("model.bin");
    fs_err::write(&fake, b"not a model").unwrap();
    // CTranslate2 folders: a truncated model.bin and a vocabulary of another model are
    // refused before CTranslate2 sees them, naming the file.
    let bundled = narrated_weights::registry::installed(
        &narrated_weights::registry::default_cache_dir(),
        narrated_weights::registry::WHISPER_CT2,
    )
    .unwrap()
    .expect("the bundled model is installed by make test")
    .dir;
    let copy = |name: &str, truncate: bool, drop_token: bool| {
        let d = dir.path().join(name);
        fs_err::create_dir_all(&d).unwrap();
        fs_err::copy(bundled.join("config.json"), d.join("config.json")).unwrap();
        let bin = fs_err::read(bundled.join("model.bin")).unwrap();
        let keep = if truncate {
            bin.len() * 2 / 3
        } else {
            bin.len()
        };
        fs_err::write(d.join("model.bin"), &bin[..keep]).unwrap();
        let vocab = fs_err::read_to_string(bundled.join("vocabulary.txt")).unwrap();
        let lines: Vec<&str> = vocab.lines().collect();
        let n = if drop_token {
            lines.len() - 1
        } else {
            lines.len()
        };
        fs_err::write(d.join("vocabulary.txt"), lines[..n].join("\n")).unwrap();
        d
    };
    let transcribe_with = |model: &std::path::Path, engine: &str| {
        let out = common::run(&[
            "transcribe",
            session.to_str().unwrap(),
            "--engine",
            engine,
            "--model",
            model.to_str().unwrap(),
        ]);
        assert!(!out.status.success(), "{model:?} on {engine} must fail");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let err = transcribe_with(&copy("truncated", true, false), "ct2");
    assert!(
        err.contains("truncated/model.bin") && err.contains("truncated:"),
        "{err}"
    );
    let err = transcribe_with(&copy("mismatched", false, true), "ct2");
    assert!(
        err.contains("mismatched/vocabulary.txt") && err.contains("51863 tokens"),
        "{err}"
    );
    let err = transcribe_with(&fake, "ct2");
    assert!(err.contains("CTranslate2 reads a model folder"), "{err}");
    let err = transcribe_with(&bundled, "whispercpp");
    assert!(err.contains("whisper.cpp reads a ggml file"), "{err}");
    // A truncated ggml file is whisper.cpp's error, naming the file.
    let ggml =
        narrated_weights::registry::whisper_ggml(&narrated_weights::registry::default_cache_dir())
            .unwrap()
            .unwrap();
    let short = dir.path().join("short-ggml.bin");
    let bytes = fs_err::read(&ggml).unwrap();
    fs_err::write(&short, &bytes[..bytes.len() / 2]).unwrap();
    let err = transcribe_with(&short, "whispercpp");
    assert!(err.contains("short-ggml.bin"), "{err}");
}
