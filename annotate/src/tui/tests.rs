//! Snapshot tests of the screen on ratatui's `TestBackend` after scripted key sequences.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

use super::*;
use narrated_dataset::SessionDir;
use narrated_dataset::{
    BodyPosition, ChannelGroup, Duration, ImuTable, ParticipantId, Sensor, SessionId, SessionMeta,
};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

/// A 60 s session: a walking-like wrist signal for the first half, still after.
fn session(dir: &Path) -> std::path::PathBuf {
    let sensors = [Sensor {
        device_tag: "w".into(),
        mac: None,
        position: BodyPosition::WristRight,
        channels: vec![ChannelGroup::Acc],
    }];
    let meta = SessionMeta::new(
        SessionId::new("S1").unwrap(),
        ParticipantId::new("P01").unwrap(),
        30.0,
        Duration::from_secs_f64(60.0),
        sensors.to_vec(),
    );
    let d = SessionDir::create(dir, meta).unwrap();
    let mut imu = ImuTable::from_fn(30.0, 1800, &sensors, |_, c, i| {
        let t = i as f32 / 30.0;
        match c {
            2 if t < 30.0 => 9.81 + 6.0 * (t * 6.0).sin(),
            2 => 9.81,
            _ => 0.0,
        }
    });
    imu.positions[0].valid = (0..1800).map(|i| !(900..960).contains(&i)).collect();
    d.write_imu(&imu).unwrap();
    d.path().to_owned()
}

fn press(app: &mut App, keys: &str) {
    for c in keys.chars() {
        app.key(KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE));
    }
}

fn code(app: &mut App, code: KeyCode) {
    app.key(KeyEvent::new(code, KeyModifiers::NONE));
}

fn screen(app: &mut App) -> String {
    let mut t = Terminal::new(TestBackend::new(90, 16)).unwrap();
    t.draw(|f| draw::draw(f, app)).unwrap();
    let buf = t.backend().buffer().clone();
    (0..buf.area.height)
        .map(|y| {
            (0..buf.area.width)
                .map(|x| buf[(x, y)].symbol().to_owned())
                .collect::<String>()
                .trim_end()
                .to_owned()
        })
        .collect::<Vec<_>>()
        .join("\n")
    // The status line carries the annotator only; times in it are the cursor's.
}

#[test]
fn create_narrate_remap_undo_redo() {
    let tmp = tempfile::tempdir().unwrap();
    let path = session(tmp.path());
    let mut app = load(&path, "ana", Taxonomy::default_v1()).unwrap();
    insta::assert_snapshot!("empty", screen(&mut app));

    // Cursor to ~10 s, new interval, type a narration with a correction and unicode.
    for _ in 0..14 {
        code(&mut app, KeyCode::Right);
    }
    press(&mut app, "ne");
    press(&mut app, "now I'm pouring wter");
    for _ in 0..3 {
        code(&mut app, KeyCode::Left);
    }
    press(&mut app, "a");
    code(&mut app, KeyCode::End);
    press(&mut app, " — café");
    insta::assert_snapshot!("typing", screen(&mut app));
    code(&mut app, KeyCode::Enter);
    insta::assert_snapshot!("narrated", screen(&mut app));
    let iv = app.editor().intervals()[0].clone();
    assert_eq!(iv.narrations[0].text, "now I'm pouring water — café");
    assert_eq!(
        iv.class_key.as_deref(),
        Some("pour"),
        "class proposed from the verb"
    );

    // Remap the class with the picker: filter "dri" → drink.
    press(&mut app, "c");
    press(&mut app, "dri");
    insta::assert_snapshot!("picker", screen(&mut app));
    code(&mut app, KeyCode::Enter);
    assert_eq!(
        app.editor().intervals()[0].class_key.as_deref(),
        Some("drink")
    );
    assert!(app.editor().intervals()[0].class_override);

    press(&mut app, "u");
    assert_eq!(
        app.editor().intervals()[0].class_key.as_deref(),
        Some("pour")
    );
    app.key(KeyEvent::new(KeyCode::Char('r'), KeyModifiers::CONTROL));
    assert_eq!(
        app.editor().intervals()[0].class_key.as_deref(),
        Some("drink")
    );
    insta::assert_snapshot!("redone", screen(&mut app));

    // Everything shown is on disk: a fresh editor (after this one lets go) replays it.
    let shown = app.editor().intervals().to_vec();
    drop(app);
    let again = Editor::open(&path, "ana", Taxonomy::default_v1()).unwrap();
    assert_eq!(again.intervals(), &shown[..]);
}

#[test]
fn help_is_generated_from_the_keymap() {
    let tmp = tempfile::tempdir().unwrap();
    let path = session(tmp.path());
    let mut app = load(&path, "ana", Taxonomy::default_v1()).unwrap();
    press(&mut app, "?");
    let s = {
        let mut t = Terminal::new(TestBackend::new(90, 30)).unwrap();
        t.draw(|f| draw::draw(f, &mut app)).unwrap();
        format!("{:?}", t.backend().buffer())
    };
    for line in keymap::help_lines() {
        let what = line.trim_start().split_once("  ").unwrap().1.to_owned();
        assert!(s.contains(&what), "help lacks `{what}`");
    }
    press(&mut app, "x"); // any key closes it
    assert_eq!(app.mode, app::Mode::Normal);
}

#[test]
fn drafts_from_speech_snapping_nudging_search_and_validation() {
    use narrated_dataset::{Interval, TranscriptEntry, TranscriptKind};
    let tmp = tempfile::tempdir().unwrap();
    let path = session(tmp.path());
    let row = |kind, segment, a: f64, b: f64, text: &str| TranscriptEntry {
        kind,
        segment,
        interval: Interval::from_secs(a, b),
        text: text.into(),
        confidence: 0.9,
        no_speech_prob: (kind == TranscriptKind::Segment).then_some(0.01),
    };
    SessionDir::open(&path)
        .unwrap()
        .write_transcript(&[
            row(TranscriptKind::Segment, 0, 20.0, 21.6, "picking up the cup"),
            row(TranscriptKind::Word, 0, 20.0, 20.5, "picking"),
            row(TranscriptKind::Word, 0, 20.6, 20.8, "up"),
            row(TranscriptKind::Word, 0, 20.9, 21.6, "the cup"),
        ])
        .unwrap();
    let mut app = load(&path, "ana", Taxonomy::default_v1()).unwrap();
    screen(&mut app); // lays out the columns

    // Go to 20.3 s, turn the speech segment into an interval in one key.
    press(&mut app, "g20.3");
    code(&mut app, KeyCode::Enter);
    assert!((app.state.view.cursor.as_secs_f64() - 20.3).abs() < 1e-9);
    press(&mut app, "T");
    let iv = app.editor().intervals()[0].clone();
    assert_eq!(iv.narrations[0].text, "picking up the cup");
    assert_eq!(
        iv.narrations[0].source,
        narrated_dataset::NarrationSource::Participant
    );
    assert_eq!(iv.class_key.as_deref(), Some("pick"));

    // Nudge the end out by a 1 s step, then snap both ends back to word boundaries.
    press(&mut app, "t>");
    assert_eq!(
        app.editor().intervals()[0].interval.end,
        narrated_dataset::Timestamp::from_secs_f64(22.6)
    );
    press(&mut app, "t,"); // step: 1 s → 1 sample; start one sample earlier
    let start = app.editor().intervals()[0].interval.start.as_secs_f64();
    assert!((start - (20.0 - 1.0 / 30.0)).abs() < 1e-6, "{start}");
    press(&mut app, "b");
    assert_eq!(
        app.editor().intervals()[0].interval,
        Interval::from_secs(20.0, 21.6),
        "snapped to the words' onset and offset"
    );

    // An interval without narration shows up in validation; Enter jumps to it.
    press(&mut app, "g40");
    code(&mut app, KeyCode::Enter);
    press(&mut app, "n");
    press(&mut app, "g0");
    code(&mut app, KeyCode::Enter);
    press(&mut app, "v");
    insta::assert_snapshot!("validation", screen(&mut app));
    code(&mut app, KeyCode::Down);
    code(&mut app, KeyCode::Enter);
    let cursor = app.state.view.cursor.as_secs_f64();
    assert!((cursor - 40.0).abs() < 1e-9, "{cursor}");

    // Regex search over narrations and speech, case-insensitive.
    press(&mut app, "/CUP$");
    code(&mut app, KeyCode::Enter);
    assert!((app.state.view.cursor.as_secs_f64() - 20.0).abs() < 1e-9);
    assert!(
        app.state.message.contains("2 matches"),
        "{}",
        app.state.message
    );
    press(&mut app, "/(");
    code(&mut app, KeyCode::Enter);
    assert!(
        app.state.message.starts_with("bad regex"),
        "{}",
        app.state.message
    );

    // Playing with no audio says so instead of failing.
    press(&mut app, "p");
    assert_eq!(app.state.message, "this session has no audio");
    // Next to review: the unnarrated interval.
    press(&mut app, "g0");
    code(&mut app, KeyCode::Enter);
    press(&mut app, "F");
    assert!((app.state.view.cursor.as_secs_f64() - 40.0).abs() < 1e-9);
}

#[test]
fn the_mapping_editor_previews_before_it_applies() {
    let tmp = tempfile::tempdir().unwrap();
    let path = session(tmp.path());
    let mut app = load(&path, "ana", Taxonomy::default_v1()).unwrap();
    screen(&mut app);
    press(&mut app, "ne");
    press(&mut app, "wandering to the window");
    code(&mut app, KeyCode::Enter);
    assert_eq!(
        app.editor().intervals()[0].class_key.as_deref(),
        Some("walk")
    );
    press(&mut app, "Mmap run wander");
    let table = screen(&mut app);
    assert!(
        table.contains("wander → walk"),
        "the synonym being remapped:\n{table}"
    );
    assert!(table.contains("taxonomy 1.0.0 — 23 classes"), "{table}");
    code(&mut app, KeyCode::Enter);
    insta::assert_snapshot!("mapping_preview", screen(&mut app));
    press(&mut app, "n");
    assert_eq!(
        app.editor().intervals()[0].class_key.as_deref(),
        Some("walk"),
        "discarded"
    );
    press(&mut app, "Mmap run wander");
    code(&mut app, KeyCode::Enter);
    press(&mut app, "y");
    assert_eq!(
        app.editor().intervals()[0].class_key.as_deref(),
        Some("run")
    );
    assert_eq!(app.editor().taxonomy().version(), "1.0.1");
    press(&mut app, "u");
    assert_eq!(
        app.editor().intervals()[0].class_key.as_deref(),
        Some("walk")
    );
    assert_eq!(
        app.editor().taxonomy().version(),
        "1.0.0",
        "undo includes the mapping"
    );
    press(&mut app, "Mmap fly wander");
    code(&mut app, KeyCode::Enter);
    assert!(app.state.message.contains("fly"), "{}", app.state.message);
}

#[test]
fn marks_while_scrolling_and_signal_choices() {
    let tmp = tempfile::tempdir().unwrap();
    let path = session(tmp.path());
    let mut app = load(&path, "ana", Taxonomy::default_v1()).unwrap();
    screen(&mut app);
    press(&mut app, "g5");
    code(&mut app, KeyCode::Enter);
    press(&mut app, "k");
    press(&mut app, "g8.5");
    code(&mut app, KeyCode::Enter);
    press(&mut app, "k");
    assert_eq!(
        app.editor().intervals()[0].interval,
        narrated_dataset::Interval::from_secs(5.0, 8.5)
    );
    // Only an accelerometer here: the gyro view has no rows; hiding the wrist empties
    // the acc view too.
    press(&mut app, "GG");
    assert_eq!(app.state.group, ChannelGroup::Gyr);
    assert!(!screen(&mut app).contains("wrist_r  "), "no gyro row");
    press(&mut app, "G");
    assert!(screen(&mut app).contains("wrist_r  "));
    press(&mut app, "P ");
    code(&mut app, KeyCode::Esc);
    assert!(app.state.hidden.contains("wrist_r"));
    assert!(!screen(&mut app).contains("wrist_r  "));
}

#[test]
fn keymap_overrides_from_toml() {
    let map = keymap::Keymap::from_toml("[keys]\nundo = \"z\"\nredo = \"ctrl-y\"\n").unwrap();
    let k = |c, m| KeyEvent::new(c, m);
    assert_eq!(
        map.action(&k(KeyCode::Char('z'), KeyModifiers::NONE)),
        Some(keymap::Action::Undo)
    );
    assert_eq!(map.action(&k(KeyCode::Char('u'), KeyModifiers::NONE)), None);
    assert_eq!(
        map.action(&k(KeyCode::Char('y'), KeyModifiers::CONTROL)),
        Some(keymap::Action::Redo)
    );
    assert!(map.help_lines().iter().any(|l| l.trim() == "z  undo"));
    assert_eq!(keymap::Action::PanLeft.name(), "pan_left");
    let err = keymap::Keymap::from_toml("[keys]\nteleport = \"t\"\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("keys.teleport"), "{err}");
    let err = keymap::Keymap::from_toml("[keys]\nundo = \"ctrl-\"\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("not a key"), "{err}");
}

#[test]
fn paraphrases_paste_fuzzy_classes_and_every_weak_tier() {
    use narrated_dataset::{Interval, WeakLabel};
    let tmp = tempfile::tempdir().unwrap();
    let path = session(tmp.path());
    let weak = |source: &str, a: f64, b: f64, label: &str| WeakLabel {
        source: source.into(),
        interval: Interval::from_secs(a, b),
        label: label.into(),
        class_key: None,
        confidence: 0.8,
    };
    SessionDir::open(&path)
        .unwrap()
        .write_weak_labels(&[
            weak("imu.posture", 0.0, 30.0, "stand"),
            weak("imu.locomotion", 0.0, 29.0, "walk"),
            weak("video.motion", 30.0, 60.0, "still"),
        ])
        .unwrap();
    let mut app = load(&path, "ana", Taxonomy::default_v1()).unwrap();
    let s = screen(&mut app);
    for row in ["posture  sss", "locomoti www", "motion   "] {
        assert!(s.contains(row), "tier row `{row}` missing:\n{s}");
    }
    assert!(s.contains("0 to check"), "{s}");
    press(&mut app, "ne");
    app.paste("walking to\nthe door");
    code(&mut app, KeyCode::Enter);
    press(&mut app, "a");
    press(&mut app, "sitting down");
    code(&mut app, KeyCode::Enter);
    let iv = app.editor().intervals()[0].clone();
    assert_eq!(
        iv.narrations[0].text, "walking tothe door",
        "control characters dropped"
    );
    assert_eq!(iv.class_key.as_deref(), Some("walk"));
    press(&mut app, "R");
    let iv = app.editor().intervals()[0].clone();
    assert_eq!(iv.narrations[0].text, "sitting down");
    assert_eq!(
        iv.class_key.as_deref(),
        Some("sit"),
        "class follows the new primary"
    );
    press(&mut app, "X");
    assert_eq!(app.editor().intervals()[0].narrations.len(), 1);
    // Fuzzy picker: "drk" finds drink first.
    let taxonomy = app.editor().taxonomy();
    assert_eq!(modes::class::choices(taxonomy, "drk")[0].0, "drink");
    assert_eq!(modes::class::choices(taxonomy, "").len(), 23);
}

/// A model's `predictions.arrow` shows as the `model` tier; `A` takes the proposal under
/// the cursor (the most confident of those overlapping) as a new interval whose caption
/// stays the model's, and flagged for review, until the annotator confirms it.
#[test]
fn model_proposals_are_a_tier_and_a_draft_an_expert_confirms() {
    use narrated_dataset::{Interval, NarrationSource, Prediction, Predictions};
    let tmp = tempfile::tempdir().unwrap();
    let path = session(tmp.path());
    let proposal = |a: f64, b: f64, score: f64, caption: &str, class: Option<&str>| Prediction {
        interval: Interval::from_secs(a, b),
        score,
        identity: vec![1.0, 0.0],
        window: 0,
        fragments: 1,
        caption: Some(caption.into()),
        class_key: class.map(str::to_owned),
    };
    SessionDir::open(&path)
        .unwrap()
        .write_predictions(&Predictions {
            model: "runs/narrator".into(),
            threshold: 0.3,
            rows: vec![
                proposal(2.0, 8.0, 0.9, "a person walks forward", Some("walk")),
                proposal(5.0, 12.0, 0.4, "sitting down", Some("sit")),
                proposal(40.0, 50.0, 0.7, "standing still at the counter", None),
            ],
        })
        .unwrap();
    let mut app = load(&path, "ana", Taxonomy::default_v1()).unwrap();
    let s = screen(&mut app);
    let row = s
        .lines()
        .find(|l| l.starts_with("model"))
        .unwrap_or_default();
    for part in ["[walk===", "[sit=", "[standing==="] {
        assert!(
            row.contains(part),
            "`{part}` missing from the model tier:\n{s}"
        );
    }
    assert!(
        row.find("[walk") < row.find("[sit") && row.find("[sit") < row.find("[standing"),
        "{row}"
    );
    press(&mut app, "A");
    assert!(
        app.editor().intervals().is_empty(),
        "nothing under the cursor at 0 s"
    );
    assert!(s.contains("expert"), "{s}");
    // To ~5 s: inside both the walk and the sit proposal; walk is more confident.
    for _ in 0..7 {
        code(&mut app, KeyCode::Right);
    }
    let s = screen(&mut app);
    assert!(
        s.contains("model 2.00–8.00 s  score 0.90  class walk  “a person walks forward”"),
        "{s}"
    );
    press(&mut app, "A");
    let iv = app.editor().intervals()[0].clone();
    assert_eq!(iv.interval, Interval::from_secs(2.0, 8.0));
    assert_eq!(iv.class_key.as_deref(), Some("walk"));
    let n = &iv.narrations[0];
    assert_eq!(
        (n.text.as_str(), n.source, n.author.as_deref(), n.confidence),
        (
            "a person walks forward",
            NarrationSource::Model,
            Some("runs/narrator"),
            Some(0.9)
        )
    );
    let model_issue = |app: &App| {
        app.state
            .issues()
            .iter()
            .any(|i| i.kind == crate::IssueKind::ModelToReview)
    };
    assert!(model_issue(&app));
    // Confirming the text (edit, Enter) makes it the annotator's.
    press(&mut app, "e");
    code(&mut app, KeyCode::Enter);
    let n = &app.editor().intervals()[0].narrations[0];
    assert_eq!(
        (n.text.as_str(), n.source, n.author.as_deref()),
        (
            "a person walks forward",
            NarrationSource::Expert,
            Some("ana")
        )
    );
    assert!(!model_issue(&app));
}
