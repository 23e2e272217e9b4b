//! `narrated simulate` end to end: raw sessions read back by independent readers
//! (Python csv, the official mcap + mcap-ros2-support packages, ffprobe, wave), checked
//! against the truth the simulator wrote; determinism and scale.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::{python, run_ok};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn truth(dir: &Path) -> Value {
    serde_json::from_str(&fs_err::read_to_string(dir.join("truth.json")).unwrap()).unwrap()
}

fn media_end(t: &Value, stream: &str) -> f64 {
    let c = &t["streams"][stream]["clock"];
    let d = t["duration_s"].as_f64().unwrap() + 1.0;
    c["offset_s"].as_f64().unwrap() + d * (1.0 + c["drift_ppm"].as_f64().unwrap() * 1e-6)
}

fn ffprobe(path: &Path) -> Value {
    let out = std::process::Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-show_streams",
            "-show_format",
            "-of",
            "json",
        ])
        .arg(path)
        .output()
        .expect("ffprobe is installed (make test-deps)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
#[allow(clippy::too_many_lines)] // one session, every file format checked in turn
fn raw_sessions_read_back_with_independent_readers() {
    let out = tempfile::tempdir().unwrap();
    let printed = run_ok(&[
        "simulate",
        "--participants",
        "2",
        "--minutes",
        "1.5",
        "--seed",
        "3",
        "--format",
        "both",
        "--out",
        out.path().to_str().unwrap(),
    ]);
    let dirs: Vec<PathBuf> = printed.lines().map(PathBuf::from).collect();
    assert_eq!(dirs.len(), 2);
    for dir in &dirs {
        let t = truth(dir);
        let read: Value =
            serde_json::from_str(&python("read_raw_session.py", &[dir.to_str().unwrap()], ""))
                .unwrap();
        let imus = t["streams"]["imu"].as_array().unwrap();
        assert_eq!(imus.len(), 15);
        let mut total_packets = 0;
        for imu in imus {
            let tag = imu["tag"].as_str().unwrap();
            let csv = &read["csv"][tag];
            let zero = imu["zero_first_row"].as_bool().unwrap();
            let packets = imu["packets"].as_u64().unwrap() as usize;
            total_packets += packets;
            assert_eq!(
                csv["n_rows"].as_u64().unwrap() as usize,
                packets + usize::from(zero),
                "{tag}"
            );
            assert_eq!(csv["preamble"]["DeviceTag"], tag);
            assert_eq!(csv["preamble"]["OutputRate"], "30Hz");
            let header: Vec<&str> = csv["header"]
                .as_array()
                .unwrap()
                .iter()
                .map(|h| h.as_str().unwrap())
                .collect();
            let euler = imu["orientation"] == "euler";
            assert_eq!(header.contains(&"Euler_X"), euler);
            assert_eq!(header.contains(&"Quat_W"), !euler);
            assert_eq!(header[header.len() - 3..], ["Gyr_X", "Gyr_Y", "Gyr_Z"]);
            // Counter steps: +1, 0 for a duplicate, more across dropped packets — exactly as truth says.
            let counters: Vec<i64> = csv["counters"]
                .as_array()
                .unwrap()
                .iter()
                .skip(usize::from(zero))
                .map(|c| c.as_i64().unwrap())
                .collect();
            let stf: Vec<i64> = csv["sample_time_fine"]
                .as_array()
                .unwrap()
                .iter()
                .skip(usize::from(zero))
                .map(|c| c.as_i64().unwrap())
                .collect();
            let (mut gaps, mut dups) = (0, 0);
            for w in counters.windows(2) {
                match (w[1] - w[0]).rem_euclid(65_536) {
                    1 => {}
                    0 => dups += 1,
                    _ => gaps += 1,
                }
            }
            assert_eq!(dups, imu["duplicated"].as_array().unwrap().len(), "{tag}");
            let interior_drops = imu["dropped"].as_array().unwrap().iter().filter(|d| {
                let first = d[0].as_i64().unwrap();
                first > imu["first_counter"].as_i64().unwrap()
                    && (first + d[1].as_i64().unwrap()) % 65_536 <= *counters.last().unwrap() + 1
            });
            assert!(gaps <= interior_drops.count(), "{tag}: {gaps} gaps");
            for (w, c) in stf.windows(2).zip(counters.windows(2)) {
                let steps = (c[1] - c[0]).rem_euclid(65_536);
                let dt = (w[1] - w[0]).rem_euclid(1 << 32);
                let expect = steps as f64 * 1e6 / 30.0;
                assert!(
                    (dt as f64 - expect).abs() < 2.0 + expect * 1e-4,
                    "{tag}: SampleTimeFine step {dt} for {steps} packets"
                );
            }
            // MCAP carries the same samples (no free acceleration in sensor_msgs/Imu).
            let topic = &read["mcap"]["topics"][format!("/imu/{tag}")];
            assert_eq!(topic["n"].as_u64().unwrap() as usize, packets, "{tag}");
            assert_eq!(topic["schema"], "sensor_msgs/msg/Imu");
            assert_eq!(topic["encoding"], "cdr");
            let first_csv = &csv["first"];
            let row = if zero {
                csv["rows_by_counter"]
                    .as_object()
                    .unwrap()
                    .values()
                    .next()
                    .unwrap()
                    .clone()
            } else {
                first_csv.clone()
            };
            let msg = if zero {
                let counter: i64 = row[0].as_str().unwrap().parse().unwrap();
                let idx = counters.iter().position(|c| *c == counter).unwrap();
                topic["first"][idx].clone()
            } else {
                topic["first"][0].clone()
            };
            let acc_col = header.iter().position(|h| *h == "Acc_X").unwrap();
            for k in 0..3 {
                let a: f64 = row[acc_col + k].as_str().unwrap().parse().unwrap();
                assert!(
                    (a - msg["acc"][k].as_f64().unwrap()).abs() < 1e-6,
                    "{tag}: Acc differs between CSV and MCAP"
                );
                let g: f64 = row[acc_col + 3 + k].as_str().unwrap().parse().unwrap();
                assert!(
                    (g.to_radians() - msg["gyr"][k].as_f64().unwrap()).abs() < 1e-6,
                    "{tag}: CSV gyro in deg/s, MCAP in rad/s"
                );
            }
            assert_eq!(msg["frame_id"], tag);
        }
        assert_eq!(
            read["mcap"]["message_count"].as_u64().unwrap() as usize,
            total_packets
        );

        // Video: H.264 320×240 at 25 fps with an AAC track, as long as the camera ran.
        let probe = ffprobe(&dir.join("video.mp4"));
        let streams = probe["streams"].as_array().unwrap();
        let video = streams.iter().find(|s| s["codec_type"] == "video").unwrap();
        let audio = streams.iter().find(|s| s["codec_type"] == "audio").unwrap();
        assert_eq!(
            (
                video["codec_name"].as_str(),
                video["width"].as_u64(),
                video["height"].as_u64()
            ),
            (Some("h264"), Some(320), Some(240))
        );
        assert_eq!(video["r_frame_rate"], "25/1");
        assert_eq!(audio["codec_name"], "aac");
        assert_eq!(audio["sample_rate"], "16000");
        let dur: f64 = video["duration"].as_str().unwrap().parse().unwrap();
        assert!(
            (dur - media_end(&t, "video")).abs() < 0.1,
            "video lasts {dur} s"
        );

        // The recorder: 16 kHz mono 16-bit, speech where the narrations are, claps as transients.
        let wav = &read["wav"];
        assert_eq!(
            (
                wav["rate"].as_u64(),
                wav["channels"].as_u64(),
                wav["width"].as_u64()
            ),
            (Some(16_000), Some(1), Some(2))
        );
        let (pcm, _) =
            narrated_simulate::audio::parse_wav(&fs_err::read(dir.join("audio.wav")).unwrap())
                .unwrap();
        assert!((pcm.len() as f64 / 16_000.0 - media_end(&t, "audio_recorder")).abs() < 0.01);
        let clock = &t["streams"]["audio_recorder"]["clock"];
        let to_media = |s: f64| {
            clock["offset_s"].as_f64().unwrap()
                + s * (1.0 + clock["drift_ppm"].as_f64().unwrap() * 1e-6)
        };
        let rms = |a: f64, b: f64| {
            let (i, j) = (
                (to_media(a) * 16_000.0) as usize,
                (to_media(b) * 16_000.0) as usize,
            );
            (pcm[i..j].iter().map(|v| v * v).sum::<f32>() / (j - i) as f32).sqrt()
        };
        let quiet = rms(0.5, 2.0);
        for n in t["narrations"].as_array().unwrap() {
            let (a, b) = (n["start"].as_f64().unwrap(), n["end"].as_f64().unwrap());
            assert!(b - a > 0.5, "narration {n} has a duration");
            assert!(
                rms(a, b) > 5.0 * quiet,
                "speech at {a}–{b} s ({}) vs quiet {quiet}",
                rms(a, b)
            );
            // Word by word: the words spell the text, each audible, in order, inside it.
            let words = n["words"].as_array().unwrap();
            let spelled: Vec<&str> = words.iter().map(|w| w["text"].as_str().unwrap()).collect();
            assert_eq!(spelled.join(" "), n["text"].as_str().unwrap());
            let mut last_end = a;
            for w in words {
                let (ws, we) = (w["start"].as_f64().unwrap(), w["end"].as_f64().unwrap());
                assert!(
                    ws >= last_end - 1e-9 && we > ws && we <= b + 1e-9,
                    "{w} in {n}"
                );
                assert!(rms(ws, we) > 5.0 * quiet, "word {w} is audible");
                last_end = we;
            }
        }
        for c in t["sync"]["claps"].as_array().unwrap() {
            let m = (to_media(c.as_f64().unwrap()) * 16_000.0) as usize;
            let peak = pcm[m.saturating_sub(160)..m + 320]
                .iter()
                .fold(0.0f32, |p, v| p.max(v.abs()));
            assert!(peak > 0.3, "clap transient at {c}: {peak}");
        }
        // Sensor map and session metadata parse with the project's own readers.
        let map = narrated_dataset::SensorMap::load(&dir.join("sensors.toml")).unwrap();
        assert_eq!(map.entries().len(), 15);
        let session: toml::Value =
            toml::from_str(&fs_err::read_to_string(dir.join("session.toml")).unwrap()).unwrap();
        assert_eq!(
            session["participant"].as_str(),
            t["participant"]["id"].as_str()
        );
        assert!(session["consent"]["withdrawn"].is_bool());
    }
}

fn digest(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for e in fs_err::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(dir).unwrap().display().to_string(),
                    fs_err::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

#[test]
fn same_seed_same_bytes_and_participants_differ() {
    let (a, b, c) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    for (dir, seed) in [(&a, "5"), (&b, "5"), (&c, "6")] {
        run_ok(&[
            "simulate",
            "--participants",
            "1",
            "--minutes",
            "0.5",
            "--seed",
            seed,
            "--format",
            "both",
            "--out",
            dir.path().to_str().unwrap(),
        ]);
    }
    let (da, db, dc) = (digest(a.path()), digest(b.path()), digest(c.path()));
    assert!(
        da.keys().any(|k| k.ends_with("video.mp4")) && da.keys().any(|k| k.ends_with("imu.mcap"))
    );
    assert_eq!(da, db, "same seed, same bytes");
    assert_ne!(da.get("P01_s1/truth.json"), dc.get("P01_s1/truth.json"));

    // 22 participants: distinct bodies and styles, every session complete.
    let many = tempfile::tempdir().unwrap();
    let printed = run_ok(&[
        "simulate",
        "--participants",
        "22",
        "--minutes",
        "0.3",
        "--positions",
        "wrist_r,thigh_l,head",
        "--no-video",
        "--no-audio",
        "--out",
        many.path().to_str().unwrap(),
    ]);
    assert_eq!(printed.lines().count(), 22);
    let heights: Vec<f64> = printed
        .lines()
        .map(|d| {
            truth(Path::new(d))["participant"]["height_m"]
                .as_f64()
                .unwrap()
        })
        .collect();
    let mut sorted = heights.clone();
    sorted.sort_by(f64::total_cmp);
    sorted.dedup();
    assert_eq!(sorted.len(), 22);
    assert!(
        sorted[21] - sorted[0] > 0.2,
        "heights span {:?}",
        (sorted[0], sorted[21])
    );
    // Existing sessions are never overwritten.
    let out = common::run(&[
        "simulate",
        "--participants",
        "1",
        "--minutes",
        "0.3",
        "--out",
        many.path().to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("already exists"));
}
