//! The annotation UI end to end: the real binary in a tmux pane, driven by send-keys and
//! read by capture-pane, then the store checked from outside.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use narrated_annotate::editor::Editor;
use narrated_dataset::Taxonomy;
use std::process::Command;
use std::time::{Duration, Instant};

struct Tmux {
    socket: String,
}

impl Tmux {
    fn cmd(&self, args: &[&str]) -> std::process::Output {
        Command::new("tmux")
            .args(["-L", &self.socket])
            .args(args)
            .output()
            .expect("tmux is installed (scripts/setup.sh installs it)")
    }

    fn keys(&self, keys: &[&str]) {
        let mut args = vec!["send-keys", "-t", "ui"];
        args.extend_from_slice(keys);
        assert!(self.cmd(&args).status.success());
    }

    fn text(&self, text: &str) {
        assert!(
            self.cmd(&["send-keys", "-t", "ui", "-l", text])
                .status
                .success()
        );
    }

    fn screen(&self) -> String {
        String::from_utf8_lossy(&self.cmd(&["capture-pane", "-p", "-t", "ui"]).stdout).into_owned()
    }

    fn wait_for(&self, needle: &str) -> String {
        let began = Instant::now();
        loop {
            let s = self.screen();
            if s.contains(needle) {
                return s;
            }
            assert!(
                began.elapsed() < Duration::from_secs(20),
                "`{needle}` never appeared:\n{s}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.cmd(&["kill-server"]);
    }
}

#[test]
fn the_ui_edits_a_session_through_a_real_terminal() {
    let tmp = tempfile::tempdir().unwrap();
    let session = common::wrist_session(tmp.path(), "S1", 60.0, &[])
        .path()
        .to_owned();
    let tmux = Tmux {
        socket: format!("narrated-test-{}", std::process::id()),
    };
    let command = format!(
        "{} annotate {} --annotator ana",
        env!("CARGO_BIN_EXE_narrated"),
        session.display()
    );
    let started = tmux.cmd(&[
        "new-session",
        "-d",
        "-s",
        "ui",
        "-x",
        "100",
        "-y",
        "30",
        &command,
    ]);
    assert!(
        started.status.success(),
        "{}",
        String::from_utf8_lossy(&started.stderr)
    );
    tmux.wait_for("NORMAL");

    tmux.keys(&["Right", "Right", "n", "e"]);
    tmux.wait_for("TEXT");
    tmux.text("now I'm pouring some water");
    tmux.keys(&["Enter"]);
    tmux.wait_for("class pour");
    tmux.keys(&["c"]);
    tmux.text("dri");
    tmux.wait_for("drinking, sipping");
    tmux.keys(&["Enter"]);
    let screen = tmux.wait_for("class drink (by hand)");
    assert!(
        screen.contains("1. now I'm pouring some water  (ana)"),
        "{screen}"
    );
    tmux.keys(&["?"]);
    tmux.wait_for("regex search");
    // Any key closes the help (not Escape: followed by `q` it would read as Alt-q).
    tmux.keys(&["Space"]);
    tmux.wait_for("NORMAL");
    tmux.keys(&["q"]);
    // The UI exits; the pane closes with it.
    let began = Instant::now();
    while tmux.cmd(&["has-session", "-t", "ui"]).status.success() {
        assert!(
            began.elapsed() < Duration::from_secs(10),
            "the UI did not quit"
        );
        std::thread::sleep(Duration::from_millis(50));
    }

    // Everything is in the session's journal, without a save.
    let e = Editor::open(&session, "check", Taxonomy::default_v1()).unwrap();
    let iv = &e.intervals()[0];
    assert_eq!(iv.narrations[0].text, "now I'm pouring some water");
    assert_eq!(iv.class_key.as_deref(), Some("drink"));
    assert!(iv.class_override);
    assert!(
        e.warnings.is_empty(),
        "the lock was released: {:?}",
        e.warnings
    );
}
