//! Praat TextGrid (long text format): gap-filled interval tiers. Reading accepts UTF-8 and
//! UTF-16 (LE/BE, with byte-order mark), as Praat writes either.

use super::{lanes, narration_tier};
use narrated_dataset::{AnnotatedInterval, Interval, Narration, ReviewState, Timestamp};
use std::collections::BTreeMap;
use std::fmt::Write as _;

fn quote(s: &str) -> String {
    s.replace('"', "\"\"")
}

/// Renders intervals as a TextGrid spanning `[0, duration_s]`.
#[must_use]
pub fn write(intervals: &[AnnotatedInterval], duration_s: f64) -> String {
    let mut sorted: Vec<&AnnotatedInterval> = intervals.iter().collect();
    sorted.sort_by_key(|iv| (iv.interval.start, iv.interval.end, iv.id));
    let lane = lanes(&sorted);
    let mut tiers: BTreeMap<String, Vec<(f64, f64, String)>> = BTreeMap::new();
    for (iv, l) in sorted.iter().zip(&lane) {
        let (a, b) = (
            iv.interval.start.as_secs_f64(),
            iv.interval.end.as_secs_f64(),
        );
        if let Some(n) = iv.narrations.first() {
            tiers
                .entry(narration_tier(*l))
                .or_default()
                .push((a, b, n.text.clone()));
        }
        if let Some(c) = &iv.class_key {
            tiers
                .entry(if *l == 0 {
                    "class".into()
                } else {
                    format!("class {}", l + 1)
                })
                .or_default()
                .push((a, b, c.clone()));
        }
    }
    let xmax = sorted
        .iter()
        .map(|iv| iv.interval.end.as_secs_f64())
        .fold(duration_s, f64::max);
    let mut t = format!(
        "File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n\nxmin = 0 \nxmax = {xmax} \ntiers? <exists> \nsize = {} \nitem []: \n",
        tiers.len()
    );
    for (i, (name, items)) in tiers.iter().enumerate() {
        // Fill the gaps with empty intervals, as Praat requires.
        let mut filled: Vec<(f64, f64, String)> = Vec::new();
        let mut at = 0.0;
        for (a, b, text) in items {
            if *a > at {
                filled.push((at, *a, String::new()));
            }
            filled.push((*a, *b, text.clone()));
            at = *b;
        }
        if at < xmax {
            filled.push((at, xmax, String::new()));
        }
        let _ = write!(
            t,
            "    item [{}]:\n        class = \"IntervalTier\" \n        name = \"{}\" \n        xmin = 0 \n        xmax = {xmax} \n        intervals: size = {} \n",
            i + 1,
            quote(name),
            filled.len()
        );
        for (k, (a, b, text)) in filled.iter().enumerate() {
            let _ = write!(
                t,
                "        intervals [{}]:\n            xmin = {a} \n            xmax = {b} \n            text = \"{}\" \n",
                k + 1,
                quote(text)
            );
        }
    }
    t
}

/// Decodes TextGrid bytes (UTF-8, or UTF-16 with a byte-order mark).
pub fn decode(bytes: &[u8]) -> Result<String, String> {
    let utf16 = |be: bool| -> Result<String, String> {
        let units: Vec<u16> = bytes[2..]
            .chunks_exact(2)
            .map(|c| {
                if be {
                    u16::from_be_bytes([c[0], c[1]])
                } else {
                    u16::from_le_bytes([c[0], c[1]])
                }
            })
            .collect();
        String::from_utf16(&units).map_err(|e| e.to_string())
    };
    match bytes {
        [0xFF, 0xFE, ..] => utf16(false),
        [0xFE, 0xFF, ..] => utf16(true),
        _ => String::from_utf8(
            bytes
                .strip_prefix(b"\xef\xbb\xbf")
                .unwrap_or(bytes)
                .to_vec(),
        )
        .map_err(|e| format!("not UTF-8: {e}")),
    }
}

/// Reads intervals from a long-format TextGrid: non-empty intervals of `narration*` tiers,
/// with the `class*` tier's label of the same span.
pub fn read(text: &str, author: &str) -> Result<Vec<AnnotatedInterval>, String> {
    let mut tier = String::new();
    let (mut xmin, mut xmax): (Option<f64>, Option<f64>) = (None, None);
    let mut spans: Vec<(String, f64, f64, String)> = Vec::new();
    let mut in_interval = false;
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        let value = |l: &str| {
            l.split_once('=')
                .map(|(_, v)| v.trim().to_owned())
                .unwrap_or_default()
        };
        if line.starts_with("name =") {
            tier = value(line).trim_matches('"').replace("\"\"", "\"");
            in_interval = false;
        } else if line.starts_with("intervals [") {
            in_interval = true;
            xmin = None;
            xmax = None;
        } else if in_interval && line.starts_with("xmin =") {
            xmin = Some(
                value(line)
                    .parse()
                    .map_err(|_| format!("line {}: xmin is not a number", n + 1))?,
            );
        } else if in_interval && line.starts_with("xmax =") {
            xmax = Some(
                value(line)
                    .parse()
                    .map_err(|_| format!("line {}: xmax is not a number", n + 1))?,
            );
        } else if in_interval && line.starts_with("text =") {
            let v = value(line);
            let t = v
                .strip_prefix('"')
                .and_then(|v| v.strip_suffix('"'))
                .ok_or_else(|| format!("line {}: text is not quoted", n + 1))?
                .replace("\"\"", "\"");
            let (Some(a), Some(b)) = (xmin, xmax) else {
                return Err(format!("line {}: text before xmin/xmax", n + 1));
            };
            if !t.is_empty() {
                spans.push((tier.clone(), a, b, t));
            }
        }
    }
    let mut out: Vec<AnnotatedInterval> = Vec::new();
    let lane = |t: &str, p: &str| -> Option<usize> {
        let rest = t.strip_prefix(p)?.trim();
        if rest.is_empty() {
            Some(0)
        } else {
            rest.parse::<usize>().ok().map(|l| l - 1)
        }
    };
    let mut by_span: BTreeMap<(i64, i64, usize), usize> = BTreeMap::new();
    let ms = |s: f64| (s * 1000.0).round() as i64;
    for (t, a, b, v) in &spans {
        if let Some(l) = lane(t, "narration") {
            by_span.insert((ms(*a), ms(*b), l), out.len());
            out.push(AnnotatedInterval {
                id: out.len() as u64 + 1,
                interval: Interval::new(Timestamp::from_secs_f64(*a), Timestamp::from_secs_f64(*b)),
                narrations: vec![Narration::expert(v.clone(), author)],
                root: None,
                class_key: None,
                class_override: true,
                review: ReviewState::None,
                note: None,
            });
        }
    }
    for (t, a, b, v) in &spans {
        if let Some(l) = lane(t, "class")
            && let Some(&i) = by_span.get(&(ms(*a), ms(*b), l))
        {
            out[i].class_key = Some(v.clone());
            out[i].root = Some(v.clone());
        }
    }
    Ok(out)
}
