//! `narrated ingest` on a public dataset's most common CSV layout, read as it is: one file
//! holding three body-worn sensors side by side, an ISO-like datetime column rounded to
//! the millisecond, values in milli-g, a per-sample label column. The three streams share
//! the file's clock (no cross-correlation between them), the rate is the recording's
//! 64 Hz (not the 62.5 Hz the median millisecond step says), and the label runs are the
//! session's expert intervals.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::{run, run_ok};
use narrated_dataset::SessionDir;
use serde_json::Value;
use std::fmt::Write as _;
use std::path::Path;

const RATE: f64 = 64.0;
const SECONDS: u32 = 90;

/// The raw session folder: `recording.csv`, its mapping, the sensor map.
fn write_session(dir: &Path) {
    fs_err::create_dir_all(dir.join("imu")).unwrap();
    let mut csv = String::from(
        "timestamp,wrist_x,wrist_y,wrist_z,hip_x,hip_y,hip_z,ankle_x,ankle_y,ankle_z,activity\n",
    );
    let n = (f64::from(SECONDS) * RATE) as u32;
    for k in 0..n {
        let t = f64::from(k) / RATE;
        let ms = (t * 1000.0).round() as u64 + 280_015;
        let stamp = format!(
            "1970-01-01 00:{:02}:{:02}.{:03}",
            ms / 60_000,
            ms / 1000 % 60,
            ms % 1000
        );
        // Walking for the first 40 s (a 2 Hz gait felt at every sensor), then standing.
        let walking = t < 40.0;
        let gait = if walking {
            (t * 2.0 * std::f64::consts::TAU).sin()
        } else {
            0.0
        };
        let activity = if t < 2.0 {
            ""
        } else if walking {
            "walk"
        } else {
            "stand"
        };
        let _ = write!(csv, "{stamp}");
        for (i, amp) in [400.0, 150.0, 700.0].iter().enumerate() {
            let wobble = (t * (0.7 + i as f64 * 0.3)).sin() * 20.0;
            let _ = write!(
                csv,
                ",{:.1},{:.1},{:.1}",
                amp * gait + wobble,
                0.5 * amp * gait,
                1000.0 + amp * gait.abs()
            );
        }
        let _ = writeln!(csv, ",{activity}");
    }
    fs_err::write(dir.join("imu/recording.csv"), csv).unwrap();
    let mut mapping = String::from("time_column = \"timestamp\"\ntime_unit = \"iso8601\"\n");
    for tag in ["wrist", "hip", "ankle"] {
        let _ = write!(
            mapping,
            "[devices.{tag}.channels.acc]\ncolumns = [\"{tag}_x\", \"{tag}_y\", \"{tag}_z\"]\nunit = \"mg\"\n"
        );
    }
    mapping.push_str(
        "[labels]\ncolumn = \"activity\"\n[labels.names]\nwalk = \"walking\"\nstand = \"standing\"\n",
    );
    fs_err::write(dir.join("imu_format.toml"), mapping).unwrap();
    fs_err::write(
        dir.join("sensors.toml"),
        "[[sensor]]\ntag = \"wrist\"\nposition = \"wrist_r\"\n\
         [[sensor]]\ntag = \"hip\"\nposition = \"pelvis\"\n\
         [[sensor]]\ntag = \"ankle\"\nposition = \"shin_r\"\n",
    )
    .unwrap();
}

#[test]
fn three_sensors_in_one_file_with_datetimes_milli_g_and_labels() {
    let tmp = tempfile::tempdir().unwrap();
    let raw = tmp.path().join("public_s1");
    write_session(&raw);
    let store = tmp.path().join("store");
    run_ok(&[
        "ingest",
        raw.to_str().unwrap(),
        "--out",
        store.to_str().unwrap(),
    ]);
    let session = store.join("public_s1");
    let report: Value =
        serde_json::from_str(&fs_err::read_to_string(session.join("report/quality.json")).unwrap())
            .unwrap();
    let streams = report["streams"].as_array().unwrap();
    assert_eq!(streams.len(), 3);
    for s in streams {
        let method = s["sync_method"].as_str().unwrap();
        let expected = if s["device"] == "hip" {
            "reference"
        } else {
            "shared clock"
        };
        assert_eq!(method, expected, "{s}");
        assert!(
            (s["measured_rate_hz"].as_f64().unwrap() - RATE).abs() < 0.05,
            "{s}"
        );
        // Session time 0 is the first sample, 00:04:40.015 on the file's clock.
        assert!(
            (s["offset_s"].as_f64().unwrap() + 280.015).abs() < 1e-9,
            "{s}"
        );
        assert_eq!(s["drift_ppm"].as_f64().unwrap(), 0.0, "{s}");
        assert_eq!(s["gaps"], 0);
    }
    let dir = SessionDir::open(&session).unwrap();
    assert_eq!(dir.meta().sensors.len(), 3);
    let intervals = dir.read_intervals().unwrap();
    let spans: Vec<(f64, f64, &str)> = intervals
        .iter()
        .map(|iv| {
            (
                iv.interval.start.as_secs_f64(),
                iv.interval.end.as_secs_f64(),
                iv.class_key.as_deref().unwrap(),
            )
        })
        .collect();
    assert_eq!(spans.len(), 2, "{spans:?}");
    // Session time 0 is the first sample; the runs start at the samples of 2 s and 40 s
    // (their millisecond timestamps), the last one ends with the recording.
    assert!(
        (spans[0].0 - 2.0).abs() < 1e-3 && (spans[0].1 - 40.0).abs() < 1e-3,
        "{spans:?}"
    );
    assert_eq!((spans[0].2, spans[1].2), ("walk", "stand"));
    assert!((spans[1].1 - report["duration_s"].as_f64().unwrap()).abs() < 1e-6);

    // A mapping that names a column the file lacks fails at the header, by name.
    let bad = tmp.path().join("bad_s1");
    write_session(&bad);
    let mapping = fs_err::read_to_string(bad.join("imu_format.toml")).unwrap();
    fs_err::write(
        bad.join("imu_format.toml"),
        mapping.replace("\"ankle_z\"", "\"ankle_q\""),
    )
    .unwrap();
    let o = run(&[
        "ingest",
        bad.to_str().unwrap(),
        "--out",
        store.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("recording.csv:1") && err.contains("`ankle_q`"),
        "{err}"
    );
}
