//! Transcript quality against a known reference: word error rate, word-onset and
//! word-end error.
//!
//! Both texts are normalized the same way before comparison — lower case, punctuation
//! removed except apostrophes inside words, hyphens and dashes split, and the spelling
//! variants in [`VARIANTS`] unified — the core of Whisper's own English normalizer
//! without its large spelling and number tables (the simulator's scripts spell numbers
//! out). WER is the word-level Levenshtein distance (substitutions + deletions +
//! insertions) over the reference length. Onset and end errors are measured on the words
//! the alignment matched exactly: `|hypothesis onset − reference onset|`, and likewise
//! for the ends (a word's times can be wrong at one end only: a last word that runs on
//! into the next pause shows in its end alone).

use serde::Serialize;

/// A word with its onset and end, seconds.
#[derive(Clone, Debug, PartialEq)]
pub struct TimedWord {
    /// Onset, seconds on the session clock.
    pub start_s: f64,
    /// End, seconds on the session clock.
    pub end_s: f64,
    /// The word as written (normalized before comparison).
    pub text: String,
}

/// The comparison.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Quality {
    /// Reference words (after normalization).
    pub reference_words: usize,
    /// Hypothesis words (after normalization).
    pub hypothesis_words: usize,
    /// Substituted reference words.
    pub substitutions: usize,
    /// Missed reference words.
    pub deletions: usize,
    /// Extra hypothesis words.
    pub insertions: usize,
    /// (S + D + I) / N.
    pub wer: f64,
    /// Words matched exactly by the alignment (the onset-error sample).
    pub matched: usize,
    /// Median onset error of matched words, milliseconds.
    pub onset_error_median_ms: Option<f64>,
    /// 90th percentile of the onset error, milliseconds.
    pub onset_error_p90_ms: Option<f64>,
    /// Median end error of matched words, milliseconds.
    pub end_error_median_ms: Option<f64>,
    /// 90th percentile of the end error, milliseconds.
    pub end_error_p90_ms: Option<f64>,
}

/// Spellings of one word that no listener can tell apart, mapped to one form.
pub const VARIANTS: [(&str, &str); 3] =
    [("ok", "okay"), ("alright", "all right"), ("til", "until")];

/// Normalized words of `text`.
#[must_use]
pub fn normalize(text: &str) -> Vec<String> {
    let words: Vec<String> = text
        .to_lowercase()
        .split(|c: char| c.is_whitespace() || matches!(c, '-' | '–' | '—' | '/'))
        .map(|w| {
            let kept: String = w
                .chars()
                .filter(|c| c.is_alphanumeric() || *c == '\'')
                .collect();
            kept.trim_matches('\'').to_owned()
        })
        .filter(|w| !w.is_empty())
        .collect();
    words
        .into_iter()
        .flat_map(|w| match VARIANTS.iter().find(|(from, _)| *from == w) {
            Some((_, to)) => to.split(' ').map(str::to_owned).collect(),
            None => vec![w],
        })
        .collect()
}

/// Normalized words with their (onset, end): a written word that normalizes to several
/// (a dash split) gives each its times.
fn split(words: &[TimedWord]) -> Vec<((f64, f64), String)> {
    words
        .iter()
        .flat_map(|w| {
            normalize(&w.text)
                .into_iter()
                .map(|t| ((w.start_s, w.end_s), t))
        })
        .collect()
}

/// Scores `hypothesis` against `reference` (both in time order).
#[must_use]
pub fn score(reference: &[TimedWord], hypothesis: &[TimedWord]) -> Quality {
    let r = split(reference);
    let h = split(hypothesis);
    let (n, m) = (r.len(), h.len());
    // d[i][j]: distance between r[..i] and h[..j].
    let mut d = vec![vec![0usize; m + 1]; n + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, cell) in d[0].iter_mut().enumerate() {
        *cell = j;
    }
    for i in 1..=n {
        for j in 1..=m {
            let sub = d[i - 1][j - 1] + usize::from(r[i - 1].1 != h[j - 1].1);
            d[i][j] = sub.min(d[i - 1][j] + 1).min(d[i][j - 1] + 1);
        }
    }
    let (mut i, mut j) = (n, m);
    let (mut s, mut del, mut ins) = (0, 0, 0);
    let (mut errors_ms, mut end_errors_ms) = (Vec::new(), Vec::new());
    while i > 0 || j > 0 {
        if i > 0 && j > 0 && d[i][j] == d[i - 1][j - 1] + usize::from(r[i - 1].1 != h[j - 1].1) {
            if r[i - 1].1 == h[j - 1].1 {
                errors_ms.push((h[j - 1].0.0 - r[i - 1].0.0).abs() * 1e3);
                end_errors_ms.push((h[j - 1].0.1 - r[i - 1].0.1).abs() * 1e3);
            } else {
                s += 1;
            }
            i -= 1;
            j -= 1;
        } else if i > 0 && d[i][j] == d[i - 1][j] + 1 {
            del += 1;
            i -= 1;
        } else {
            ins += 1;
            j -= 1;
        }
    }
    errors_ms.sort_by(f64::total_cmp);
    end_errors_ms.sort_by(f64::total_cmp);
    let pct =
        |e: &[f64], p: f64| (!e.is_empty()).then(|| e[((e.len() - 1) as f64 * p).round() as usize]);
    Quality {
        reference_words: n,
        hypothesis_words: m,
        substitutions: s,
        deletions: del,
        insertions: ins,
        wer: if n == 0 {
            0.0
        } else {
            (s + del + ins) as f64 / n as f64
        },
        matched: errors_ms.len(),
        onset_error_median_ms: pct(&errors_ms, 0.5),
        onset_error_p90_ms: pct(&errors_ms, 0.9),
        end_error_median_ms: pct(&end_errors_ms, 0.5),
        end_error_p90_ms: pct(&end_errors_ms, 0.9),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Words of 0.2 s from their onsets.
    fn words(spec: &[(f64, &str)]) -> Vec<TimedWord> {
        spec.iter()
            .map(|(t, w)| TimedWord {
                start_s: *t,
                end_s: *t + 0.2,
                text: (*w).to_owned(),
            })
            .collect()
    }

    #[test]
    fn normalization_matches_whisper_style_output() {
        assert_eq!(
            normalize("I'm picking up the cup. Now, walking—to the 'door'!"),
            vec![
                "i'm", "picking", "up", "the", "cup", "now", "walking", "to", "the", "door"
            ]
        );
        assert_eq!(normalize("Sit-down"), vec!["sit", "down"]);
        assert_eq!(normalize("OK, alright"), vec!["okay", "all", "right"]);
    }

    #[test]
    fn counts_each_kind_of_error_and_times_matched_words() {
        // Reference "pick up the red cup"; hypothesis "pick of the red cup now".
        let r = words(&[
            (1.0, "pick"),
            (1.3, "up"),
            (1.5, "the"),
            (1.7, "red"),
            (2.0, "cup"),
        ]);
        let h = words(&[
            (1.1, "Pick"),
            (1.3, "of"),
            (1.4, "the"),
            (1.7, "red,"),
            (2.2, "cup."),
            (2.6, "now"),
        ]);
        let q = score(&r, &h);
        assert_eq!((q.substitutions, q.deletions, q.insertions), (1, 0, 1));
        assert_eq!(q.wer, 2.0 / 5.0);
        assert_eq!(q.matched, 4);
        // Matched onsets differ by 100, 100, 0 and 200 ms.
        assert!((q.onset_error_median_ms.unwrap() - 100.0).abs() < 1e-6);
        assert!((q.onset_error_p90_ms.unwrap() - 200.0).abs() < 1e-6);
        // Ends: the same, until one word runs on 3 s into the pause after it.
        assert!((q.end_error_p90_ms.unwrap() - 200.0).abs() < 1e-6);
        let mut late = h.clone();
        late[4].end_s += 3.0;
        let q = score(&r, &late);
        assert!((q.onset_error_p90_ms.unwrap() - 200.0).abs() < 1e-6);
        assert!((q.end_error_p90_ms.unwrap() - 3200.0).abs() < 1e-6);
        // A missed word.
        let q = score(
            &words(&[(0.0, "walk to the door")]),
            &words(&[(0.0, "walk the door")]),
        );
        assert_eq!((q.substitutions, q.deletions, q.insertions), (0, 1, 0));
    }

    #[test]
    fn identical_texts_score_zero() {
        let r = words(&[(0.0, "walk to the door")]);
        let q = score(&r, &r);
        assert_eq!(q.wer, 0.0);
        assert_eq!(q.reference_words, 4);
        assert_eq!(q.matched, 4);
    }
}
