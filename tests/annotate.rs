//! `narrated annotate`: a kill -9 in the middle of a stream of scripted edits (creates,
//! narrations, class overrides, splits, merges, undo/redo, saves) loses no acknowledged
//! edit — the reopened session equals the acknowledged prefix of the script applied by
//! the library.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::Rng;
use narrated_annotate::editor::{Editor, script::run_line};
use narrated_dataset::{AnnotatedInterval, Taxonomy};
use std::io::{BufRead as _, BufReader, Write as _};
use std::path::Path;
use std::process::Stdio;

const NARRATIONS: [&str; 5] = [
    "now I'm pouring some water",
    "walking to the kitchen",
    "sitting down on the sofa",
    "picking up the phone",
    "ünïcödé narration — with a dash",
];

/// A valid script of `n` edits, generated against an in-process editor.
fn script(dir: &Path, n: usize, seed: u64) -> Vec<String> {
    let path = common::wrist_session(dir, "S1", 600.0, &[])
        .path()
        .to_owned();
    let mut e = Editor::open(&path, "ana", Taxonomy::default_v1()).unwrap();
    let mut rng = Rng::new(seed);
    let mut lines = Vec::new();
    while lines.len() < n {
        let ids: Vec<u64> = e.intervals().iter().map(|i| i.id).collect();
        let pick = |rng: &mut Rng| ids[rng.below(ids.len())];
        let line = match (ids.is_empty(), rng.below(12)) {
            (true, _) | (_, 0..=2) => {
                let a = rng.unit() * 580.0;
                format!("create {a:.3} {:.3}", a + 1.0 + rng.unit() * 15.0)
            }
            (_, 3..=4) => format!("narrate {} 0 {}", pick(&mut rng), NARRATIONS[rng.below(5)]),
            (_, 5) => format!("narrate {} 1 a paraphrase", pick(&mut rng)),
            (_, 6) => format!("class {} drink", pick(&mut rng)),
            (_, 7) => {
                let id = pick(&mut rng);
                let iv = e.get(id).unwrap().interval;
                let mid = f64::midpoint(iv.start.as_secs_f64(), iv.end.as_secs_f64());
                format!("split {id} {mid:.3}")
            }
            (_, 8) => format!("merge {}", pick(&mut rng)),
            (_, 9) => "undo".into(),
            (_, 10) => "redo".into(),
            _ if rng.below(4) == 0 => "save".into(),
            _ => format!("flag {}", pick(&mut rng)),
        };
        if run_line(&mut e, &line).is_ok() {
            lines.push(line);
        }
    }
    lines
}

/// The state after the first `k` lines, applied by the library in a fresh session.
fn reference(dir: &Path, lines: &[String], k: usize) -> Vec<AnnotatedInterval> {
    let path = common::wrist_session(dir, "S1", 600.0, &[])
        .path()
        .to_owned();
    let mut e = Editor::open(&path, "ana", Taxonomy::default_v1()).unwrap();
    for l in &lines[..k] {
        run_line(&mut e, l).unwrap();
    }
    e.intervals().to_vec()
}

#[test]
fn a_kill_9_mid_stream_loses_no_acknowledged_edit() {
    let tmp = tempfile::tempdir().unwrap();
    let lines = script(&tmp.path().join("gen"), 400, 5);
    for (round, kill_after) in [25usize, 160, 330].into_iter().enumerate() {
        let store = tmp.path().join(format!("run{round}"));
        let session = common::wrist_session(&store, "S1", 600.0, &[])
            .path()
            .to_owned();
        let mut child = common::narrated()
            .args([
                "-q",
                "annotate",
                session.to_str().unwrap(),
                "--annotator",
                "ana",
                "--script",
                "-",
            ])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut stdin = child.stdin.take().unwrap();
        let feed = lines.clone();
        // The whole script is written at once: the editor is busy mid-stream when killed.
        let writer = std::thread::spawn(move || {
            for l in feed {
                if writeln!(stdin, "{l}").is_err() {
                    break; // killed
                }
            }
        });
        let mut acks = BufReader::new(child.stdout.take().unwrap()).lines();
        let mut acked = 0;
        while acked < kill_after {
            let ack = acks.next().unwrap().unwrap();
            assert!(ack.starts_with("ok"), "{ack}");
            acked += 1;
        }
        child.kill().unwrap(); // SIGKILL
        acked += acks
            .map_while(Result::ok)
            .filter(|a| a.starts_with("ok"))
            .count();
        child.wait().unwrap();
        writer.join().unwrap();
        assert!(
            acked < lines.len(),
            "round {round}: the kill came after the script ended"
        );

        let reopened = Editor::open(&session, "ana", Taxonomy::default_v1()).unwrap();
        assert!(
            reopened.warnings.iter().any(|w| w.contains("stale lock")),
            "{:?}",
            reopened.warnings
        );
        let state = reopened.intervals().to_vec();
        let exact = reference(&tmp.path().join(format!("ref{round}a")), &lines, acked);
        // The edit being written when the process died may also have reached the disk
        // (fsync'd, not yet acknowledged).
        let one_more = || reference(&tmp.path().join(format!("ref{round}b")), &lines, acked + 1);
        assert!(
            state == exact || state == one_more(),
            "round {round}: reopened state differs from the {acked} acknowledged edits"
        );
        assert!(!state.is_empty());
    }
}

#[test]
fn a_second_editor_is_refused_while_one_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let session = common::wrist_session(tmp.path(), "S1", 60.0, &[])
        .path()
        .to_owned();
    let _held = Editor::open(&session, "ana", Taxonomy::default_v1()).unwrap();
    let mut child = common::narrated()
        .args([
            "annotate",
            session.to_str().unwrap(),
            "--annotator",
            "ben",
            "--script",
            "-",
        ])
        .stdin(Stdio::piped())
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    drop(child.stdin.take());
    let out = child.wait_with_output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("being edited by ana"), "{err}");
}
