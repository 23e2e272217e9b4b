#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

use super::journal::JOURNAL_FILE;
use super::lock::LOCK_FILE;
use super::script::run_line;
use super::*;
use narrated_dataset::{Duration, ParticipantId, SessionId, SessionMeta};

fn session(dir: &Path) -> PathBuf {
    let meta = SessionMeta::new(
        SessionId::new("S1").unwrap(),
        ParticipantId::new("P01").unwrap(),
        30.0,
        Duration::from_secs_f64(120.0),
        Vec::new(),
    );
    SessionDir::create(dir, meta).unwrap().path().to_owned()
}

fn open(path: &Path) -> Editor {
    Editor::open(path, "ana", Taxonomy::default_v1()).unwrap()
}

fn run(e: &mut Editor, lines: &[&str]) -> Vec<String> {
    lines
        .iter()
        .filter_map(|l| run_line(e, l).unwrap())
        .collect()
}

#[test]
fn edits_undo_redo_and_replay_after_reopen() {
    let tmp = tempfile::tempdir().unwrap();
    let path = session(tmp.path());
    let mut e = open(&path);
    let acks = run(
        &mut e,
        &[
            "create 10 12",
            "narrate 1 0 now I'm pouring some water",
            "create 20 25.5",
            "narrate 2 0 walking to the door",
            "class 2 run",
            "split 2 22",
            "undo",
            "undo",
            "redo",
        ],
    );
    assert_eq!(acks[0], "ok 1 id=1");
    assert_eq!(acks[6], "ok 7");
    let iv = e.get(1).unwrap();
    assert_eq!(
        iv.class_key.as_deref(),
        Some("pour"),
        "class from the head verb"
    );
    assert_eq!(iv.root.as_deref(), Some("pour"));
    let two = e.get(2).unwrap();
    assert_eq!(
        two.class_key.as_deref(),
        Some("run"),
        "hand-set class redone"
    );
    assert!(two.class_override);
    assert_eq!(e.intervals().len(), 2, "the split stays undone");
    assert_eq!(e.can_undo(), (true, true));
    let state = e.intervals().to_vec();
    drop(e);

    let mut again = open(&path);
    assert_eq!(again.intervals(), &state[..], "replayed from the journal");
    assert_eq!(again.unsaved(), 9);
    // Undo history survives the restart: redo brings the split back.
    assert_eq!(run(&mut again, &["redo"]), ["ok 10"]);
    assert_eq!(again.intervals().len(), 3);
    assert_eq!(
        again.get(3).unwrap().interval.start,
        Timestamp::from_secs_f64(22.0)
    );
    // Each change names its author and time.
    let journal = fs_err::read_to_string(path.join(JOURNAL_FILE)).unwrap();
    assert!(
        journal
            .lines()
            .skip(1)
            .all(|l| l.contains("\"author\":\"ana\"") && l.contains("\"at\":\"20"))
    );
}

#[test]
fn invalid_edits_change_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let path = session(tmp.path());
    let mut e = open(&path);
    run(&mut e, &["create 1 2"]);
    let before = fs_err::read(path.join(JOURNAL_FILE)).unwrap();
    for bad in [
        "class 1 juggle",
        "bounds 1 5 4",
        "delete 9",
        "split 1 3",
        "frobnicate",
        "create x 2",
    ] {
        assert!(run_line(&mut e, bad).is_err(), "{bad}");
    }
    assert_eq!(fs_err::read(path.join(JOURNAL_FILE)).unwrap(), before);
    assert_eq!(e.intervals().len(), 1);
}

#[test]
fn a_torn_last_line_is_dropped_with_a_warning() {
    let tmp = tempfile::tempdir().unwrap();
    let path = session(tmp.path());
    let mut e = open(&path);
    run(&mut e, &["create 1 2", "create 3 4"]);
    let state = e.intervals().to_vec();
    drop(e);
    let mut f = fs_err::OpenOptions::new()
        .append(true)
        .open(path.join(JOURNAL_FILE))
        .unwrap();
    std::io::Write::write_all(&mut f, b"{\"type\":\"change\",\"seq\":3,\"auth").unwrap();
    drop(f);
    let mut e = open(&path);
    assert_eq!(e.intervals(), &state[..]);
    assert!(
        e.warnings
            .iter()
            .any(|w| w.contains("incomplete last line")),
        "{:?}",
        e.warnings
    );
    // The journal is whole again: new edits append cleanly.
    run(&mut e, &["create 5 6"]);
    drop(e);
    assert_eq!(open(&path).intervals().len(), 3);
}

#[test]
fn saving_survives_a_crash_between_any_two_steps() {
    let tmp = tempfile::tempdir().unwrap();
    let path = session(tmp.path());
    let mut e = open(&path);
    run(
        &mut e,
        &["create 1 2", "narrate 1 0 sitting down", "create 4 6"],
    );
    let state = e.intervals().to_vec();
    let journal_before = fs_err::read(path.join(JOURNAL_FILE)).unwrap();
    e.save().unwrap();
    assert_eq!(e.unsaved(), 0);
    let marker = format!(
        "{{\"type\":\"snapshot\",\"digest\":\"{}\"}}\n",
        journal::digest(&state)
    );
    drop(e);

    // Crash after the new snapshot, before the journal was replaced: the old journal with
    // the marker. Only changes after the marker would be replayed (none).
    let mut stale = journal_before.clone();
    stale.extend_from_slice(marker.as_bytes());
    fs_err::write(path.join(JOURNAL_FILE), &stale).unwrap();
    let e = open(&path);
    assert_eq!(e.intervals(), &state[..]);
    assert_eq!(e.unsaved(), 0);
    drop(e);

    // Crash after the marker, before the snapshot: the old (empty) snapshot and the old
    // journal with the marker: everything replays from the header.
    fs_err::remove_file(path.join("annotations/intervals.arrow")).unwrap();
    fs_err::write(path.join(JOURNAL_FILE), &stale).unwrap();
    let e = open(&path);
    assert_eq!(e.intervals(), &state[..]);
    assert_eq!(e.unsaved(), 3);
}

#[test]
fn a_snapshot_changed_behind_pending_edits_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let path = session(tmp.path());
    let mut e = open(&path);
    run(&mut e, &["create 1 2"]);
    drop(e);
    let dir = SessionDir::open(&path).unwrap();
    dir.write_intervals(&[], Some("1.0.0")).unwrap(); // unchanged digest: still fine
    assert_eq!(open(&path).intervals().len(), 1);
    let mut other = open(&path).intervals()[0].clone();
    other.id = 7;
    dir.write_intervals(&[other], Some("1.0.0")).unwrap();
    let err = Editor::open(&path, "ana", Taxonomy::default_v1()).unwrap_err();
    assert!(
        err.to_string().contains("changed outside the editor"),
        "{err}"
    );
    // Nothing was modified: the journal still holds the edit.
    assert!(
        fs_err::read_to_string(path.join(JOURNAL_FILE))
            .unwrap()
            .contains("\"create\"")
    );
}

#[test]
fn one_editor_per_session_and_stale_locks_are_taken_over() {
    let tmp = tempfile::tempdir().unwrap();
    let path = session(tmp.path());
    let e = open(&path);
    let err = Editor::open(&path, "ben", Taxonomy::default_v1()).unwrap_err();
    assert!(matches!(err, EditError::Locked { .. }));
    assert!(err.to_string().contains("ana (pid"), "{err}");
    drop(e);
    assert!(!path.join(LOCK_FILE).exists(), "released on drop");

    // A lock left by a dead process on this host.
    let host = fs_err::read_to_string("/proc/sys/kernel/hostname").unwrap();
    let dead = serde_json::json!({"annotator": "cat", "pid": 4_000_000_u32, "host": host.trim(), "since": "2026-01-01T00:00:00Z"});
    fs_err::write(path.join(LOCK_FILE), dead.to_string()).unwrap();
    let e = Editor::open(&path, "ben", Taxonomy::default_v1()).unwrap();
    assert!(
        e.warnings.iter().any(|w| w.contains("stale lock of cat")),
        "{:?}",
        e.warnings
    );
}

#[test]
fn of_editors_racing_for_a_stale_lock_exactly_one_wins() {
    // The pid-file lock let two editors that both saw a stale lock both take it over.
    let tmp = tempfile::tempdir().unwrap();
    let path = session(tmp.path());
    drop(open(&path));
    for round in 0..5 {
        let dead = serde_json::json!({"annotator": "cat", "pid": 4_000_000_u32,
            "host": "h", "since": "2026-01-01T00:00:00Z"});
        fs_err::write(path.join(LOCK_FILE), dead.to_string()).unwrap();
        let barrier = std::sync::Barrier::new(6);
        let locks: Vec<_> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..6)
                .map(|i| {
                    let (path, barrier) = (&path, &barrier);
                    s.spawn(move || {
                        barrier.wait();
                        super::lock::SessionLock::acquire(path, &format!("a{i}"))
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let won: Vec<_> = locks.iter().filter(|l| l.is_ok()).collect();
        assert_eq!(won.len(), 1, "round {round}: {locks:?}");
        let refused = locks.iter().filter_map(|l| l.as_ref().err());
        for e in refused {
            assert!(matches!(e, EditError::Locked { .. }), "{e}");
        }
        drop(locks);
        assert!(!path.join(LOCK_FILE).exists(), "released on drop");
    }
}

#[test]
fn mapping_edits_preview_apply_undo_and_survive_save_and_reopen() {
    let tmp = tempfile::tempdir().unwrap();
    let path = session(tmp.path());
    let mut e = open(&path);
    run(
        &mut e,
        &[
            "create 1 2",
            "narrate 1 0 wandering around the room",
            "create 3 4",
            "narrate 2 0 wandering off",
            "class 2 stand",
            "create 5 6",
            "narrate 3 0 picking up the cup",
        ],
    );
    assert_eq!(e.get(1).unwrap().class_key.as_deref(), Some("walk"));
    // The preview lists exactly the intervals whose class would change (not the one
    // classed by hand).
    let edit = script::parse_mapping("map run wander").unwrap().unwrap();
    let preview = e.preview_mapping(&edit).unwrap();
    assert_eq!(
        preview.changes,
        vec![(1, Some("walk".into()), Some("run".into()))]
    );
    assert_eq!(preview.taxonomy.version(), "1.0.1");
    assert_eq!(e.taxonomy().version(), "1.0.0", "a preview changes nothing");
    assert_eq!(run(&mut e, &["map run wander"]), ["ok 8 changed=1"]);
    assert_eq!(e.get(1).unwrap().class_key.as_deref(), Some("run"));
    assert_eq!(e.get(2).unwrap().class_key.as_deref(), Some("stand"));
    // A rename carries hand-set classes along.
    assert_eq!(
        run(&mut e, &["renameclass stand upright"]),
        ["ok 9 changed=1"]
    );
    assert_eq!(e.get(2).unwrap().class_key.as_deref(), Some("upright"));
    assert!(run_line(&mut e, "map fly wander").is_err(), "unknown class");
    // Undo takes back the taxonomy and the classes in one step.
    run(&mut e, &["undo"]);
    assert_eq!(e.get(2).unwrap().class_key.as_deref(), Some("stand"));
    assert_eq!(e.taxonomy().version(), "1.0.1");
    run(&mut e, &["redo"]);
    let state = e.intervals().to_vec();
    drop(e);
    // Replayed from the journal...
    let e = open(&path);
    assert_eq!(e.intervals(), &state[..]);
    assert_eq!(e.taxonomy().version(), "1.0.2");
    drop(e);
    // ...and after a save the session's taxonomy file is the edited one.
    let mut e = open(&path);
    e.save().unwrap();
    drop(e);
    let t = Taxonomy::load(&path.join(TAXONOMY_FILE)).unwrap();
    assert_eq!(t.version(), "1.0.2");
    assert!(t.id_of("upright").is_some());
    let e = open(&path);
    assert_eq!(e.intervals(), &state[..]);
    assert_eq!(e.taxonomy(), &t);
}
