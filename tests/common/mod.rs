//! Helpers shared by the integration tests.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report
#![allow(dead_code)]

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

/// The `narrated` binary under test.
pub fn narrated() -> Command {
    Command::new(env!("CARGO_BIN_EXE_narrated"))
}

/// Runs `narrated` with `args`, returning the output.
pub fn run(args: &[&str]) -> Output {
    narrated().args(args).output().expect("narrated runs")
}

/// Runs `narrated` and asserts success, returning stdout.
pub fn run_ok(args: &[&str]) -> String {
    let out = run(args);
    assert!(
        out.status.success(),
        "narrated {args:?} failed: {}\n{}",
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8(out.stdout).expect("utf-8 stdout")
}

/// Copies the folder `from` to `to` (created), files and subfolders.
pub fn copy_dir(from: &Path, to: &Path) {
    fs_err::create_dir_all(to).unwrap();
    for entry in fs_err::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        let dest = to.join(path.file_name().unwrap());
        if path.is_dir() {
            copy_dir(&path, &dest);
        } else {
            fs_err::copy(&path, &dest).unwrap();
        }
    }
}

/// Runs a Python script from tests/python with `stdin`, returning stdout. Fails with a
/// pointer to `make test-deps` when the reference packages are missing.
pub fn python(script: &str, args: &[&str], stdin: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/python")
        .join(script);
    let mut child = Command::new("python3")
        .arg(&path)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 is installed");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(stdin.as_bytes())
        .expect("write stdin");
    let out = child.wait_with_output().expect("python3 finishes");
    assert!(
        out.status.success(),
        "{script} failed (reference packages missing? run `make test-deps`):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8")
}

/// The deterministic generator of test cases: the crate's own.
#[allow(unused_imports)] // not every test binary draws cases
pub use narrated_dataset::rng::SplitMix64 as Rng;

/// A session with one accelerometer on the right wrist, `seconds` long at 30 Hz (gravity
/// only), and the given intervals.
pub fn wrist_session(
    store: &Path,
    id: &str,
    seconds: f64,
    intervals: &[narrated_dataset::AnnotatedInterval],
) -> narrated_dataset::SessionDir {
    use narrated_dataset::{
        BodyPosition, ChannelGroup, Duration, ImuTable, ParticipantId, Sensor, SessionDir,
        SessionId, SessionMeta,
    };
    let sensors = [Sensor {
        device_tag: "w".into(),
        mac: None,
        position: BodyPosition::WristRight,
        channels: vec![ChannelGroup::Acc],
    }];
    let meta = SessionMeta::new(
        SessionId::new(id).unwrap(),
        ParticipantId::new("P09").unwrap(),
        30.0,
        Duration::from_secs_f64(seconds),
        sensors.to_vec(),
    );
    let dir = SessionDir::create(store, meta).unwrap();
    let n = (seconds * 30.0) as usize;
    // Still, gravity on z.
    let imu = ImuTable::from_fn(30.0, n, &sensors, |_, c, _| if c == 2 { 9.81 } else { 0.0 });
    dir.write_imu(&imu).unwrap();
    dir.write_intervals(intervals, Some("1.0.0")).unwrap();
    dir
}

/// An expert interval with narrations and a class.
pub fn interval(
    id: u64,
    start_s: f64,
    end_s: f64,
    texts: &[&str],
    class: &str,
) -> narrated_dataset::AnnotatedInterval {
    narrated_dataset::AnnotatedInterval {
        id,
        interval: narrated_dataset::Interval::from_secs(start_s, end_s),
        narrations: texts
            .iter()
            .map(|t| narrated_dataset::Narration::expert(*t, "ann"))
            .collect(),
        root: Some(class.into()),
        class_key: Some(class.into()),
        class_override: true,
        review: narrated_dataset::ReviewState::None,
        note: None,
    }
}

/// Runs `narrated simulate ARGS --out OUT` and returns what it printed (one session folder
/// per line).
pub fn simulate(out: &Path, args: &[&str]) -> String {
    let mut all = vec!["simulate"];
    all.extend_from_slice(args);
    all.extend(["--out", out.to_str().expect("utf-8 path")]);
    run_ok(&all)
}

/// Simulated participants (`--participants N --minutes M --seed S`, no video, no audio)
/// ingested into `dir/store` and exported twice: `(shards without intervals, shards with
/// the simulator's script imported as expert intervals)`.
pub fn simulated_shards(
    dir: &Path,
    participants: u32,
    minutes: u32,
    seed: u64,
) -> (PathBuf, PathBuf) {
    let s = |p: &Path| p.to_str().expect("utf-8 path").to_owned();
    let (raw, store) = (dir.join("raw"), dir.join("store"));
    let printed = simulate(
        &raw,
        &[
            "--participants",
            &participants.to_string(),
            "--minutes",
            &minutes.to_string(),
            "--no-video",
            "--no-audio",
            "--seed",
            &seed.to_string(),
        ],
    );
    let sessions: Vec<&str> = printed.lines().map(str::trim).collect();
    let store_s = s(&store);
    let mut args = vec!["ingest"];
    args.extend(&sessions);
    args.extend(["--out", &store_s]);
    run_ok(&args);
    let bare = dir.join("shards-bare");
    run_ok(&["export", &store_s, "--out", &s(&bare)]);
    for raw_session in &sessions {
        let name = Path::new(raw_session).file_name().unwrap();
        let truth = Path::new(raw_session).join("truth.json");
        run_ok(&[
            "annotations",
            "import",
            "--format",
            "truth",
            "--annotator",
            "simulator",
            &s(&store.join(name)),
            &s(&truth),
        ]);
    }
    let shards = dir.join("shards");
    run_ok(&["export", &store_s, "--out", &s(&shards)]);
    (bare, shards)
}

/// The reference venv's Python (PyTorch, transformers, ...), set up by `make test-deps`.
pub fn reference_python() -> PathBuf {
    let venv = std::env::var_os("NARRATED_REF_VENV").map_or_else(
        || PathBuf::from(std::env::var("HOME").unwrap()).join(".cache/narrated/ref-venv"),
        PathBuf::from,
    );
    let python = venv.join("bin/python");
    assert!(
        python.exists(),
        "{} missing: run `make test-deps` (sets up the PyTorch reference venv)",
        python.display()
    );
    python
}

/// Runs `tests/python/<script>` in the reference venv with `request` as JSON on stdin and
/// returns its JSON stdout.
pub fn run_reference(script: &str, request: &serde_json::Value) -> serde_json::Value {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/python")
        .join(script);
    let mut child = Command::new(reference_python())
        .arg(script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(request.to_string().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "reference failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}
