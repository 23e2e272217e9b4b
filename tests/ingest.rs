//! `narrated ingest` on simulated sessions: synchronization accuracy against the truth the
//! simulator recorded, gap masking, the quality report, and failure isolation in batches.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::{run, run_ok};
use narrated_dataset::{BodyPosition, ChannelGroup, SessionDir};
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn json(path: &Path) -> Value {
    serde_json::from_str(&fs_err::read_to_string(path).unwrap()).unwrap()
}

/// Per-stream sync error against truth: every stream's fitted model applied to its true
/// device time of the same instants; the global affine map true → session clock is
/// fitted over all IMU streams, and each stream's deviation from it is its error. Media
/// streams (recorder, camera) are judged against the same map.
fn sync_errors_ms(truth: &Value, sync: &Value, report: &Value) -> Vec<(String, f64, f64)> {
    let d = truth["duration_s"].as_f64().unwrap();
    let mut per = Vec::new();
    for s in sync.as_array().unwrap() {
        let pos = s["position"].as_str().unwrap().to_owned();
        let m = &s["sync"]["fit"]["model"];
        let spec = truth["streams"]["imu"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["position"] == pos.as_str())
            .unwrap();
        let clock = &spec["clock"];
        // Over the stream's own recording: a sensor that died is not judged after its death.
        let (from, to) = (
            spec["start_s"].as_f64().unwrap().max(0.0),
            spec["end_s"].as_f64().unwrap().min(d),
        );
        let (o, dr) = (
            clock["offset_s"].as_f64().unwrap(),
            clock["drift_ppm"].as_f64().unwrap() * 1e-6,
        );
        let (mo, mr) = (m["offset_s"].as_f64().unwrap(), m["rate"].as_f64().unwrap());
        let pts: Vec<(f64, f64)> = (from.ceil() as usize..to as usize)
            .map(|k| {
                let t = k as f64;
                (t, mo + mr * (o + t * (1.0 + dr)))
            })
            .collect();
        per.push((pos, pts));
    }
    let all: Vec<(f64, f64)> = per.iter().flat_map(|(_, p)| p.iter().copied()).collect();
    let n = all.len() as f64;
    let (mx, my) = all
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let b = all.iter().map(|(x, y)| (x - mx) * (y - my)).sum::<f64>()
        / all.iter().map(|(x, _)| (x - mx) * (x - mx)).sum::<f64>();
    let a = my - b * mx;
    for m in report["media"].as_array().unwrap() {
        let key = if m["kind"] == "video" {
            "video"
        } else {
            "audio_recorder"
        };
        let clock = &truth["streams"][key]["clock"];
        let (o, dr) = (
            clock["offset_s"].as_f64().unwrap(),
            clock["drift_ppm"].as_f64().unwrap() * 1e-6,
        );
        let model = &m["model"];
        assert!(!model.is_null(), "{key} was not synchronized");
        let (mo, mr) = (
            model["offset_s"].as_f64().unwrap(),
            model["rate"].as_f64().unwrap(),
        );
        per.push((
            key.to_owned(),
            (0..(d as usize))
                .map(|k| (k as f64, mo + mr * (o + k as f64 * (1.0 + dr))))
                .collect(),
        ));
    }
    per.into_iter()
        .map(|(pos, pts)| {
            let mut e: Vec<f64> = pts
                .iter()
                .map(|(t, s)| (s - (a + b * t)).abs() * 1e3)
                .collect();
            e.sort_by(f64::total_cmp);
            (pos, e[e.len() / 2], e[e.len() - 1])
        })
        .collect()
}

#[test]
#[allow(clippy::too_many_lines)] // one batch, then every check per session
fn ingested_sessions_are_synchronized_within_a_sample() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw");
    let store = dir.path().join("store");
    let printed = common::simulate(
        &raw,
        &[
            "--participants",
            "2",
            "--minutes",
            "4",
            "--seed",
            "11",
            "--fail-probability",
            "1",
        ],
    );
    let sessions: Vec<PathBuf> = printed.lines().map(PathBuf::from).collect();
    // Transcription has its own test (tests/transcribe.rs).
    let mut args = vec!["ingest".to_owned(), "--no-transcribe".to_owned()];
    args.extend(sessions.iter().map(|s| s.display().to_string()));
    args.extend(["--out".into(), store.display().to_string()]);
    let summary = run_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(summary.contains("drift(ppm)"), "{summary}");

    for raw_dir in &sessions {
        let truth = json(&raw_dir.join("truth.json"));
        let id = raw_dir.file_name().unwrap().to_str().unwrap();
        let session = SessionDir::open(&store.join(id)).unwrap();
        assert_eq!(session.meta().sensors.len(), 15);
        // Consent travels with the session, for release builds to obey.
        let raw_toml: toml::Value =
            toml::from_str(&fs_err::read_to_string(raw_dir.join("session.toml")).unwrap()).unwrap();
        let consent = session
            .meta()
            .consent
            .clone()
            .expect("consent carried from session.toml");
        assert_eq!(
            Some(consent.withdrawn),
            raw_toml["consent"]["withdrawn"].as_bool()
        );
        assert_eq!(
            Some(consent.transcript_release),
            raw_toml["consent"]["transcript_release"].as_bool()
        );
        let sync = json(&session.path().join("sync.json"));
        let report = json(&session.path().join("report/quality.json"));
        let errors = sync_errors_ms(&truth, &sync, &report);
        assert_eq!(errors.len(), 17, "15 IMUs, the recorder and the camera");
        for (pos, median, max) in errors {
            assert!(
                median < 10.0 && max < 33.0,
                "{id} {pos}: sync error median {median:.2} ms, max {max:.2} ms"
            );
        }
        // The recorder's sound is kept on the session clock; the camera's frames indexed.
        let (pcm, rate) = narrated_simulate::audio::parse_wav(
            &fs_err::read(session.path().join("audio.wav")).unwrap(),
        )
        .unwrap();
        assert_eq!(rate, 16_000.0);
        assert!(
            (pcm.len() as f64 / 16_000.0 - session.meta().duration_ns.as_secs_f64()).abs() < 0.01
        );
        let video = json(&session.path().join("video.json"));
        let frames = video["frame_times_s"].as_array().unwrap();
        let fps = truth["streams"]["video"]["rate"].as_f64().unwrap();
        let media_end = {
            let c = &truth["streams"]["video"]["clock"];
            c["offset_s"].as_f64().unwrap()
                + (truth["duration_s"].as_f64().unwrap() + 1.0)
                    * (1.0 + c["drift_ppm"].as_f64().unwrap() * 1e-6)
        };
        // Every frame the simulator encoded but the last, which the MP4's edit list ends
        // before (ffprobe decodes the same count).
        let written = (media_end * fps).floor() as usize;
        assert!(
            frames.len() == written || frames.len() + 1 == written,
            "{} frames of {written}",
            frames.len()
        );
        let energy = video["motion_energy"].as_array().unwrap();
        assert_eq!(energy.len(), frames.len());
        let (mut moving, mut still) = (0.0, 0.0);
        for (t, e) in frames.iter().zip(energy) {
            let (t, e) = (t.as_f64().unwrap(), e.as_f64().unwrap());
            // The clap and jump of the opening sync block move; the first seconds are still.
            if (3.0..9.0).contains(&t) {
                moving += e;
            } else if (0.3..2.2).contains(&t) {
                still += e;
            }
        }
        assert!(
            moving > 5.0 * still,
            "motion energy {moving} during the sync gestures vs {still} standing"
        );
        // The report counts what truth says happened.
        for s in report["streams"].as_array().unwrap() {
            let t = truth["streams"]["imu"]
                .as_array()
                .unwrap()
                .iter()
                .find(|x| x["position"] == s["position"])
                .unwrap();
            assert_eq!(
                s["duplicates"].as_u64().unwrap() as usize,
                t["duplicated"].as_array().unwrap().len()
            );
            let dropped_truth: u64 = t["dropped"]
                .as_array()
                .unwrap()
                .iter()
                .map(|d| d[1].as_u64().unwrap())
                .sum();
            assert!(s["dropped_packets"].as_u64().unwrap() <= dropped_truth);
            assert!((s["measured_rate_hz"].as_f64().unwrap() - 30.0).abs() < 0.01);
        }
        assert!(
            fs_err::read_to_string(session.path().join("report/availability.svg"))
                .unwrap()
                .starts_with("<svg")
        );
        // Physics survives resampling: the trunk at rest reads gravity.
        let imu = session.read_imu().unwrap();
        let chest = imu.at(BodyPosition::Chest).unwrap();
        let (x, y, z) = (
            chest.channel(ChannelGroup::Acc, 0).unwrap(),
            chest.channel(ChannelGroup::Acc, 1).unwrap(),
            chest.channel(ChannelGroup::Acc, 2).unwrap(),
        );
        let first_stand = truth["events"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["activity"] == "stand")
            .unwrap();
        let k = ((first_stand["start"].as_f64().unwrap() + 1.0) * 30.0) as usize;
        let g = (x[k].powi(2) + y[k].powi(2) + z[k].powi(2)).sqrt();
        assert!((g - 9.81).abs() < 0.3, "|acc| at rest {g}");
        // Gaps longer than the limit stay masked.
        let failed = truth["streams"]["imu"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["failed"] == true)
            .unwrap();
        let pos: BodyPosition = failed["position"].as_str().unwrap().parse().unwrap();
        let valid = &imu.at(pos).unwrap().valid;
        assert!(
            !valid[valid.len() - 10],
            "{pos} failed part-way: the end of its grid is masked"
        );
        assert!(valid.iter().filter(|v| **v).count() > valid.len() / 5);
    }
}

#[test]
fn bad_sessions_fail_alone_and_leave_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw");
    let store = dir.path().join("store");
    let printed = common::simulate(
        &raw,
        &[
            "--participants",
            "2",
            "--minutes",
            "1",
            "--positions",
            "pelvis,wrist_r,thigh_l",
            "--no-video",
            "--no-audio",
        ],
    );
    let sessions: Vec<PathBuf> = printed.lines().map(PathBuf::from).collect();
    // Corrupt line 40 of one export of the second session.
    let csv = fs_err::read_dir(sessions[1].join("imu"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let text = fs_err::read_to_string(&csv).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    lines[39] = lines[39].replacen(',', ",x", 3);
    fs_err::write(&csv, lines.join("\n") + "\n").unwrap();
    let out = run(&[
        "ingest",
        sessions[0].to_str().unwrap(),
        sessions[1].to_str().unwrap(),
        "--out",
        store.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&format!("{}:40", csv.display())), "{err}");
    assert!(
        store.join("P01_s1/imu.arrow").is_file(),
        "the good session is ingested"
    );
    let names: Vec<String> = fs_err::read_dir(&store)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(names, ["P01_s1"], "no trace of the failed session");

    fs_err::remove_file(sessions[1].join("sensors.toml")).unwrap();
    let out = run(&[
        "ingest",
        sessions[1].to_str().unwrap(),
        "--out",
        store.to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing sensor map"));
}

#[test]
fn mcap_sessions_ingest_too() {
    let dir = tempfile::tempdir().unwrap();
    let (raw, store) = (dir.path().join("raw"), dir.path().join("store"));
    let printed = common::simulate(
        &raw,
        &[
            "--participants",
            "1",
            "--minutes",
            "4",
            "--seed",
            "11",
            "--format",
            "mcap",
            "--no-video",
            "--no-audio",
        ],
    );
    let session_raw = PathBuf::from(printed.trim());
    run_ok(&[
        "ingest",
        session_raw.to_str().unwrap(),
        "--out",
        store.to_str().unwrap(),
    ]);
    let session = SessionDir::open(&store.join("P01_s1")).unwrap();
    // sensor_msgs/Imu has no free acceleration: the store says so instead of inventing it.
    for s in &session.meta().sensors {
        assert_eq!(
            s.channels,
            vec![ChannelGroup::Acc, ChannelGroup::Gyr, ChannelGroup::Quat],
            "{}",
            s.position
        );
    }
    let truth = json(&session_raw.join("truth.json"));
    let sync = json(&session.path().join("sync.json"));
    let report = json(&session.path().join("report/quality.json"));
    for (pos, median, max) in sync_errors_ms(&truth, &sync, &report) {
        assert!(
            median < 10.0 && max < 33.0,
            "{pos}: sync error median {median:.2} ms, max {max:.2} ms"
        );
    }
}

#[test]
fn a_labs_own_csv_layout_ingests_real_watch_data() {
    // Real data: the bundled BasicMotions excerpt (smart watch, 10 Hz), written the way a
    // lab's logger might: milliseconds, acceleration in g, gyroscope in deg/s.
    let ts = fs_err::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/data/basicmotions-excerpt.ts"),
    )
    .unwrap();
    let cases: Vec<Vec<Vec<f64>>> = ts
        .lines()
        .filter(|l| !l.starts_with(['@', '#']) && !l.trim().is_empty())
        .map(|l| {
            l.rsplit_once(':')
                .unwrap()
                .0
                .split(':')
                .map(|d| d.split(',').map(|v| v.parse().unwrap()).collect())
                .collect()
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("watch_day1");
    fs_err::create_dir_all(raw.join("imu")).unwrap();
    let mut csv = String::from("# exported by the lab logger\ntime;ax;ay;az;gx;gy;gz\n");
    let mut originals = Vec::new();
    for (c, case) in cases.iter().enumerate() {
        for k in 0..case[0].len() {
            let t_ms = (c * case[0].len() + k) * 100;
            let g: Vec<f64> = (0..3).map(|a| case[a][k] / 9.80665).collect();
            let d: Vec<f64> = (3..6).map(|a| case[a][k].to_degrees()).collect();
            let _ = writeln!(
                csv,
                "{t_ms};{};{};{};{};{};{}",
                g[0], g[1], g[2], d[0], d[1], d[2]
            );
            originals.push((t_ms, case[0][k], case[3][k]));
        }
    }
    fs_err::write(raw.join("imu/watch.csv"), csv).unwrap();
    fs_err::write(
        raw.join("imu_format.toml"),
        "delimiter = \";\"\nheader_row = 2\ntime_column = \"time\"\ntime_unit = \"ms\"\n[channels.free_acc]\ncolumns = [\"ax\", \"ay\", \"az\"]\nunit = \"g\"\n[channels.gyr]\ncolumns = [\"gx\", \"gy\", \"gz\"]\nunit = \"deg/s\"\n",
    )
    .unwrap();
    fs_err::write(
        raw.join("sensors.toml"),
        "[[sensor]]\ntag = \"watch\"\nposition = \"wrist(r)\"\n",
    )
    .unwrap();
    let store = dir.path().join("store");
    run_ok(&[
        "ingest",
        raw.to_str().unwrap(),
        "--out",
        store.to_str().unwrap(),
    ]);
    let session = SessionDir::open(&store.join("watch_day1")).unwrap();
    assert_eq!(
        session.meta().sensors[0].channels,
        vec![ChannelGroup::FreeAcc, ChannelGroup::Gyr]
    );
    let imu = session.read_imu().unwrap();
    let wrist = imu.at(BodyPosition::WristRight).unwrap();
    // Grid instants that coincide with original samples carry the original values.
    for &(t_ms, ax, gx) in originals.iter().step_by(37) {
        let k = t_ms * 30 / 1000;
        assert!(
            (f64::from(wrist.channel(ChannelGroup::FreeAcc, 0).unwrap()[k]) - ax).abs() < 1e-4,
            "acc at {t_ms} ms"
        );
        assert!(
            (f64::from(wrist.channel(ChannelGroup::Gyr, 0).unwrap()[k]) - gx).abs() < 1e-4,
            "gyr at {t_ms} ms"
        );
    }
    assert!(wrist.valid.iter().all(|v| *v), "10 Hz samples are not gaps");
    // A wrong mapping is an error naming the file and field.
    fs_err::write(raw.join("imu_format.toml"), "time_column = \"time\"\ntime_unit = \"minutes\"\n[channels.gyr]\ncolumns = [\"gx\", \"gy\", \"gz\"]\nunit = \"deg/s\"\n").unwrap();
    let out = run(&[
        "ingest",
        raw.to_str().unwrap(),
        "--out",
        dir.path().join("store2").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("imu_format.toml") && err.contains("minutes"),
        "{err}"
    );
}

#[test]
fn a_corrupt_mcap_chunk_is_an_error_naming_its_offset() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw");
    let printed = common::simulate(
        &raw,
        &[
            "--participants",
            "1",
            "--minutes",
            "0.5",
            "--format",
            "mcap",
            "--positions",
            "pelvis,wrist_r",
            "--no-video",
            "--no-audio",
        ],
    );
    let session = PathBuf::from(printed.trim());
    let mcap = session.join("imu.mcap");
    let mut bytes = fs_err::read(&mcap).unwrap();
    // Damage the middle of the data section (inside a compressed chunk).
    let mid = bytes.len() / 3;
    for b in &mut bytes[mid..mid + 64] {
        *b ^= 0x5A;
    }
    fs_err::write(&mcap, &bytes).unwrap();
    let out = run(&[
        "ingest",
        session.to_str().unwrap(),
        "--out",
        dir.path().join("store").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        err.contains("imu.mcap") && (err.contains("byte offset") || err.contains("corrupt")),
        "{err}"
    );
    assert!(!dir.path().join("store/P01_s1").exists());
}

#[test]
fn a_silent_camera_is_synchronized_by_its_motion() {
    let dir = tempfile::tempdir().unwrap();
    let (raw, store) = (dir.path().join("raw"), dir.path().join("store"));
    // --no-audio: no recorder, and the camera records no sound track.
    let printed = common::simulate(
        &raw,
        &[
            "--minutes",
            "4",
            "--seed",
            "5",
            "--positions",
            "chest,pelvis,wrist_l,wrist_r,thigh_l,shin_r",
            "--no-audio",
        ],
    );
    let raw_dir = PathBuf::from(printed.trim());
    run_ok(&[
        "-q",
        "ingest",
        "--no-transcribe",
        printed.trim(),
        "--out",
        store.to_str().unwrap(),
    ]);
    let session = store.join(raw_dir.file_name().unwrap());
    let report = json(&session.join("report/quality.json"));
    let video = &report["media"][0];
    assert_eq!(video["kind"], "video");
    assert_eq!(video["sync_method"], "motion", "{video}");
    let errors = sync_errors_ms(
        &json(&raw_dir.join("truth.json")),
        &json(&session.join("sync.json")),
        &report,
    );
    let (_, median, max) = errors.iter().find(|(k, ..)| k == "video").unwrap();
    eprintln!("silent camera: median {median:.1} ms, max {max:.1} ms");
    // Motion is much coarser than clap onsets (acceleration leads the visible motion):
    // measured 27–58 ms median, 50–140 ms max over seeds 5, 7, 9; asserted within two
    // frames at the median and five at worst.
    assert!(
        *median < 67.0 && *max < 167.0,
        "camera by motion: median {median:.1} ms, max {max:.1} ms"
    );
    // Its frames are indexed on the session clock like any camera's.
    assert!(session.join("video.json").is_file());
}

/// Seeds (3 participants × 4 min) on which the first method (trunk-only matches at the
/// sync gestures, least squares over them) left sessions out of target: seed 106 all three
/// (worst stream 250 ms off at its worst instant), seed 107 two (347 ms).
const SEEDS_THE_FIRST_METHOD_FAILED: [&str; 2] = ["106", "107"];

/// Sync on sessions the first method (trunk-only matches at the opening and closing
/// gestures and every 4 minutes) got wrong, judged by `--truth-from`: no stream is more
/// than a sample off at its worst instant (33 ms) unless its report says so, and none is
/// 10 ms off or more at the median — and the report's true errors are this file's own
/// computation (`sync_errors_ms`), not a second opinion. Seed 106 is also one where an
/// arm's window anchors agreed on a wrong line (P01's right wrist, 10.5 ms median) until
/// the arms were put on their claps: every session has at least two arms corrected, each
/// recorded in `sync.json`. The sweep over 90 sessions is `make bench-sync`.
#[test]
fn sync_holds_where_the_first_method_failed_and_flags_what_it_cannot_trust() {
    let dir = tempfile::tempdir().unwrap();
    for seed in SEEDS_THE_FIRST_METHOD_FAILED {
        let raw = dir.path().join(format!("raw-{seed}"));
        let store = dir.path().join(format!("store-{seed}"));
        let printed = common::simulate(
            &raw,
            &[
                "--participants",
                "3",
                "--minutes",
                "4",
                "--seed",
                seed,
                "--no-video",
            ],
        );
        let mut args = vec!["ingest", "--no-transcribe"];
        let sessions: Vec<&str> = printed.lines().collect();
        args.extend(&sessions);
        let (store_s, raw_s) = (store.to_str().unwrap(), raw.to_str().unwrap());
        args.extend(["--out", store_s, "--truth-from", raw_s]);
        let summary = run_ok(&args);
        assert!(
            summary.contains("±ms typ/max") && summary.contains("true max"),
            "{summary}"
        );
        for session in &sessions {
            let id = Path::new(session).file_name().unwrap().to_str().unwrap();
            let report = json(&store.join(id).join("report/quality.json"));
            let truth = json(&Path::new(session).join("truth.json"));
            let sync = json(&store.join(id).join("sync.json"));
            let ours: Vec<(String, f64, f64)> = sync_errors_ms(&truth, &sync, &report);
            let worst = ours.iter().map(|e| e.2).fold(0.0, f64::max);
            let corrected: Vec<&Value> = sync
                .as_array()
                .unwrap()
                .iter()
                .filter_map(|e| {
                    e["sync"]["correction"]
                        .as_object()
                        .map(|_| &e["sync"]["correction"])
                })
                .collect();
            assert!(corrected.len() >= 2, "seed {seed} {id}: {sync}");
            for c in &corrected {
                assert_eq!(c["gesture"], "claps", "{c}");
                assert!(c["felt_by"][0].as_u64().unwrap() >= 3, "{c}");
            }
            for s in report["streams"].as_array().unwrap() {
                let pos = s["position"].as_str().unwrap();
                let e = &s["true_error_ms"];
                let (median, max) = (
                    e["median_ms"].as_f64().unwrap(),
                    e["max_ms"].as_f64().unwrap(),
                );
                let flagged = s["sync_flagged"].as_bool().unwrap();
                assert!(
                    max < 33.0 || flagged,
                    "seed {seed} {id} {pos}: max {max:.1} ms, not flagged"
                );
                assert!(
                    median < 10.0,
                    "seed {seed} {id} {pos}: median {median:.1} ms"
                );
                assert!(s["uncertainty_ms"].as_f64().unwrap() > 0.0);
                // With no stream far off, the report's map is this file's plain fit.
                if worst < 33.0 {
                    let (_, m, x) = ours.iter().find(|(p, ..)| p == pos).unwrap();
                    assert!((m - median).abs() < 1e-6 && (x - max).abs() < 1e-6, "{pos}");
                }
            }
        }
    }
}

/// The recorder on the two sessions where it followed the wrong claps (`make
/// bench-transcribe-sessions`, four sensors, two of them arms: 3 minutes, seed 3's P03 and
/// seed 4's P04). In P03 both wrists felt the swing into the opening claps as an impact,
/// and the pair it makes with the first contact came first: the recorder was put 0.44 s
/// off and its closing claps "not heard". In P04 the left wrist's clock is 2 s off (too
/// few anchors, offset only): the opening claps were that wrist's, the closing the other's.
/// Chosen together, opening and closing pairs that agree with the recorder's own span,
/// from the more certain arm, put it within a sample; the wrist itself stays flagged.
#[test]
fn the_recorder_follows_the_claps_not_the_swing_into_them_nor_an_arm_seconds_off_which_is_named() {
    let dir = tempfile::tempdir().unwrap();
    for (seed, participants, session) in [("3", "3", "P03_s1"), ("4", "4", "P04_s1")] {
        let raw = dir.path().join(format!("raw-{seed}"));
        common::simulate(
            &raw,
            &[
                "--participants",
                participants,
                "--minutes",
                "3",
                "--seed",
                seed,
                "--positions",
                "chest,pelvis,wrist_l,wrist_r",
                "--no-video",
            ],
        );
        let store = dir.path().join(format!("store-{seed}"));
        let raw_session = raw.join(session);
        run_ok(&[
            "ingest",
            "--no-transcribe",
            raw_session.to_str().unwrap(),
            "--out",
            store.to_str().unwrap(),
            "--truth-from",
            raw.to_str().unwrap(),
        ]);
        let report = json(&store.join(session).join("report/quality.json"));
        let recorder = &report["media"][0];
        assert_eq!(
            recorder["sync_events"], 4,
            "seed {seed} {session}: {recorder}"
        );
        let truth = &recorder["true_error_ms"];
        let (median, max) = (
            truth["median_ms"].as_f64().unwrap(),
            truth["max_ms"].as_f64().unwrap(),
        );
        assert!(
            median < 10.0 && max < 33.0,
            "seed {seed} {session}: recorder {median:.1} ms median, {max:.1} ms max"
        );
        if seed == "4" {
            let wrist = report["streams"]
                .as_array()
                .unwrap()
                .iter()
                .find(|s| s["position"] == "wrist_l")
                .unwrap();
            assert_eq!(wrist["sync_flagged"], true, "{wrist}");
            // Its worst case no longer claims ±105 ms for a clock 2 s off: the claps it
            // felt 2 s from the other wrist's say so.
            let (claimed, true_max) = (
                wrist["uncertainty_max_ms"].as_f64().unwrap(),
                wrist["true_error_ms"]["max_ms"].as_f64().unwrap(),
            );
            assert!(
                true_max > 1000.0 && claimed >= true_max,
                "wrist_l claims ±{claimed:.0} ms, truly {true_max:.0} ms off"
            );
        }
    }
}

#[test]
fn truth_from_a_file_that_is_not_truth_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw");
    let printed = common::simulate(
        &raw,
        &["--minutes", "2", "--seed", "3", "--no-video", "--no-audio"],
    );
    let bad = dir.path().join("truth.json");
    fs_err::write(&bad, "{\"duration_s\": 1}\n").unwrap();
    let store = dir.path().join("store");
    let out = run(&[
        "ingest",
        printed.trim(),
        "--no-transcribe",
        "--out",
        store.to_str().unwrap(),
        "--truth-from",
        bad.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("truth.json") && err.contains("streams"),
        "{err}"
    );
    assert!(!store.join("P01_s1").exists(), "nothing half-written");
}
