//! Praat TextGrid: written in the long text format (gap-filled interval tiers); read in the
//! long and the short text format, UTF-8 or UTF-16 (LE/BE, with byte-order mark), as
//! Praat writes all of them.

use super::tiers::{Tier, TierChoice, intervals};
use super::{lanes, narration_tier};
use crate::FormatError;
use narrated_dataset::AnnotatedInterval;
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
pub fn decode(bytes: &[u8]) -> Result<String, FormatError> {
    let utf16 = |be: bool| -> Result<String, FormatError> {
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
        String::from_utf16(&units).map_err(|e| FormatError::file(format!("not UTF-16: {e}")))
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
        .map_err(|e| FormatError::file(format!("not UTF-8: {e}"))),
    }
}

/// One value of a TextGrid text file and the line it starts on.
#[derive(Clone, Debug, PartialEq)]
enum Token {
    Text(String),
    Number(f64),
    Flag,
}

/// The values of a TextGrid text file, long or short format: quoted strings (`""` is a
/// quote; a string may span lines), numbers and the `<exists>` flag. Everything else —
/// `xmin =`, `item [1]:`, `intervals: size =` — is a label, and `!` starts a comment: this
/// is how Praat itself reads both formats.
fn tokens(text: &str) -> Result<Vec<(usize, Token)>, FormatError> {
    let mut out = Vec::new();
    let mut chars = text.char_indices().peekable();
    let mut line = 1;
    while let Some((_, c)) = chars.next() {
        match c {
            '\n' => line += 1,
            c if c.is_whitespace() => {}
            '!' => {
                for (_, c) in chars.by_ref() {
                    if c == '\n' {
                        line += 1;
                        break;
                    }
                }
            }
            '"' => {
                let start = line;
                let mut s = String::new();
                loop {
                    match chars.next() {
                        Some((_, '"')) if chars.peek().map(|p| p.1) == Some('"') => {
                            chars.next();
                            s.push('"');
                        }
                        Some((_, '"')) => break,
                        Some((_, c)) => {
                            if c == '\n' {
                                line += 1;
                            }
                            s.push(c);
                        }
                        None => return Err(FormatError::line(start, "string never closed")),
                    }
                }
                out.push((start, Token::Text(s)));
            }
            _ => {
                let mut word = String::from(c);
                while let Some(&(_, c)) = chars.peek() {
                    if c.is_whitespace() {
                        break;
                    }
                    word.push(c);
                    chars.next();
                }
                if word == "<exists>" {
                    out.push((line, Token::Flag));
                } else if let Ok(v) = word.parse::<f64>() {
                    out.push((line, Token::Number(v)));
                }
            }
        }
    }
    Ok(out)
}

/// The tiers of a TextGrid (long or short text format): interval tiers with their
/// non-empty intervals, point tiers with their marks as zero-length spans.
pub fn tiers(text: &str) -> Result<Vec<Tier>, FormatError> {
    let tokens = tokens(text)?;
    let mut it = tokens.iter();
    let last_line = tokens.last().map_or(1, |t| t.0);
    let mut next = |what: &str| {
        it.next().ok_or_else(|| {
            FormatError::line(
                last_line,
                format!("the file ends where {what} was expected"),
            )
        })
    };
    let text_of = |t: &(usize, Token), what: &str| match &t.1 {
        Token::Text(s) => Ok(s.clone()),
        _ => Err(FormatError::line(
            t.0,
            format!("expected {what} (a quoted string)"),
        )),
    };
    let number = |t: &(usize, Token), what: &str| match t.1 {
        Token::Number(v) if v.is_finite() => Ok(v),
        _ => Err(FormatError::line(
            t.0,
            format!("expected {what} (a number)"),
        )),
    };
    let count = |t: &(usize, Token), what: &str| {
        let v = number(t, what)?;
        (v >= 0.0 && v.fract() == 0.0 && v < 1e7)
            .then_some(v as usize)
            .ok_or_else(|| FormatError::line(t.0, format!("{what} {v} is not a count")))
    };
    let (kind, class) = (next("the file type")?, next("the object class")?);
    if text_of(kind, "\"ooTextFile\"")? != "ooTextFile"
        || text_of(class, "\"TextGrid\"")? != "TextGrid"
    {
        return Err(FormatError::line(kind.0, "not a TextGrid text file"));
    }
    number(next("xmin")?, "xmin")?;
    number(next("xmax")?, "xmax")?;
    let flag = next("<exists>")?;
    if flag.1 != Token::Flag {
        return Err(FormatError::line(flag.0, "a TextGrid without tiers"));
    }
    let n = count(next("the number of tiers")?, "tier count")?;
    let ns = |s: f64| (s * 1e9).round() as i64;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let class = text_of(next("a tier class")?, "a tier class")?;
        let id = text_of(next("a tier name")?, "a tier name")?;
        number(next("the tier's xmin")?, "xmin")?;
        number(next("the tier's xmax")?, "xmax")?;
        let items = count(next("the tier's size")?, "interval count")?;
        let mut spans = Vec::new();
        for _ in 0..items {
            let (a, b) = if class == "IntervalTier" {
                let a = number(next("an interval's xmin")?, "xmin")?;
                (a, number(next("an interval's xmax")?, "xmax")?)
            } else if class == "TextTier" {
                let t = number(next("a point's time")?, "time")?;
                (t, t)
            } else {
                return Err(FormatError::file(format!(
                    "tier `{id}`: unknown class `{class}`"
                )));
            };
            let v = next("a label")?;
            let label = text_of(v, "a label")?;
            if b < a {
                return Err(FormatError::line(
                    v.0,
                    format!("tier `{id}`: interval ends at {b} before it starts at {a}"),
                ));
            }
            if !label.trim().is_empty() {
                spans.push((ns(a), ns(b), label.trim().to_owned()));
            }
        }
        out.push(Tier {
            id,
            controlled: false,
            spans,
        });
    }
    Ok(out)
}

/// Reads intervals from a TextGrid (long or short text format) by the rules of
/// [`super::tiers::intervals`].
pub fn read(
    text: &str,
    author: &str,
    choice: &TierChoice,
) -> Result<Vec<AnnotatedInterval>, FormatError> {
    intervals(&tiers(text)?, author, choice)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHORT: &str = "File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n\n0\n4\n<exists>\n2\n\"IntervalTier\"\n\"narration 0\"\n0\n4\n2\n0\n2.5\n\"lifting a \"\"heavy\"\"\nbox\"\n2.5\n4\n\"\"\n\"TextTier\"\n\"events\"\n0\n4\n1\n3.25\n\"clap\"\n";

    #[test]
    fn the_short_format_multi_line_labels_and_point_tiers_read() {
        let t = tiers(SHORT).unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t[0].id, "narration 0");
        assert_eq!(
            t[0].spans,
            vec![(0, 2_500_000_000, "lifting a \"heavy\"\nbox".to_owned())]
        );
        assert_eq!(
            t[1].spans,
            vec![(3_250_000_000, 3_250_000_000, "clap".to_owned())]
        );
        // `narration 0` is not this tool's layout (lanes count from 1): a foreign free-text
        // tier, read without a panic.
        let rows = read(SHORT, "x", &TierChoice::default()).unwrap();
        assert_eq!(rows.len(), 2, "{rows:?}");
    }

    #[test]
    fn broken_files_name_the_line() {
        let cut = &SHORT[..SHORT.find("\"clap").unwrap()];
        let e = tiers(cut).unwrap_err().to_string();
        assert!(e.contains("ends where a label was expected"), "{e}");
        let e = tiers(&SHORT.replace("2.5\n4", "2.5\nx"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("line "), "{e}");
        let e =
            tiers("File type = \"ooTextFile\"\nObject class = \"TextGrid\"\nxmin = 0\nxmax = \"")
                .unwrap_err()
                .to_string();
        assert!(e.contains("never closed"), "{e}");
    }
}
