//! CSV and JSON-lines interchange: one row per interval.
//!
//! CSV columns: `id,start_s,end_s,class,narration,paraphrases` (paraphrases joined by ` | `),
//! quoted as RFC 4180. JSON lines: the [`AnnotatedInterval`] structure itself. Timeline
//! (export only): the evaluation's JSON lines, `{"session", "start", "end", "references"}`
//! in session-clock seconds with the narrations as references — the ground truth that
//! `narrated eval detection` and `narrated eval captions` read and the intervals that
//! `narrated narrate --intervals` captions.

use crate::FormatError;
use narrated_dataset::{AnnotatedInterval, Interval, Narration, ReviewState};

const HEADER: [&str; 6] = [
    "id",
    "start_s",
    "end_s",
    "class",
    "narration",
    "paraphrases",
];

/// Intervals as CSV.
#[must_use]
pub fn write_csv(intervals: &[AnnotatedInterval]) -> String {
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    let mut rows = vec![HEADER.map(str::to_owned)];
    for iv in intervals {
        let first = iv.narrations.first().map_or("", |n| n.text.as_str());
        let rest: Vec<&str> = iv
            .narrations
            .iter()
            .skip(1)
            .map(|n| n.text.as_str())
            .collect();
        rows.push([
            iv.id.to_string(),
            iv.interval.start.as_secs_f64().to_string(),
            iv.interval.end.as_secs_f64().to_string(),
            iv.class_key.clone().unwrap_or_default(),
            first.to_owned(),
            rest.join(" | "),
        ]);
    }
    for row in &rows {
        // Writing to a Vec cannot fail.
        let _ = w.write_record(row);
    }
    w.into_inner()
        .map(|bytes| String::from_utf8_lossy(&bytes).into_owned())
        .unwrap_or_default()
}

/// Reads intervals from CSV written by [`write_csv`] (or by hand, or by a spreadsheet, in
/// that layout): RFC 4180, so a quoted narration may hold commas, quotes and line breaks.
pub fn read_csv(text: &str, author: &str) -> Result<Vec<AnnotatedInterval>, FormatError> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .from_reader(text.as_bytes());
    let mut out = Vec::new();
    for record in reader.records() {
        let f = record.map_err(|e| match e.position() {
            Some(p) => FormatError::line(p.line() as usize, e.to_string()),
            None => FormatError::file(e.to_string()),
        })?;
        let line = f.position().map_or(0, |p| p.line() as usize);
        if f.iter().all(|c| c.trim().is_empty()) {
            continue;
        }
        if f.len() != 6 {
            return Err(FormatError::line(
                line,
                format!("expected 6 fields, found {}", f.len()),
            ));
        }
        let num = |i: usize, what: &str| {
            f[i].trim()
                .parse::<f64>()
                .map_err(|_| FormatError::line(line, format!("{what} `{}` is not a number", &f[i])))
        };
        let mut narrations: Vec<Narration> = vec![Narration::expert(&f[4], author)];
        narrations.extend(
            f[5].split(" | ")
                .filter(|s| !s.is_empty())
                .map(|s| Narration::expert(s, author)),
        );
        narrations.retain(|nr| !nr.text.is_empty());
        let class = f[3].trim();
        out.push(AnnotatedInterval {
            id: f[0].trim().parse().map_err(|_| {
                FormatError::line(line, format!("id `{}` is not an integer", &f[0]))
            })?,
            interval: Interval::from_secs(num(1, "start_s")?, num(2, "end_s")?),
            narrations,
            root: (!class.is_empty()).then(|| class.to_owned()),
            class_key: (!class.is_empty()).then(|| class.to_owned()),
            class_override: true,
            review: ReviewState::None,
            note: None,
        });
    }
    Ok(out)
}

/// Intervals as JSON lines.
#[must_use]
pub fn write_jsonl(intervals: &[AnnotatedInterval]) -> String {
    intervals
        .iter()
        .filter_map(|iv| serde_json::to_string(iv).ok())
        .map(|l| l + "\n")
        .collect()
}

/// One line of [`write_timeline`].
#[derive(serde::Serialize)]
struct TimelineLine<'a> {
    session: &'a str,
    start: f64,
    end: f64,
    references: Vec<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    class_key: Option<&'a str>,
}

/// Intervals of `session` as the evaluation's JSON lines, sorted by start: times in
/// seconds, every narration a reference, the class key where there is one.
#[must_use]
pub fn write_timeline(session: &str, intervals: &[AnnotatedInterval]) -> String {
    let mut sorted: Vec<&AnnotatedInterval> = intervals.iter().collect();
    sorted.sort_by_key(|iv| (iv.interval.start, iv.interval.end, iv.id));
    sorted
        .into_iter()
        .filter_map(|iv| {
            serde_json::to_string(&TimelineLine {
                session,
                start: iv.interval.start.as_secs_f64(),
                end: iv.interval.end.as_secs_f64(),
                references: iv.narrations.iter().map(|n| n.text.as_str()).collect(),
                class_key: iv.class_key.as_deref(),
            })
            .ok()
        })
        .map(|l| l + "\n")
        .collect()
}

/// Reads JSON lines written by [`write_jsonl`].
pub fn read_jsonl(text: &str) -> Result<Vec<AnnotatedInterval>, FormatError> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(n, l)| serde_json::from_str(l).map_err(|e| FormatError::line(n + 1, e.to_string())))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timeline_lines_are_the_evaluations_in_seconds_sorted_by_start() {
        let mut late = interval(2, &["walking", "strolling"]);
        late.interval = Interval::from_secs(10.0, 12.5);
        let mut bare = interval(3, &[]);
        bare.class_key = None;
        let text = write_timeline("P01_s1", &[late, interval(1, &["standing"]), bare]);
        let lines: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(
            lines[0],
            serde_json::json!({"session": "P01_s1", "start": 1.5, "end": 4.25,
                "references": ["standing"], "class_key": "walk"})
        );
        assert_eq!(lines[1]["references"], serde_json::json!([]));
        assert!(lines[1].get("class_key").is_none());
        assert_eq!(
            (lines[2]["start"].as_f64(), lines[2]["end"].as_f64()),
            (Some(10.0), Some(12.5))
        );
        assert_eq!(
            lines[2]["references"],
            serde_json::json!(["walking", "strolling"])
        );
    }

    fn interval(id: u64, texts: &[&str]) -> AnnotatedInterval {
        AnnotatedInterval {
            id,
            interval: Interval::from_secs(1.5, 4.25),
            narrations: texts.iter().map(|t| Narration::expert(*t, "ana")).collect(),
            root: Some("walk".into()),
            class_key: Some("walk".into()),
            class_override: true,
            review: ReviewState::None,
            note: None,
        }
    }

    #[test]
    fn narrations_with_commas_quotes_and_line_breaks_survive_the_round_trip() {
        // The hand-split reader broke on quoted line breaks that the writer produced.
        let rows = [
            interval(1, &["walks, then \"stops\"", "line one\nline two"]),
            interval(2, &["plain"]),
        ];
        let text = write_csv(&rows);
        let back = read_csv(&text, "ana").unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back[0].narrations[0].text, "walks, then \"stops\"");
        assert_eq!(back[0].narrations[1].text, "line one\nline two");
        assert_eq!(back[1].interval, rows[1].interval);
        assert_eq!(back[1].class_key.as_deref(), Some("walk"));
    }

    #[test]
    fn bad_rows_name_their_line() {
        let text = "id,start_s,end_s,class,narration,paraphrases\n\
                    1,0,1,walk,\"two\nlines\",\n\
                    2,zero,1,walk,x,\n";
        let err = read_csv(text, "a").unwrap_err().to_string();
        assert!(err.contains("line 4") && err.contains("start_s"), "{err}");
        let err = read_csv("id,start_s\n1,0,1\n", "a")
            .unwrap_err()
            .to_string();
        assert!(err.contains("line 2"), "{err}");
    }
}
