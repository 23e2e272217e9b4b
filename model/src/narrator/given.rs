//! Intervals given to `narrated narrate --intervals` to caption in place of stage 2's
//! proposals.
//!
//! Dense captioning reports captions on two kinds of events: the model's own proposals
//! and the ground-truth intervals (PDVC and the ActivityNet Captions evaluation do both),
//! so that the captioner can be judged apart from the segmenter. Users need the second
//! kind too: intervals segmented by hand in ELAN, another group's detector, a timeline
//! edited in `narrated annotate`. The file is JSON lines `{"session", "start", "end"}` on
//! the session clock in seconds, `"score"` optional (1 when absent) — the format
//! `narrated segment` writes and `narrated eval detection` reads, so either file can be
//! given as it is.
//!
//! Every line is checked against the narrated sessions, and what is wrong names the file
//! and line: a line that does not parse, a span that is not finite or not positive, an
//! interval wholly outside its session's tokens (typically another clock). Lines of
//! sessions not narrated are left out with a warning (a ground-truth file of a whole fold
//! can serve one of its sessions); a part outside the tokens is clipped, with a warning;
//! a file none of whose lines names a narrated session is an error.

use crate::segmenter::data::Timelines;
use crate::segmenter::segment::{PredictionLine, SessionLines};
use crate::{Error, Result};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::io::BufRead as _;
use std::path::Path;

/// One line of the file.
#[derive(Debug, Deserialize)]
struct GivenLine {
    session: String,
    start: f64,
    end: f64,
    #[serde(default)]
    score: Option<f64>,
}

/// What reading left out or changed, for the caller's warnings.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct GivenReport {
    /// Lines read into a narrated session.
    pub kept: usize,
    /// Lines of sessions not narrated, by session.
    pub other_sessions: BTreeMap<String, usize>,
    /// Lines clipped to their session's tokens.
    pub clipped: usize,
    /// Narrated sessions without a line.
    pub empty_sessions: Vec<String>,
}

/// Reads `path` into per-session lines for the sessions of `data`, in its order, each
/// session's lines sorted by start (ties in file order).
pub fn read(path: &Path, data: &Timelines) -> Result<(SessionLines, GivenReport)> {
    let reader = std::io::BufReader::new(fs_err::File::open(path)?);
    let index = data.index();
    let mut per: Vec<Vec<PredictionLine>> = vec![Vec::new(); data.sessions.len()];
    let mut report = GivenReport::default();
    for (i, line) in reader.lines().enumerate() {
        let bad = |message: String| Error::Input {
            path: path.to_owned(),
            line: i + 1,
            message,
        };
        let line = line.map_err(|e| bad(e.to_string()))?;
        if line.trim().is_empty() {
            continue;
        }
        let g: GivenLine = serde_json::from_str(&line).map_err(|e| bad(e.to_string()))?;
        check_span(&g).map_err(bad)?;
        let Some(&s) = index.get(g.session.as_str()) else {
            *report.other_sessions.entry(g.session).or_default() += 1;
            continue;
        };
        let tl = &data.sessions[s];
        let origin = tl.origin_ns as f64 * 1e-9;
        let (lo, hi) = (origin, origin + tl.chunks as f64 * data.meta.chunk_s);
        let (start, end) = (g.start.max(lo), g.end.min(hi));
        if start >= end {
            return Err(bad(format!(
                "{}–{} s lies outside session {}'s tokens ({lo:.3}–{hi:.3} s on the session \
                 clock); the file must be on the session clock",
                g.start, g.end, g.session
            )));
        }
        if start > g.start || end < g.end {
            report.clipped += 1;
        }
        report.kept += 1;
        per[s].push(PredictionLine {
            session: g.session,
            start,
            end,
            score: g.score.unwrap_or(1.0),
            identity: Vec::new(),
            window: 0,
            fragments: 1,
        });
    }
    if report.kept == 0 {
        let named: Vec<&str> = report.other_sessions.keys().map(String::as_str).collect();
        let narrated: Vec<&str> = index.keys().copied().collect();
        return Err(Error::Model {
            path: path.to_owned(),
            message: format!(
                "no interval of a narrated session ({}); the file names {}",
                narrated.join(", "),
                if named.is_empty() {
                    "none".to_owned()
                } else {
                    named.join(", ")
                }
            ),
        });
    }
    let mut out = Vec::with_capacity(per.len());
    for (tl, mut lines) in data.sessions.iter().zip(per) {
        if lines.is_empty() {
            report.empty_sessions.push(tl.session.clone());
        }
        lines.sort_by(|a, b| a.start.total_cmp(&b.start));
        out.push((tl.session.clone(), lines));
    }
    Ok((out, report))
}

/// Finite times with the start before the end, and a finite score in [0, 1] if any.
fn check_span(g: &GivenLine) -> std::result::Result<(), String> {
    if !(g.start.is_finite() && g.end.is_finite()) {
        return Err(format!(
            "start {} and end {} must be finite seconds",
            g.start, g.end
        ));
    }
    if g.start >= g.end {
        return Err(format!("start {} is not before end {}", g.start, g.end));
    }
    match g.score {
        Some(p) if !(0.0..=1.0).contains(&p) => Err(format!("score {p} is not in [0, 1]")),
        _ => Ok(()),
    }
}

/// Logs what [`read`] left out or clipped.
pub fn warn(path: &Path, report: &GivenReport) {
    if !report.other_sessions.is_empty() {
        let n: usize = report.other_sessions.values().sum();
        let names: Vec<&str> = report.other_sessions.keys().map(String::as_str).collect();
        tracing::warn!(
            "{}: {n} intervals of sessions not narrated left out ({})",
            path.display(),
            names.join(", ")
        );
    }
    if report.clipped > 0 {
        tracing::warn!(
            "{}: {} intervals reach past their session's tokens and were clipped to them",
            path.display(),
            report.clipped
        );
    }
    if !report.empty_sessions.is_empty() {
        tracing::warn!(
            "{}: no interval for {}; those sessions get an empty timeline",
            path.display(),
            report.empty_sessions.join(", ")
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segmenter::data::Timeline;
    use crate::tokenizer::tokens::TokensMeta;

    fn timelines() -> Timelines {
        let tl = |session: &str, origin_s: i64| Timeline {
            session: session.into(),
            participant: "P01".into(),
            origin_ns: origin_s * 1_000_000_000,
            chunks: 10,
            tracks: Vec::new(),
            events: Vec::new(),
        };
        Timelines {
            meta: TokensMeta {
                codebook: 16,
                chunk_s: 2.0,
                ..TokensMeta::default()
            },
            sessions: vec![tl("A", 0), tl("B", 100)],
            classes: Vec::new(),
        }
    }

    fn file(body: &str) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("given.jsonl");
        fs_err::write(&path, body).unwrap();
        (dir, path)
    }

    #[test]
    fn lines_go_to_their_session_sorted_and_clipped_with_scores_defaulted() {
        let (_d, path) = file(concat!(
            r#"{"session":"B","start":110,"end":130,"score":0.5}"#,
            "\n\n",
            r#"{"session":"B","start":95,"end":104}"#,
            "\n",
            r#"{"session":"C","start":1,"end":2}"#,
            "\n",
        ));
        let (lines, report) = read(&path, &timelines()).unwrap();
        assert_eq!(lines[0], ("A".to_owned(), Vec::new()));
        let b: Vec<(f64, f64, f64)> = lines[1]
            .1
            .iter()
            .map(|l| (l.start, l.end, l.score))
            .collect();
        assert_eq!(b, [(100.0, 104.0, 1.0), (110.0, 120.0, 0.5)]);
        assert_eq!(report.kept, 2);
        assert_eq!(report.clipped, 2);
        assert_eq!(report.other_sessions, BTreeMap::from([("C".to_owned(), 1)]));
        assert_eq!(report.empty_sessions, ["A"]);
    }

    #[test]
    fn bad_lines_are_refused_with_their_line_number() {
        let cases = [
            (r#"{"session":"A","start":3,"end":3}"#, "not before"),
            (
                r#"{"session":"A","start":1,"end":2,"score":1.5}"#,
                "not in [0, 1]",
            ),
            (
                r#"{"session":"A","start":40,"end":50}"#,
                "outside session A",
            ),
            (r#"{"session":"A","end":2}"#, "missing field `start`"),
        ];
        for (line, wanted) in cases {
            let (_d, path) = file(&format!(
                "{{\"session\":\"A\",\"start\":0,\"end\":1}}\n{line}\n"
            ));
            let e = read(&path, &timelines()).unwrap_err().to_string();
            assert!(
                e.contains("given.jsonl:2:") && e.contains(wanted),
                "{line}: {e}"
            );
        }
    }

    #[test]
    fn a_file_of_other_sessions_only_reads_nothing_and_is_refused() {
        let (_d, path) = file("{\"session\":\"Z\",\"start\":0,\"end\":1}\n");
        let e = read(&path, &timelines()).unwrap_err().to_string();
        assert!(
            e.contains("no interval of a narrated session (A, B)") && e.contains("names Z"),
            "{e}"
        );
    }
}
