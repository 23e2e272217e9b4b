//! The annotation UI on an hour-long, 15-sensor session: startup (lock, snapshot, journal
//! replay, IMU read, signal pyramids, first draw) and the time of every redraw over a
//! scripted pan/zoom/select sequence, p50/p99/max. Budgets from the issue: startup < 1 s,
//! p99 redraw < 16 ms. Rendering goes to ratatui's `TestBackend` (200 × 50), so the
//! figures are the UI's own work, without the terminal's.
//!
//! `cargo bench --bench annotate_ui` — the session is built once under
//! `target/bench-data/annotate/`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: a panic is its failure report

use narrated_annotate::tui;
use narrated_dataset::{
    AnnotatedInterval, BodyPosition, ChannelGroup, Duration, ImuTable, Interval, Narration,
    ParticipantId, ReviewState, Sensor, SessionDir, SessionId, SessionMeta, Taxonomy,
};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use std::path::Path;
use std::time::Instant;

const MINUTES: usize = 60;
const RATE: f64 = 30.0;

fn build(store: &Path) {
    let n = MINUTES * 60 * RATE as usize;
    let groups = vec![ChannelGroup::Acc, ChannelGroup::FreeAcc, ChannelGroup::Gyr];
    let sensors: Vec<Sensor> = BodyPosition::ALL
        .iter()
        .map(|p| Sensor {
            device_tag: p.code().into(),
            mac: None,
            position: *p,
            channels: groups.clone(),
        })
        .collect();
    let meta = SessionMeta::new(
        SessionId::new("hour").unwrap(),
        ParticipantId::new("P01").unwrap(),
        RATE,
        Duration::from_secs_f64(n as f64 / RATE),
        sensors.clone(),
    );
    let dir = SessionDir::create(store, meta).unwrap();
    let imu = ImuTable::from_fn(RATE, n, &sensors, |k, axis, i| {
        let t = i as f32 / RATE as f32;
        let g = if axis == 2 { 9.81 } else { 0.0 };
        g + 3.0 * ((t * (1.0 + k as f32 * 0.1)) + axis as f32).sin()
    });
    dir.write_imu(&imu).unwrap();
    // An annotated hour: an interval every 6 s.
    let intervals: Vec<AnnotatedInterval> = (0..(MINUTES * 10) as u64)
        .map(|i| AnnotatedInterval {
            id: i + 1,
            interval: Interval::from_secs(i as f64 * 6.0, i as f64 * 6.0 + 5.0),
            narrations: vec![Narration::expert("walking to the kitchen", "bench")],
            root: Some("walk".into()),
            class_key: Some("walk".into()),
            class_override: false,
            review: ReviewState::None,
            note: None,
        })
        .collect();
    dir.write_intervals(&intervals, Some("1.0.0")).unwrap();
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return; // test harness discovery: this benchmark has no tests
    }
    let store = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench-data/annotate");
    if !store.join("hour/imu.arrow").is_file() {
        let _ = fs_err::remove_dir_all(&store);
        build(&store);
    }
    let session = store.join("hour");
    let began = Instant::now();
    let mut app = tui::load(&session, "bench", Taxonomy::default_v1()).unwrap();
    let mut term = Terminal::new(TestBackend::new(200, 50)).unwrap();
    term.draw(|f| tui::draw::draw(f, &mut app)).unwrap();
    let startup = began.elapsed().as_secs_f64();

    let key = |c: KeyCode, m: KeyModifiers| KeyEvent::new(c, m);
    let mut script = Vec::new();
    for round in 0..20 {
        script.push(key(KeyCode::Char('-'), KeyModifiers::NONE)); // zoom out towards the hour
        for _ in 0..5 {
            script.push(key(KeyCode::Right, KeyModifiers::SHIFT));
        }
        script.push(key(KeyCode::Tab, KeyModifiers::NONE));
        for _ in 0..3 {
            script.push(key(KeyCode::Right, KeyModifiers::NONE));
        }
        if round % 2 == 0 {
            script.push(key(KeyCode::Char('+'), KeyModifiers::NONE));
        }
        script.push(key(KeyCode::Left, KeyModifiers::SHIFT));
    }
    let mut times: Vec<f64> = Vec::with_capacity(script.len());
    for k in script {
        app.key(k);
        let t = Instant::now();
        term.draw(|f| tui::draw::draw(f, &mut app)).unwrap();
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    let pct = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
    println!(
        "session: {MINUTES} min, 15 sensors × 9 channels at {RATE} Hz, {} intervals",
        app.editor().intervals().len()
    );
    println!(
        "startup (load + first draw) {:.0} ms   [budget 1000 ms: {}]",
        startup * 1e3,
        if startup < 1.0 { "ok" } else { "OVER" }
    );
    println!(
        "redraw over {} keys: p50 {:.2} ms  p99 {:.2} ms  max {:.2} ms   [budget p99 16 ms: {}]",
        times.len(),
        pct(0.5),
        pct(0.99),
        times[times.len() - 1],
        if pct(0.99) < 16.0 { "ok" } else { "OVER" }
    );
}
