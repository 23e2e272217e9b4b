//! `narrated weak-label` on simulated sessions: posture and locomotion against the
//! scripted activities (pooled F1 ≥ 0.8 per class), jumps at the sync jumps, narration
//! segments classed by verb and by MiniLM, and the external captioner protocol.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::{run, run_ok};
use narrated_dataset::{Interval, SessionDir, TranscriptEntry, TranscriptKind};
use serde_json::Value;
use std::collections::BTreeMap;

#[test]
#[allow(clippy::too_many_lines)] // one pipeline, then every tier
fn weak_labels_match_the_script() {
    let dir = tempfile::tempdir().unwrap();
    let (raw, store) = (dir.path().join("raw"), dir.path().join("store"));
    let printed = common::simulate(
        &raw,
        &[
            "--participants",
            "3",
            "--minutes",
            "4",
            "--seed",
            "11",
            "--positions",
            "chest,pelvis,thigh_l,shin_r,wrist_r",
            "--no-video",
            "--no-audio",
        ],
    );
    let sessions: Vec<&str> = printed.lines().collect();
    let mut args = vec!["-q", "ingest"];
    args.extend(&sessions);
    args.extend(["--out", store.to_str().unwrap()]);
    run_ok(&args);

    // The participant's narration, as a transcript would give it.
    let p1 = SessionDir::open(&store.join("P01_s1")).unwrap();
    let seg = |i: u32, a: f64, b: f64, text: &str| TranscriptEntry {
        kind: TranscriptKind::Segment,
        segment: i,
        interval: Interval::from_secs(a, b),
        text: text.into(),
        confidence: 0.9,
        no_speech_prob: Some(0.01),
    };
    p1.write_transcript(&[
        seg(0, 10.0, 12.0, "okay, now I'm pouring some water"),
        seg(1, 30.0, 32.0, "time for a little snack"),
    ])
    .unwrap();

    let captioner = "python3 -c \"import sys, json\nfor line in sys.stdin:\n    r = json.loads(line)\n    print(json.dumps({'start_s': r['start_s'], 'end_s': r['end_s'], 'caption': 'a person walks to the door', 'confidence': 0.7}))\"";
    let session_dirs: Vec<String> = sessions
        .iter()
        .map(|s| {
            store
                .join(std::path::Path::new(s).file_name().unwrap())
                .display()
                .to_string()
        })
        .collect();
    let mut args: Vec<&str> = vec!["weak-label"];
    args.extend(session_dirs.iter().map(String::as_str));
    args.extend([
        "--truth-from",
        raw.to_str().unwrap(),
        "--captioner",
        captioner,
        "--captioner-name",
        "vlm",
    ]);
    let text = run_ok(&args);
    assert!(text.contains("imu.posture"), "{text}");

    // Pooled over the sessions, every scored class with support reaches F1 ≥ 0.8.
    let mut pooled: BTreeMap<String, (f64, f64, f64)> = BTreeMap::new(); // tp, support, predicted
    for s in &session_dirs {
        let report: Value = serde_json::from_str(
            &fs_err::read_to_string(std::path::Path::new(s).join("report/weak_labels.json"))
                .unwrap(),
        )
        .unwrap();
        for c in report["score"]["classes"].as_array().unwrap() {
            let e = pooled
                .entry(c["class"].as_str().unwrap().to_owned())
                .or_default();
            let support = c["support"].as_f64().unwrap();
            e.0 += c["recall"].as_f64().unwrap() * support;
            e.1 += support;
            e.2 += c["predicted"].as_f64().unwrap();
        }
    }
    for (class, (tp, support, predicted)) in &pooled {
        if *support == 0.0 {
            continue;
        }
        let (p, r) = (tp / predicted.max(1.0), tp / support);
        let f1 = 2.0 * p * r / (p + r).max(1e-12);
        assert!(f1 >= 0.8, "{class}: F1 {f1:.3} (P {p:.3}, R {r:.3}) {text}");
    }
    for class in ["lie", "sit", "stand", "walk"] {
        assert!(pooled[class].1 >= 10.0, "{class} barely scored: {pooled:?}");
    }

    // Jumps: every scripted jump (sync and others) overlaps an imu.jump label.
    for (s, raw_s) in session_dirs.iter().zip(&sessions) {
        run_ok(&[
            "annotations",
            "import",
            "--format",
            "truth",
            s,
            std::path::Path::new(raw_s)
                .join("truth.json")
                .to_str()
                .unwrap(),
        ]);
        let d = SessionDir::open(std::path::Path::new(s)).unwrap();
        let weak = d.read_weak_labels().unwrap();
        let jumps: Vec<_> = weak.iter().filter(|w| w.source == "imu.jump").collect();
        let truth: Vec<_> = d
            .read_intervals()
            .unwrap()
            .into_iter()
            .filter(|i| i.class_key.as_deref() == Some("jump"))
            .collect();
        assert!(truth.len() >= 2);
        for t in &truth {
            assert!(
                jumps
                    .iter()
                    .any(|j| j.interval.overlap(&t.interval).ns() > 0),
                "{s}: jump at {} not found in {jumps:?}",
                t.interval.start
            );
        }
        assert!(
            jumps.len() <= truth.len() + 1,
            "{s}: {} jumps for {} scripted",
            jumps.len(),
            truth.len()
        );
    }

    // Narration: a verb maps directly; a verbless phrase goes to the nearest class.
    let weak = p1.read_weak_labels().unwrap();
    let said: Vec<_> = weak.iter().filter(|w| w.source == "transcript").collect();
    assert_eq!(said.len(), 2);
    assert_eq!(said[0].class_key.as_deref(), Some("pour"));
    assert!((said[0].confidence - 0.81).abs() < 1e-4);
    assert_eq!(said[1].class_key.as_deref(), Some("eat"), "{said:?}");
    // The captioner answered every 10 s window; its captions are classed by verb.
    let vlm: Vec<_> = weak.iter().filter(|w| w.source == "external:vlm").collect();
    let windows = (p1.meta().duration_ns.as_secs_f64() / 10.0).ceil() as usize;
    assert_eq!(vlm.len(), windows);
    assert!(
        vlm.iter()
            .all(|w| w.class_key.as_deref() == Some("walk") && w.confidence == 0.7)
    );

    // A captioner that fails, or answers nonsense, is an error naming the line.
    let out = run(&[
        "weak-label",
        &session_dirs[0],
        "--no-embeddings",
        "--captioner",
        "echo 'not json'",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("captioner output line 1"));
    let out = run(&["weak-label", &session_dirs[0], "--captioner", "exit 3"]);
    assert!(!out.status.success());
}
