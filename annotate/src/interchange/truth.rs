//! The simulator's `truth.json` as annotations: every scripted event becomes an interval
//! with its paraphrases as narrations and its action root as class — a stand-in for an
//! expert's work, so the release, split and evaluation paths run on simulated data.
//!
//! Truth times are on the simulator's world clock; a session's clock is its reference
//! sensor's (ingest's choice). Each IMU stream's truth clock (`device = offset + t·(1 +
//! drift)`) composed with its fitted sync model (`session = offset + rate·device`, from
//! the store's `sync.json`) maps world time onto the session clock; the map of the first
//! synchronized stream is used (all agree to the sync error, milliseconds).

use narrated_dataset::{AnnotatedInterval, Interval, Narration, ReviewState};
use serde_json::Value;

/// Affine world → session map.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Affine {
    offset: f64,
    rate: f64,
}

fn clock_map(truth: &Value, sync: &Value) -> Result<Affine, String> {
    let streams = truth["streams"]["imu"]
        .as_array()
        .ok_or("truth: no `streams.imu` array")?;
    for s in sync.as_array().ok_or("sync.json: not an array")? {
        let (Some(device), Some(model)) = (
            s["sync"]["device"].as_str(),
            s["sync"]["fit"]["model"].as_object(),
        ) else {
            continue;
        };
        let Some(spec) = streams.iter().find(|x| x["tag"] == device) else {
            continue;
        };
        let num = |v: &Value, what: &str| {
            v.as_f64()
                .ok_or_else(|| format!("{device}: `{what}` is not a number"))
        };
        let (o, dr) = (
            num(&spec["clock"]["offset_s"], "clock.offset_s")?,
            num(&spec["clock"]["drift_ppm"], "clock.drift_ppm")? * 1e-6,
        );
        let (mo, mr) = (
            num(&model["offset_s"], "fit.model.offset_s")?,
            num(&model["rate"], "fit.model.rate")?,
        );
        return Ok(Affine {
            offset: mo + mr * o,
            rate: mr * (1.0 + dr),
        });
    }
    Err("no synchronized stream of sync.json is in the truth".into())
}

/// Reads the events of a `narrated.truth/1` file onto the clock given by `sync` (the
/// store's `sync.json`), attributing the narrations to `author`.
///
/// # Errors
/// A message naming the field when the files are not what the simulator writes.
pub fn read(truth: &str, sync: &str, author: &str) -> Result<Vec<AnnotatedInterval>, String> {
    let truth: Value = serde_json::from_str(truth).map_err(|e| format!("truth: {e}"))?;
    let sync: Value = serde_json::from_str(sync).map_err(|e| format!("sync.json: {e}"))?;
    if truth["format"] != "narrated.truth/1" {
        return Err(format!(
            "truth: format {} is not narrated.truth/1",
            truth["format"]
        ));
    }
    let map = clock_map(&truth, &sync)?;
    let events = truth["events"]
        .as_array()
        .ok_or("truth: no `events` array")?;
    let mut out = Vec::with_capacity(events.len());
    for (i, e) in events.iter().enumerate() {
        let field = |k: &str| {
            e[k].as_f64()
                .ok_or_else(|| format!("truth: events[{i}].{k} is not a number"))
        };
        let (start, end) = (field("start")?, field("end")?);
        let root = e["root"]
            .as_str()
            .ok_or_else(|| format!("truth: events[{i}].root is not a string"))?;
        let narrations: Vec<Narration> = e["paraphrases"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(Value::as_str)
            .map(|p| Narration::expert(p, author))
            .collect();
        out.push(AnnotatedInterval {
            id: i as u64 + 1,
            interval: Interval::from_secs(
                map.offset + map.rate * start,
                map.offset + map.rate * end,
            ),
            narrations,
            root: Some(root.to_owned()),
            class_key: Some(root.to_owned()),
            class_override: false,
            review: ReviewState::None,
            note: None,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_map_through_the_stream_clocks() {
        let truth = r#"{"format": "narrated.truth/1",
            "streams": {"imu": [{"tag": "A", "clock": {"offset_s": 100.0, "drift_ppm": 50.0}}]},
            "events": [{"start": 10.0, "end": 12.0, "root": "walk",
                        "paraphrases": ["walking", "strolling"]}]}"#;
        let sync = r#"[{"position": "pelvis", "sync": {"device": "A",
            "fit": {"model": {"offset_s": -100.0, "rate": 1.0}}}}]"#;
        let rows = read(truth, sync, "sim").unwrap();
        assert_eq!(rows.len(), 1);
        let r = &rows[0];
        // session = -100 + (100 + t·1.00005)
        assert!((r.interval.start.as_secs_f64() - 10.0005).abs() < 1e-6);
        assert!((r.interval.end.as_secs_f64() - 12.0006).abs() < 1e-6);
        assert_eq!(r.class_key.as_deref(), Some("walk"));
        assert_eq!(r.narrations.len(), 2);
        assert_eq!(r.narrations[1].text, "strolling");
    }

    #[test]
    fn foreign_files_are_refused_by_field() {
        let err = read(r#"{"format": "x"}"#, "[]", "a").unwrap_err();
        assert!(err.contains("narrated.truth/1"), "{err}");
        let truth = r#"{"format": "narrated.truth/1", "streams": {"imu": []}, "events": []}"#;
        let err = read(truth, "[]", "a").unwrap_err();
        assert!(err.contains("no synchronized stream"), "{err}");
    }
}
