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

/// The truth document and its world → session map.
fn parse(truth: &str, sync: &str) -> Result<(Value, Affine), String> {
    let truth: Value = serde_json::from_str(truth).map_err(|e| format!("truth: {e}"))?;
    let sync: Value = serde_json::from_str(sync).map_err(|e| format!("sync.json: {e}"))?;
    if truth["format"] != "narrated.truth/1" {
        return Err(format!(
            "truth: format {} is not narrated.truth/1",
            truth["format"]
        ));
    }
    let map = clock_map(&truth, &sync)?;
    Ok((truth, map))
}

/// One scripted event on the session clock.
#[derive(Clone, Debug, PartialEq)]
pub struct TruthEvent {
    /// Span on the session clock.
    pub interval: Interval,
    /// The simulator's activity (`walk`, `sitdown`, `type`, ...).
    pub activity: String,
    /// Its action root (a class key).
    pub root: String,
    /// Performed on top of another event (e.g. gesturing while walking)?
    pub overlay: bool,
    /// The expert-style paraphrases.
    pub paraphrases: Vec<String>,
}

/// The events of a `narrated.truth/1` file on the clock given by `sync` (the store's
/// `sync.json`).
///
/// # Errors
/// A message naming the field when the files are not what the simulator writes.
pub fn events(truth: &str, sync: &str) -> Result<Vec<TruthEvent>, String> {
    let (truth, map) = parse(truth, sync)?;
    let events = truth["events"]
        .as_array()
        .ok_or("truth: no `events` array")?;
    let mut out = Vec::with_capacity(events.len());
    for (i, e) in events.iter().enumerate() {
        let num = |k: &str| {
            e[k].as_f64()
                .ok_or_else(|| format!("truth: events[{i}].{k} is not a number"))
        };
        let text = |k: &str| {
            e[k].as_str()
                .map(str::to_owned)
                .ok_or_else(|| format!("truth: events[{i}].{k} is not a string"))
        };
        let (start, end) = (num("start")?, num("end")?);
        out.push(TruthEvent {
            interval: Interval::from_secs(
                map.offset + map.rate * start,
                map.offset + map.rate * end,
            ),
            activity: text("activity")?,
            root: text("root")?,
            overlay: e["overlay"].as_bool().unwrap_or(false),
            paraphrases: e["paraphrases"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(Value::as_str)
                .map(str::to_owned)
                .collect(),
        });
    }
    Ok(out)
}

/// The words the simulated participant spoke, `(onset, word)` on the session clock, in
/// time order (the reference for transcription quality).
///
/// # Errors
/// As [`events`]; also when a narration lacks its `words`.
pub fn spoken_words(truth: &str, sync: &str) -> Result<Vec<(f64, String)>, String> {
    let (truth, map) = parse(truth, sync)?;
    let mut out = Vec::new();
    for (i, n) in truth["narrations"]
        .as_array()
        .ok_or("truth: no `narrations` array")?
        .iter()
        .enumerate()
    {
        let words = n["words"]
            .as_array()
            .ok_or_else(|| format!("truth: narrations[{i}].words is missing"))?;
        for (j, w) in words.iter().enumerate() {
            let (Some(start), Some(text)) = (w["start"].as_f64(), w["text"].as_str()) else {
                return Err(format!(
                    "truth: narrations[{i}].words[{j}] needs `start` and `text`"
                ));
            };
            out.push((map.offset + map.rate * start, text.to_owned()));
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(out)
}

/// Reads the events of a `narrated.truth/1` file as intervals, attributing the narrations
/// to `author`; the simulated activity is kept in the interval's note.
///
/// # Errors
/// As [`events`].
pub fn read(truth: &str, sync: &str, author: &str) -> Result<Vec<AnnotatedInterval>, String> {
    Ok(events(truth, sync)?
        .into_iter()
        .enumerate()
        .map(|(i, e)| AnnotatedInterval {
            id: i as u64 + 1,
            interval: e.interval,
            narrations: e
                .paraphrases
                .iter()
                .map(|p| Narration::expert(p.as_str(), author))
                .collect(),
            root: Some(e.root.clone()),
            class_key: Some(e.root),
            class_override: false,
            review: ReviewState::None,
            note: Some(format!(
                "simulated activity `{}`{}",
                e.activity,
                if e.overlay { " (overlay)" } else { "" }
            )),
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_map_through_the_stream_clocks() {
        let truth = r#"{"format": "narrated.truth/1",
            "streams": {"imu": [{"tag": "A", "clock": {"offset_s": 100.0, "drift_ppm": 50.0}}]},
            "events": [{"start": 10.0, "end": 12.0, "root": "walk", "activity": "walk",
                        "paraphrases": ["walking", "strolling"]}]}"#;
        let sync = r#"[{"position": "pelvis", "sync": {"device": "A",
            "fit": {"model": {"offset_s": -100.0, "rate": 1.0}}}}]"#;
        let rows = read(truth, sync, "sim").unwrap();
        assert_eq!(rows.len(), 1);
        let spoken = r#"{"format": "narrated.truth/1",
            "streams": {"imu": [{"tag": "A", "clock": {"offset_s": 100.0, "drift_ppm": 50.0}}]},
            "narrations": [{"start": 20.0, "end": 21.0, "text": "walking now",
                "words": [{"start": 20.5, "end": 21.0, "text": "now"},
                          {"start": 20.0, "end": 20.4, "text": "walking"}]}]}"#;
        let words = spoken_words(spoken, sync).unwrap();
        assert_eq!(words[0].1, "walking");
        assert!((words[1].0 - 20.501_025).abs() < 1e-6, "{words:?}");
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
