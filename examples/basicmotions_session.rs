//! Builds a session directory from a `BasicMotions` `.ts` file: the cases played one after
//! another as one 10 Hz wrist recording, each case an expert-style annotated interval
//! whose class comes from the taxonomy mapping of its narration.
//!
//! ```text
//! cargo run --example basicmotions_session -- examples/data/basicmotions-excerpt.ts out/demo/store
//! ```

use narrated_dataset::{
    AnnotatedInterval, BodyPosition, ChannelGroup, Duration, FORMAT_VERSION, ImuTable, Interval,
    Narration, ParticipantId, PositionChannels, Provenance, ReviewState, Sensor, SessionDir,
    SessionId, SessionMeta, Taxonomy, Timestamp,
};
use std::path::PathBuf;

/// How an annotator would narrate each `BasicMotions` class.
fn narration(label: &str) -> &'static str {
    match label {
        "Standing" => "standing still",
        "Walking" => "walking around the room",
        "Running" => "running on the spot",
        "Badminton" => "playing badminton",
        _ => "doing something else",
    }
}

#[allow(clippy::too_many_lines)] // a linear script: parse, assemble, write
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [input, store] = args.as_slice() else {
        return Err("usage: basicmotions_session INPUT.ts STORE_DIR".into());
    };
    let text = fs_err::read_to_string(input)?;
    let mut cases: Vec<(String, Vec<Vec<f32>>)> = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        if line.starts_with(['@', '#']) || line.trim().is_empty() {
            continue;
        }
        let mut parts: Vec<&str> = line.split(':').collect();
        let label = parts.pop().ok_or("empty line")?.trim().to_owned();
        let dims = parts
            .iter()
            .map(|d| {
                d.split(',')
                    .map(str::parse::<f32>)
                    .collect::<Result<Vec<f32>, _>>()
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| format!("{input}:{}: {e}", line_no + 1))?;
        if dims.len() != 6 || dims.iter().any(|d| d.len() != dims[0].len()) {
            return Err(format!(
                "{input}:{}: expected 6 equal-length dimensions",
                line_no + 1
            )
            .into());
        }
        cases.push((label, dims));
    }

    let rate_hz = 10.0;
    let step_ns = 100_000_000;
    let sensor = Sensor {
        device_tag: "basicmotions-watch".into(),
        mac: None,
        position: BodyPosition::WristRight,
        channels: vec![ChannelGroup::FreeAcc, ChannelGroup::Gyr],
    };
    let mut columns = vec![Vec::new(); 6];
    let mut intervals = Vec::new();
    let taxonomy = Taxonomy::default_v1();
    let mut t = 0i64;
    for (i, (label, dims)) in cases.iter().enumerate() {
        let start = t;
        for (c, d) in dims.iter().enumerate() {
            columns[c].extend_from_slice(d);
        }
        t += dims[0].len() as i64 * step_ns;
        let text = narration(label);
        let mapping = taxonomy.map_narration(text);
        intervals.push(AnnotatedInterval {
            id: i as u64 + 1,
            interval: Interval::new(Timestamp::from_ns(start), Timestamp::from_ns(t)),
            narrations: vec![Narration::expert(text, "basicmotions-label")],
            root: mapping.root,
            class_key: taxonomy.class(mapping.class_id).map(|c| c.key.clone()),
            class_override: false,
            review: if mapping.needs_review {
                ReviewState::Flagged
            } else {
                ReviewState::None
            },
            note: Some(format!("BasicMotions class {label}")),
        });
    }
    let n = columns[0].len();
    let meta = SessionMeta {
        format_version: FORMAT_VERSION,
        session_id: SessionId::new("basicmotions_demo")?,
        participant: ParticipantId::new("BM01")?,
        date: None,
        sample_rate_hz: rate_hz,
        duration_ns: Duration::from_ns(t),
        sensors: vec![sensor.clone()],
        provenance: Provenance {
            tool: format!(
                "narrated {} (examples/basicmotions_session.rs)",
                env!("CARGO_PKG_VERSION")
            ),
            command: format!("basicmotions_session {input} {store}"),
            sources: vec![format!(
                "{input}: UEA BasicMotions; accelerometer gravity-removed m/s^2 in the watch frame (stored as free_acc), gyroscope rad/s"
            )],
        },
        consent: None,
    };
    let store = PathBuf::from(store);
    let existing = store.join(meta.session_id.as_str());
    if existing.exists() {
        fs_err::remove_dir_all(&existing)?;
    }
    let dir = SessionDir::create(&store, meta)?;
    let imu = ImuTable {
        sample_rate_hz: rate_hz,
        t_ns: (0..n as i64).map(|i| i * step_ns).collect(),
        positions: vec![PositionChannels {
            sensor,
            columns,
            valid: vec![true; n],
        }],
    };
    dir.write_imu(&imu)?;
    dir.write_intervals(&intervals, Some(taxonomy.version()))?;
    println!("{}", dir.path().display());
    Ok(())
}
