//! CSV and JSON-lines interchange: one row per interval.
//!
//! CSV columns: `id,start_s,end_s,class,narration,paraphrases` (paraphrases joined by ` | `),
//! quoted as RFC 4180. JSON lines: the [`AnnotatedInterval`] structure itself.

use narrated_dataset::{AnnotatedInterval, Interval, Narration, ReviewState};
use std::fmt::Write as _;

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

/// Intervals as CSV.
#[must_use]
pub fn write_csv(intervals: &[AnnotatedInterval]) -> String {
    let mut out = String::from("id,start_s,end_s,class,narration,paraphrases\n");
    for iv in intervals {
        let first = iv.narrations.first().map_or("", |n| n.text.as_str());
        let rest: Vec<&str> = iv
            .narrations
            .iter()
            .skip(1)
            .map(|n| n.text.as_str())
            .collect();
        let _ = writeln!(
            out,
            "{},{},{},{},{},{}",
            iv.id,
            iv.interval.start.as_secs_f64(),
            iv.interval.end.as_secs_f64(),
            csv_field(iv.class_key.as_deref().unwrap_or("")),
            csv_field(first),
            csv_field(&rest.join(" | "))
        );
    }
    out
}

/// Splits one CSV record (RFC 4180 quotes; no embedded newlines).
fn split(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted, mut chars) =
        (Vec::new(), String::new(), false, line.chars().peekable());
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', _) => quoted = !quoted,
            (',', false) => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// Reads intervals from CSV written by [`write_csv`] (or by hand in that layout).
pub fn read_csv(text: &str, author: &str) -> Result<Vec<AnnotatedInterval>, String> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let f = split(line);
        if f.len() != 6 {
            return Err(format!(
                "line {}: expected 6 fields, found {}",
                n + 1,
                f.len()
            ));
        }
        let num = |i: usize, what: &str| {
            f[i].trim()
                .parse::<f64>()
                .map_err(|_| format!("line {}: {what} `{}` is not a number", n + 1, f[i]))
        };
        let mut narrations: Vec<Narration> = vec![Narration::expert(f[4].clone(), author)];
        narrations.extend(
            f[5].split(" | ")
                .filter(|s| !s.is_empty())
                .map(|s| Narration::expert(s, author)),
        );
        narrations.retain(|nr| !nr.text.is_empty());
        out.push(AnnotatedInterval {
            id: f[0]
                .trim()
                .parse()
                .map_err(|_| format!("line {}: id `{}` is not an integer", n + 1, f[0]))?,
            interval: Interval::from_secs(num(1, "start_s")?, num(2, "end_s")?),
            narrations,
            root: (!f[3].is_empty()).then(|| f[3].clone()),
            class_key: (!f[3].is_empty()).then(|| f[3].clone()),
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

/// Reads JSON lines written by [`write_jsonl`].
pub fn read_jsonl(text: &str) -> Result<Vec<AnnotatedInterval>, String> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(n, l)| serde_json::from_str(l).map_err(|e| format!("line {}: {e}", n + 1)))
        .collect()
}
