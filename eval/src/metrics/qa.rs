//! Timeline QA accuracy per question family, with deterministic answer normalization.
//!
//! Normalization (applied to both the reference and the predicted answer):
//! 1. [`narrated_dataset::normalize_description`] (lower-case, punctuation removed,
//!    whitespace collapsed), then leading articles (`a`, `an`, `the`) dropped;
//! 2. yes/no/unknown synonyms collapse to `yes`, `no`, `unknown`
//!    ("yeah", "true", "correct" → yes; "nope", "false" → no; "not sure", "cannot be
//!    determined", "i dont know", "n/a" → unknown);
//! 3. number words up to twenty become digits and numerals lose trailing zeros
//!    ("three" → "3", "3.0" → "3", "3 times" → "3");
//! 4. time answers ("1:05", "0:01:05", "65 s", "65 seconds", "1 min 5 s") become seconds,
//!    and in the time-localization family two times agree within a tolerance
//!    (default ±5 s, [`DEFAULT_TIME_TOLERANCE_S`]).

use narrated_dataset::normalize_description;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Default agreement tolerance for time answers, seconds.
pub const DEFAULT_TIME_TOLERANCE_S: f64 = 5.0;

/// The paper's four question families.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QaFamily {
    /// What happened before/after; which came first.
    Ordering,
    /// When did an activity happen.
    Time,
    /// How many times.
    Counting,
    /// Open-vocabulary activity search (objects, goals).
    Semantic,
}

/// One question with its reference and predicted answers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QaItem {
    /// The family.
    pub family: QaFamily,
    /// Reference answer.
    pub answer: String,
    /// Predicted answer.
    pub prediction: String,
}

/// Accuracy per family and overall.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QaReport {
    /// `(correct, total, accuracy)` per family present.
    pub families: BTreeMap<QaFamily, (usize, usize, f64)>,
    /// Accuracy over all items (`None` when empty).
    pub overall: Option<f64>,
}

/// A normalized answer.
#[derive(Clone, Debug, PartialEq)]
pub enum Answer {
    /// A time, in seconds.
    Seconds(f64),
    /// Anything else, as normalized text.
    Text(String),
}

const NUMBER_WORDS: [&str; 21] = [
    "zero",
    "one",
    "two",
    "three",
    "four",
    "five",
    "six",
    "seven",
    "eight",
    "nine",
    "ten",
    "eleven",
    "twelve",
    "thirteen",
    "fourteen",
    "fifteen",
    "sixteen",
    "seventeen",
    "eighteen",
    "nineteen",
    "twenty",
];

/// Normalizes an answer as the module documentation describes.
#[must_use]
pub fn normalize_answer(raw: &str) -> Answer {
    if let Some(s) = parse_time(raw) {
        return Answer::Seconds(s);
    }
    // Numerals first, while their decimal points are still there ("3.0" → "3").
    let numerals: Vec<String> = raw
        .replace("n/a", "unknown")
        .split_whitespace()
        .map(|w| {
            let core = w.trim_matches(|c: char| !c.is_alphanumeric());
            match core.parse::<f64>() {
                Ok(v) if v.is_finite() => format!("{v}"),
                _ => w.to_owned(),
            }
        })
        .collect();
    let text = normalize_description(&numerals.join(" "));
    let mut words: Vec<&str> = text.split(' ').filter(|w| !w.is_empty()).collect();
    while words
        .first()
        .is_some_and(|w| matches!(*w, "a" | "an" | "the"))
    {
        words.remove(0);
    }
    let joined = words.join(" ");
    let canonical = match joined.as_str() {
        "yes" | "yeah" | "yep" | "true" | "correct" | "y" => "yes".to_owned(),
        "no" | "nope" | "false" | "incorrect" | "n" => "no".to_owned(),
        "unknown"
        | "not sure"
        | "unsure"
        | "cannot be determined"
        | "cant be determined"
        | "i dont know"
        | "dont know"
        | "not enough information" => "unknown".to_owned(),
        _ => words
            .iter()
            .map(|w| number_word(w))
            .collect::<Vec<_>>()
            .join(" "),
    };
    // "3 times" / "3 occurrences" → "3".
    let canonical = match canonical.split_once(' ') {
        Some((n, "times" | "time" | "occurrences")) if n.parse::<f64>().is_ok() => n.to_owned(),
        _ => canonical,
    };
    Answer::Text(canonical)
}

fn number_word(word: &str) -> String {
    if let Some(i) = NUMBER_WORDS.iter().position(|w| *w == word) {
        return i.to_string();
    }
    word.to_owned()
}

/// Parses `h:mm:ss`, `m:ss`, `N s|sec|seconds`, `N min|minutes [N s]` into seconds.
#[must_use]
pub fn parse_time(raw: &str) -> Option<f64> {
    let s = raw.trim().trim_end_matches('.').to_lowercase();
    if s.contains(':') {
        let parts: Option<Vec<f64>> = s.split(':').map(|p| p.trim().parse::<f64>().ok()).collect();
        return match parts?.as_slice() {
            [m, sec] => Some(m * 60.0 + sec),
            [h, m, sec] => Some(h * 3600.0 + m * 60.0 + sec),
            _ => None,
        };
    }
    let tokens: Vec<&str> = s.split_whitespace().collect();
    if tokens.is_empty() || !tokens.len().is_multiple_of(2) {
        return None;
    }
    let mut total = 0.0;
    for pair in tokens.chunks(2) {
        let v: f64 = pair[0].parse().ok()?;
        total += v * match pair[1] {
            "s" | "sec" | "secs" | "second" | "seconds" => 1.0,
            "min" | "mins" | "minute" | "minutes" => 60.0,
            "h" | "hr" | "hour" | "hours" => 3600.0,
            _ => return None,
        };
    }
    Some(total)
}

/// Whether a prediction answers the item correctly (times within `tolerance_s` in the
/// time family; exact normalized equality otherwise).
#[must_use]
pub fn is_correct(item: &QaItem, tolerance_s: f64) -> bool {
    match (
        normalize_answer(&item.answer),
        normalize_answer(&item.prediction),
    ) {
        (Answer::Seconds(a), Answer::Seconds(b)) => {
            if item.family == QaFamily::Time {
                (a - b).abs() <= tolerance_s
            } else {
                a == b
            }
        }
        (a, b) => a == b,
    }
}

/// Accuracy per family and overall.
#[must_use]
pub fn evaluate(items: &[QaItem], tolerance_s: f64) -> QaReport {
    let mut families: BTreeMap<QaFamily, (usize, usize, f64)> = BTreeMap::new();
    for item in items {
        let e = families.entry(item.family).or_insert((0, 0, 0.0));
        e.0 += usize::from(is_correct(item, tolerance_s));
        e.1 += 1;
    }
    for e in families.values_mut() {
        e.2 = e.0 as f64 / e.1 as f64;
    }
    let correct: usize = families.values().map(|e| e.0).sum();
    QaReport {
        families,
        overall: (!items.is_empty()).then(|| correct as f64 / items.len() as f64),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn item(family: QaFamily, answer: &str, prediction: &str) -> QaItem {
        QaItem {
            family,
            answer: answer.into(),
            prediction: prediction.into(),
        }
    }

    #[test]
    fn normalization_examples() {
        assert_eq!(normalize_answer("Yes."), Answer::Text("yes".into()));
        assert_eq!(
            normalize_answer("I don't know"),
            Answer::Text("unknown".into())
        );
        assert_eq!(normalize_answer("Three times"), Answer::Text("3".into()));
        assert_eq!(normalize_answer("3.0"), Answer::Text("3".into()));
        assert_eq!(
            normalize_answer("The kitchen"),
            Answer::Text("kitchen".into())
        );
        assert_eq!(normalize_answer("1:05"), Answer::Seconds(65.0));
        assert_eq!(normalize_answer("0:01:05"), Answer::Seconds(65.0));
        assert_eq!(normalize_answer("1 min 5 s"), Answer::Seconds(65.0));
        assert_eq!(parse_time("five seconds"), None);
    }

    #[test]
    fn accuracy_per_family() {
        let items = [
            item(QaFamily::Ordering, "walking", "Walking."),
            item(QaFamily::Ordering, "sitting", "walking"),
            item(QaFamily::Time, "1:05", "62 s"),
            item(QaFamily::Time, "1:05", "1:20"),
            item(QaFamily::Counting, "3", "three"),
            item(QaFamily::Semantic, "yes", "no"),
        ];
        let r = evaluate(&items, DEFAULT_TIME_TOLERANCE_S);
        assert_eq!(r.families[&QaFamily::Ordering], (1, 2, 0.5));
        assert_eq!(r.families[&QaFamily::Time], (1, 2, 0.5));
        assert_eq!(r.families[&QaFamily::Counting], (1, 1, 1.0));
        assert_eq!(r.families[&QaFamily::Semantic], (0, 1, 0.0));
        assert_eq!(r.overall, Some(0.5));
        assert_eq!(evaluate(&[], 5.0).overall, None);
    }
}
