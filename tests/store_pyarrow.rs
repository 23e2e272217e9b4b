//! The session store's Arrow files, read back by pyarrow: same values, units and versions.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use narrated_dataset::{
    AnnotatedInterval, BodyPosition, ChannelGroup, Duration, ImuTable, Interval, Narration,
    ParticipantId, PositionChannels, Provenance, ReviewState, Sensor, SessionDir, SessionId,
    SessionMeta, WeakLabel,
};
use serde_json::{Value, json};

#[test]
#[allow(clippy::too_many_lines)] // one fixture, then the checks of every table
fn pyarrow_reads_what_the_store_writes() {
    let store = tempfile::tempdir().unwrap();
    let sensors = vec![
        Sensor {
            device_tag: "D1".into(),
            mac: None,
            position: BodyPosition::Chest,
            channels: vec![ChannelGroup::Acc, ChannelGroup::Quat],
        },
        Sensor {
            device_tag: "D2".into(),
            mac: None,
            position: BodyPosition::ShinLeft,
            channels: vec![ChannelGroup::Gyr],
        },
    ];
    let meta = SessionMeta {
        provenance: Provenance {
            tool: "test".into(),
            ..Provenance::default()
        },
        ..SessionMeta::new(
            SessionId::new("P02_s1").unwrap(),
            ParticipantId::new("P02").unwrap(),
            30.0,
            Duration::from_ms(100),
            sensors.clone(),
        )
    };
    let dir = SessionDir::create(store.path(), meta).unwrap();
    let chest = PositionChannels {
        sensor: sensors[0].clone(),
        columns: (0..7).map(|c| vec![c as f32, 0.5, f32::NAN]).collect(),
        valid: vec![true, true, false],
    };
    let shin = PositionChannels {
        sensor: sensors[1].clone(),
        columns: (0..3).map(|c| vec![-(c as f32), 1.25, 2.0]).collect(),
        valid: vec![true, true, true],
    };
    dir.write_imu(&ImuTable {
        sample_rate_hz: 30.0,
        t_ns: vec![0, 33_333_333, 66_666_667],
        positions: vec![chest, shin],
    })
    .unwrap();
    dir.write_intervals(
        &[AnnotatedInterval {
            id: 3,
            interval: Interval::from_secs(0.0, 0.05),
            narrations: vec![
                Narration::expert("sipping tea", "ann"),
                Narration::expert("drinking from a mug", "ann"),
            ],
            root: Some("drink".into()),
            class_key: Some("drink".into()),
            class_override: false,
            review: ReviewState::None,
            note: None,
        }],
        Some("1.0.0"),
    )
    .unwrap();
    dir.write_weak_labels(&[WeakLabel {
        source: "imu.posture".into(),
        interval: Interval::from_secs(0.0, 0.1),
        label: "standing".into(),
        class_key: None,
        confidence: 0.5,
    }])
    .unwrap();

    let read: Value = serde_json::from_str(&common::python(
        "read_store.py",
        &[dir.path().to_str().unwrap()],
        "",
    ))
    .unwrap();
    let imu = &read["imu.arrow"];
    assert_eq!(imu["metadata"]["narrated.table"], "imu");
    assert_eq!(imu["metadata"]["narrated.schema_version"], "1");
    assert_eq!(imu["metadata"]["narrated.sample_rate_hz"], "30");
    assert_eq!(imu["rows"], 3);
    let names: Vec<&str> = imu["fields"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "t_ns",
            "chest.acc_x",
            "chest.acc_y",
            "chest.acc_z",
            "chest.quat_w",
            "chest.quat_x",
            "chest.quat_y",
            "chest.quat_z",
            "chest.valid",
            "shin_l.gyr_x",
            "shin_l.gyr_y",
            "shin_l.gyr_z",
            "shin_l.valid"
        ]
    );
    let field = |name: &str| {
        imu["fields"]
            .as_array()
            .unwrap()
            .iter()
            .find(|f| f["name"] == name)
            .unwrap()
            .clone()
    };
    assert_eq!(
        field("chest.acc_x")["metadata"],
        json!({"unit": "m/s^2", "frame": "sensor"})
    );
    assert_eq!(field("shin_l.gyr_z")["metadata"]["unit"], "rad/s");
    assert_eq!(field("t_ns")["metadata"]["unit"], "ns");
    assert_eq!(field("chest.acc_x")["type"], "float");
    assert_eq!(imu["columns"]["t_ns"], json!([0, 33_333_333, 66_666_667]));
    assert_eq!(
        imu["columns"]["chest.quat_w"],
        json!([3.0, 0.5, null]),
        "masked samples are nulls"
    );
    assert_eq!(imu["columns"]["chest.valid"], json!([true, true, false]));
    assert_eq!(imu["columns"]["shin_l.gyr_y"], json!([-1.0, 1.25, 2.0]));

    let iv = &read["annotations/intervals.arrow"];
    assert_eq!(iv["metadata"]["narrated.taxonomy_version"], "1.0.0");
    assert_eq!(
        iv["columns"]["narrations"][0],
        json!([
            {"text": "sipping tea", "source": "expert", "author": "ann", "confidence": null},
            {"text": "drinking from a mug", "source": "expert", "author": "ann", "confidence": null}
        ])
    );
    assert_eq!(iv["columns"]["end_ns"], json!([50_000_000]));
    assert_eq!(
        read["weak_labels.arrow"]["columns"]["class_key"],
        json!([null])
    );
    assert!(read.get("transcript.arrow").is_none());
}
