//! The simulator's `truth.json` as annotations: every scripted event becomes an interval
//! with its paraphrases as narrations and its action root as class — a stand-in for an
//! expert's work, so the release, split and evaluation paths run on simulated data.
//!
//! Truth times are on the simulator's clock; a session's clock is its reference sensor's
//! (ingest's choice). [`Truth::session_map`] composes a stream's true clock with its
//! fitted sync model (the store's `sync.json`) into the map between the two.

use narrated_dataset::sync::SyncRecord;
use narrated_dataset::truth::Truth;
use narrated_dataset::{AnnotatedInterval, ClockModel, Interval, Narration, ReviewState};

/// Why a truth file cannot be put on a session's clock.
#[derive(Debug, thiserror::Error)]
#[error("no synchronized stream of the store's sync.json is in the truth")]
pub struct NoCommonStream;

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

fn map(truth: &Truth, sync: &SyncRecord) -> Result<ClockModel, NoCommonStream> {
    truth.session_map(sync).ok_or(NoCommonStream)
}

/// The events of a truth on the session clock given by `sync` (the store's `sync.json`).
pub fn events(truth: &Truth, sync: &SyncRecord) -> Result<Vec<TruthEvent>, NoCommonStream> {
    let map = map(truth, sync)?;
    Ok(truth
        .events
        .iter()
        .map(|e| TruthEvent {
            interval: Interval::from_secs(map.to_session(e.start), map.to_session(e.end)),
            activity: e.activity.clone(),
            root: e.root.clone(),
            overlay: e.overlay,
            paraphrases: e.paraphrases.clone(),
        })
        .collect())
}

/// The words the simulated participant spoke, `(onset, end, word)` on the session clock,
/// in time order (the reference for transcription quality).
pub fn spoken_words(
    truth: &Truth,
    sync: &SyncRecord,
) -> Result<Vec<(f64, f64, String)>, NoCommonStream> {
    let map = map(truth, sync)?;
    let mut out: Vec<(f64, f64, String)> = truth
        .narrations
        .iter()
        .flat_map(|n| &n.words)
        .map(|w| {
            (
                map.to_session(w.start),
                map.to_session(w.end),
                w.text.clone(),
            )
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(out)
}

/// The events of a truth as intervals, attributing the narrations to `author`; the
/// simulated activity is kept in the interval's note.
pub fn read(
    truth: &Truth,
    sync: &SyncRecord,
    author: &str,
) -> Result<Vec<AnnotatedInterval>, NoCommonStream> {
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
    use std::path::Path;

    fn sync(device: &str) -> SyncRecord {
        serde_json::from_str(&format!(
            r#"[{{"position": "pelvis", "sync": {{"device": "{device}",
                "fit": {{"model": {{"offset_s": -100.0, "rate": 1.0}}, "events": 2,
                         "rejected": 0, "residuals_s": []}},
                "anchors": [], "uncertainty_ms": 1.0, "uncertainty_max_ms": 2.0,
                "notes": []}}}}]"#
        ))
        .unwrap()
    }

    fn truth(body: &str) -> Truth {
        let text = format!(
            r#"{{"format": "narrated.truth/1", "duration_s": 60.0,
            "streams": {{"imu": [{{"tag": "A", "position": "pelvis", "start_s": 0.0,
                "end_s": 60.0, "clock": {{"offset_s": 100.0, "drift_ppm": 50.0}}}}]}},
            {body}}}"#
        );
        Truth::parse(&text, Path::new("truth.json")).unwrap()
    }

    #[test]
    fn events_map_through_the_stream_clocks() {
        let t = truth(
            r#""events": [{"start": 10.0, "end": 12.0, "root": "walk", "activity": "walk",
                "class_id": 1, "story": null, "overlay": false,
                "paraphrases": ["walking", "strolling"]}],
            "narrations": [{"start": 20.0, "end": 21.0, "text": "walking now",
                "words": [{"start": 20.5, "end": 21.0, "text": "now"},
                          {"start": 20.0, "end": 20.4, "text": "walking"}]}]"#,
        );
        let rows = read(&t, &sync("A"), "sim").unwrap();
        assert_eq!(rows.len(), 1);
        let words = spoken_words(&t, &sync("A")).unwrap();
        assert_eq!(words[0].2, "walking");
        assert!((words[1].0 - 20.501_025).abs() < 1e-6, "{words:?}");
        assert!((words[1].1 - 21.001_05).abs() < 1e-6, "{words:?}");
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
        let err = Truth::parse(r#"{"format": "x"}"#, Path::new("t.json")).unwrap_err();
        assert!(err.to_string().contains("narrated.truth/1"), "{err}");
        assert!(err.to_string().contains("t.json"), "{err}");
        let t = truth(r#""events": [], "narrations": []"#);
        let err = read(&t, &sync("B"), "a").unwrap_err();
        assert!(err.to_string().contains("no synchronized stream"), "{err}");
        let missing = r#"{"format": "narrated.truth/1", "duration_s": 1.0}"#;
        let err = Truth::parse(missing, Path::new("t.json")).unwrap_err();
        assert!(err.to_string().contains("streams"), "{err}");
    }
}
