use super::*;
use crate::{
    BodyPosition, ChannelGroup, Duration, Interval, Narration, NarrationSource, ParticipantId,
    PositionChannels, Prediction, Predictions, Provenance, ReviewState, Sensor, SessionId,
    Timestamp, TranscriptKind,
};

fn meta() -> SessionMeta {
    let sensors = vec![
        Sensor {
            device_tag: "WATCH".into(),
            mac: None,
            position: BodyPosition::Head,
            channels: vec![ChannelGroup::Acc],
        },
        Sensor {
            device_tag: "DOT-R".into(),
            mac: Some("D4:22:CD:00:00:01".into()),
            position: BodyPosition::WristRight,
            channels: vec![ChannelGroup::Acc, ChannelGroup::FreeAcc, ChannelGroup::Gyr],
        },
    ];
    SessionMeta {
        date: Some("2026-12-13".into()),
        provenance: Provenance {
            tool: "test".into(),
            command: "unit test".into(),
            sources: vec![],
        },
        ..SessionMeta::new(
            SessionId::new("P01_s1").unwrap(),
            ParticipantId::new("P01").unwrap(),
            30.0,
            Duration::from_secs_f64(0.2),
            sensors,
        )
    }
}

fn imu(meta: &SessionMeta) -> ImuTable {
    let n = 6;
    let t_ns: Vec<i64> = (0..n).map(|i| i * 33_333_333).collect();
    let positions = meta
        .sensors
        .iter()
        .map(|s| {
            let width: usize = s.channels.iter().map(|g| g.axes().len()).sum();
            let valid: Vec<bool> = (0..n).map(|i| i != 3).collect();
            let columns = (0..width)
                .map(|c| {
                    (0..n)
                        .map(|i| {
                            if valid[i as usize] {
                                (c as f32) + i as f32 * 0.5
                            } else {
                                f32::NAN
                            }
                        })
                        .collect()
                })
                .collect();
            PositionChannels {
                sensor: s.clone(),
                columns,
                valid,
            }
        })
        .collect();
    ImuTable {
        sample_rate_hz: 30.0,
        t_ns,
        positions,
    }
}

fn intervals() -> Vec<AnnotatedInterval> {
    vec![
        AnnotatedInterval {
            id: 1,
            interval: Interval::from_secs(0.0, 0.1),
            narrations: vec![
                Narration::expert("picking up a cup from the table", "ann"),
                Narration {
                    text: "grabbing the mug ☕".into(),
                    source: NarrationSource::Weak,
                    author: None,
                    confidence: Some(0.25),
                },
            ],
            root: Some("pick".into()),
            class_key: Some("pick".into()),
            class_override: false,
            review: ReviewState::Reviewed,
            note: Some("clear".into()),
        },
        AnnotatedInterval {
            id: 7,
            interval: Interval::from_secs(0.1, 0.1),
            narrations: vec![],
            root: None,
            class_key: None,
            class_override: true,
            review: ReviewState::Flagged,
            note: None,
        },
    ]
}

fn same_with_nan(a: &ImuTable, b: &ImuTable) -> bool {
    a.t_ns == b.t_ns
        && a.positions.len() == b.positions.len()
        && a.positions.iter().zip(&b.positions).all(|(p, q)| {
            p.sensor == q.sensor
                && p.valid == q.valid
                && p.columns.iter().zip(&q.columns).all(|(x, y)| {
                    x.iter()
                        .zip(y)
                        .all(|(u, v)| u.to_bits() == v.to_bits() || (u.is_nan() && v.is_nan()))
                })
        })
}

#[test]
fn every_table_round_trips() {
    let store = tempfile::tempdir().unwrap();
    let dir = SessionDir::create(store.path(), meta()).unwrap();
    let imu_in = imu(dir.meta());
    dir.write_imu(&imu_in).unwrap();
    dir.write_intervals(&intervals(), Some("1.0.0")).unwrap();
    let transcript = vec![
        TranscriptEntry {
            kind: TranscriptKind::Segment,
            segment: 0,
            interval: Interval::from_secs(0.0, 1.5),
            text: "now I'm getting a glass of water".into(),
            confidence: 0.9,
            no_speech_prob: Some(0.01),
        },
        TranscriptEntry {
            kind: TranscriptKind::Word,
            segment: 0,
            interval: Interval::from_secs(0.0, 0.2),
            text: "now".into(),
            confidence: 0.8,
            no_speech_prob: None,
        },
    ];
    dir.write_transcript(&transcript).unwrap();
    let weak = vec![WeakLabel {
        source: "imu.posture".into(),
        interval: Interval::from_secs(0.0, 0.2),
        label: "standing".into(),
        class_key: Some("stand".into()),
        confidence: 0.7,
    }];
    dir.write_weak_labels(&weak).unwrap();

    let reopened = SessionDir::open(dir.path()).unwrap();
    assert_eq!(reopened.meta(), dir.meta());
    let imu_out = reopened.read_imu().unwrap();
    assert!(same_with_nan(&imu_in, &imu_out));
    assert!(
        imu_out
            .at(BodyPosition::Head)
            .unwrap()
            .channel(ChannelGroup::Gyr, 0)
            .is_none()
    );
    assert_eq!(
        imu_out
            .at(BodyPosition::WristRight)
            .unwrap()
            .channel(ChannelGroup::Gyr, 2)
            .unwrap()[1],
        8.5
    );
    assert_eq!(reopened.read_intervals().unwrap(), intervals());
    assert_eq!(reopened.read_transcript().unwrap(), transcript);
    assert_eq!(reopened.read_weak_labels().unwrap(), weak);
    let names: Vec<_> = fs_err::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert!(
        names
            .iter()
            .all(|n| !n.to_ascii_lowercase().ends_with(".tmp")),
        "{names:?}"
    );
}

#[test]
fn truncated_and_corrupted_files_are_named() {
    let store = tempfile::tempdir().unwrap();
    let dir = SessionDir::create(store.path(), meta()).unwrap();
    dir.write_imu(&imu(dir.meta())).unwrap();
    let imu_path = dir.table_path(TableKind::Imu);
    let bytes = fs_err::read(&imu_path).unwrap();

    fs_err::write(&imu_path, &bytes[..bytes.len() / 2]).unwrap();
    let err = SessionDir::open(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("imu.arrow") && err.contains("unreadable"),
        "{err}"
    );

    let mut flipped = bytes.clone();
    flipped[0] ^= 0xff; // the magic
    fs_err::write(&imu_path, &flipped).unwrap();
    let err = SessionDir::open(dir.path()).unwrap_err().to_string();
    assert!(err.contains("imu.arrow"), "{err}");

    fs_err::write(&imu_path, &bytes).unwrap();
    let meta_path = dir.path().join(SESSION_FILE);
    let text = fs_err::read_to_string(&meta_path).unwrap();
    fs_err::write(&meta_path, &text[..text.len() / 2]).unwrap();
    let err = SessionDir::open(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("session.json") && err.contains("line"),
        "{err}"
    );
}

#[test]
fn newer_versions_and_foreign_schemas_are_refused() {
    let store = tempfile::tempdir().unwrap();
    let dir = SessionDir::create(store.path(), meta()).unwrap();
    let meta_path = dir.path().join(SESSION_FILE);
    let text = fs_err::read_to_string(&meta_path).unwrap();
    let current = format!("\"format_version\": {}", crate::FORMAT_VERSION);
    assert!(text.contains(&current));
    let newer = text
        .replace(&current, "\"format_version\": 99")
        .replace("\"date\"", "\"future_field\": 1, \"date\"");
    fs_err::write(&meta_path, newer).unwrap();
    let err = SessionDir::open(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("format version 99") && err.contains("upgrade"),
        "{err}"
    );
    fs_err::write(&meta_path, &text).unwrap();
    // A version-1 store (before `consent` existed) still opens.
    fs_err::write(&meta_path, text.replace(&current, "\"format_version\": 1")).unwrap();
    assert_eq!(SessionDir::open(dir.path()).unwrap().meta().consent, None);
    fs_err::write(&meta_path, &text).unwrap();

    // An IMU table from a session with other sensors does not match this session.json.
    let mut other = meta();
    other.sensors.pop();
    other.session_id = SessionId::new("other").unwrap();
    let other_dir = SessionDir::create(store.path(), other).unwrap();
    other_dir.write_imu(&imu(other_dir.meta())).unwrap();
    fs_err::copy(
        other_dir.table_path(TableKind::Imu),
        dir.table_path(TableKind::Imu),
    )
    .unwrap();
    let err = SessionDir::open(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("imu.arrow") && err.contains("schema mismatch"),
        "{err}"
    );

    let err = SessionDir::open(store.path()).unwrap_err().to_string();
    assert!(err.contains("not a session directory"), "{err}");
    let err = SessionDir::create(store.path(), meta())
        .unwrap_err()
        .to_string();
    assert!(err.contains("already exists"), "{err}");
}

#[test]
fn session_meta_rejects_duplicate_positions() {
    let mut m = meta();
    m.sensors[0].position = BodyPosition::WristRight;
    let err = m
        .validate(Path::new("session.json"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("sensors[1].position") && err.contains("wrist_r"),
        "{err}"
    );
    m.sensors[1].position = BodyPosition::Head;
    let err = m
        .validate(Path::new("session.json"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("canonical position order"), "{err}");
    let _ = Timestamp::ZERO;
}

#[test]
fn predictions_round_trip_with_their_model_and_threshold() {
    let store = tempfile::tempdir().unwrap();
    let dir = SessionDir::create(store.path(), meta()).unwrap();
    assert_eq!(dir.read_predictions().unwrap(), None);
    let row = |start: f64, end: f64, caption: Option<&str>| Prediction {
        interval: Interval::from_secs(start, end),
        score: 0.812_345_678_9,
        identity: vec![0.6, -0.8],
        window: 3,
        fragments: 2,
        caption: caption.map(str::to_owned),
        class_key: caption.map(|_| "drink".to_owned()),
    };
    let mut predictions = Predictions {
        model: "runs/seg".into(),
        threshold: 0.237,
        rows: vec![
            row(1.0, 4.5, None),
            row(2.0, 30.0, Some("drinks from a glass")),
        ],
    };
    predictions.rows[1].identity = vec![0.0, 1.0, 0.0];
    dir.write_predictions(&predictions).unwrap();
    let reopened = SessionDir::open(dir.path()).unwrap();
    assert_eq!(
        reopened.read_predictions().unwrap(),
        Some(predictions.clone())
    );

    // Rows out of order are refused by column and row, and the old table stays.
    predictions.rows.reverse();
    let err = dir.write_predictions(&predictions).unwrap_err().to_string();
    assert!(
        err.contains("predictions.arrow") && err.contains("start_ns[1]"),
        "{err}"
    );
    assert_eq!(reopened.read_predictions().unwrap().unwrap().rows.len(), 2);
}
