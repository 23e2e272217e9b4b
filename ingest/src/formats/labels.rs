//! A per-sample label column — how public HAR datasets ship their annotation — read as
//! expert intervals: each run of one code becomes an interval on the session clock, its
//! name a narration by the dataset's annotator, its class from the mapping (or, where the
//! mapping names none, from the taxonomy's reading of the name).
//!
//! ```toml
//! [labels]
//! column = "label"          # the column of per-sample codes
//! unlabelled = ["-1", ""]   # codes that mean no label (default: an empty cell)
//! annotator = "UCI HAPT"    # who the narrations are attributed to (default: dataset)
//!
//! [labels.names]            # code → narration; a code not listed is an error
//! 1 = "walking"
//! 7 = "stand to sit"
//!
//! [labels.classes]          # code → taxonomy class key (optional, per code)
//! 1 = "walk"
//! 7 = "other"
//! ```
//! A run spans from its first sample to the next run's first sample (the last run: one
//! sampling period past its last sample), so adjacent runs touch, as the samples do.

use crate::{Error, Result};
use narrated_dataset::{AnnotatedInterval, Interval, Narration, ReviewState, Taxonomy};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The `[labels]` table of `imu_format.toml`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LabelMap {
    /// The column of per-sample codes.
    pub column: String,
    /// Codes that mean "no label".
    #[serde(default = "empty_cell")]
    pub unlabelled: Vec<String>,
    /// Who the narrations are attributed to.
    #[serde(default = "dataset")]
    pub annotator: String,
    /// Code → narration text.
    pub names: BTreeMap<String, String>,
    /// Code → taxonomy class key, where the mapping fixes it.
    #[serde(default)]
    pub classes: BTreeMap<String, String>,
}

fn empty_cell() -> Vec<String> {
    vec![String::new()]
}

fn dataset() -> String {
    "dataset".to_owned()
}

/// A run of one code on the device clock, `[start_s, end_s)`.
#[derive(Clone, Debug, PartialEq)]
pub struct LabelRun {
    /// First sample's time, s.
    pub start_s: f64,
    /// The next run's first sample (or one period past the last sample), s.
    pub end_s: f64,
    /// The code.
    pub code: String,
}

impl LabelMap {
    /// Checks the mapping against `taxonomy`; errors name `path` and the key.
    pub fn check(&self, path: &Path, taxonomy: &Taxonomy) -> Result<()> {
        let bad = |message: String| Error::File {
            path: path.to_owned(),
            message,
        };
        if self.names.is_empty() {
            return Err(bad("labels.names: no codes named".into()));
        }
        for (code, class) in &self.classes {
            if !self.names.contains_key(code) {
                return Err(bad(format!(
                    "labels.classes.{code}: the code has no entry in labels.names"
                )));
            }
            if taxonomy.id_of(class).is_none() {
                return Err(bad(format!(
                    "labels.classes.{code}: `{class}` is not a class of taxonomy {}",
                    taxonomy.version()
                )));
            }
        }
        if let Some(code) = self.unlabelled.iter().find(|c| self.names.contains_key(*c)) {
            return Err(bad(format!(
                "labels: `{code}` is both unlabelled and named"
            )));
        }
        Ok(())
    }

    /// Whether `code` is known (named or unlabelled).
    #[must_use]
    pub fn knows(&self, code: &str) -> bool {
        self.names.contains_key(code) || self.unlabelled.iter().any(|c| c == code)
    }

    /// The runs' intervals on the session clock (`to_session` maps device time), the
    /// unlabelled ones left out, numbered from `first_id`.
    pub fn intervals(
        &self,
        runs: &[LabelRun],
        to_session: impl Fn(f64) -> f64,
        taxonomy: &Taxonomy,
        first_id: u64,
    ) -> Vec<AnnotatedInterval> {
        runs.iter()
            .filter_map(|r| self.names.get(&r.code).map(|name| (r, name)))
            .zip(first_id..)
            .map(|((run, name), id)| {
                let (class, review) = if let Some(class) = self.classes.get(&run.code) {
                    (class.clone(), ReviewState::None)
                } else {
                    let m = taxonomy.map_narration(name);
                    let class = taxonomy
                        .class(m.class_id)
                        .unwrap_or_else(|| taxonomy.fallback())
                        .key
                        .clone();
                    let review = if m.needs_review {
                        ReviewState::Flagged
                    } else {
                        ReviewState::None
                    };
                    (class, review)
                };
                AnnotatedInterval {
                    id,
                    interval: Interval::from_secs(to_session(run.start_s), to_session(run.end_s)),
                    narrations: vec![Narration::expert(name.as_str(), self.annotator.as_str())],
                    root: Some(class.clone()),
                    class_key: Some(class),
                    class_override: false,
                    review,
                    note: Some(format!("label code `{}`", run.code)),
                }
            })
            .collect()
    }
}

/// Collects runs of equal codes from the rows in time order.
#[derive(Debug, Default)]
pub struct Runs {
    open: Option<(String, f64)>,
    runs: Vec<LabelRun>,
}

impl Runs {
    /// The row at `t` has `code`.
    pub fn push(&mut self, code: &str, t: f64) {
        match &self.open {
            Some((open, _)) if open == code => {}
            _ => {
                if let Some((open, start)) = self.open.take() {
                    self.runs.push(LabelRun {
                        start_s: start,
                        end_s: t,
                        code: open,
                    });
                }
                self.open = Some((code.to_owned(), t));
            }
        }
    }

    /// The runs, the last one ending at `end_s`.
    #[must_use]
    pub fn finish(mut self, end_s: f64) -> Vec<LabelRun> {
        if let Some((code, start)) = self.open.take() {
            self.runs.push(LabelRun {
                start_s: start,
                end_s,
                code,
            });
        }
        self.runs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map() -> LabelMap {
        toml::from_str(
            "column = \"label\"\nunlabelled = [\"-1\"]\n[names]\n1 = \"walking\"\n\
             7 = \"stand to sit\"\n9 = \"juggling\"\n[classes]\n7 = \"other\"\n",
        )
        .unwrap()
    }

    #[test]
    fn runs_become_touching_intervals_with_their_classes() {
        let mut runs = Runs::default();
        for (i, code) in ["-1", "1", "1", "7", "-1", "9", "9"].iter().enumerate() {
            runs.push(code, i as f64 * 0.5);
        }
        let runs = runs.finish(3.5);
        assert_eq!(runs.len(), 5);
        let taxonomy = Taxonomy::default_v1();
        let out = map().intervals(&runs, |t| t + 10.0, &taxonomy, 1);
        let got: Vec<_> = out
            .iter()
            .map(|iv| {
                (
                    iv.id,
                    iv.interval.start.as_secs_f64(),
                    iv.interval.end.as_secs_f64(),
                    iv.class_key.as_deref().unwrap(),
                    iv.review,
                )
            })
            .collect();
        assert_eq!(
            got,
            vec![
                (1, 10.5, 11.5, "walk", ReviewState::None),
                (2, 11.5, 12.0, "other", ReviewState::None),
                (3, 12.5, 13.5, "other", ReviewState::Flagged),
            ]
        );
        assert_eq!(out[0].narrations[0].author.as_deref(), Some("dataset"));
    }

    #[test]
    fn a_mapping_that_cannot_be_right_is_refused_by_key() {
        let taxonomy = Taxonomy::default_v1();
        let path = Path::new("imu_format.toml");
        assert!(map().check(path, &taxonomy).is_ok());
        let mut m = map();
        m.classes.insert("7".into(), "levitate".into());
        let err = m.check(path, &taxonomy).unwrap_err().to_string();
        assert!(
            err.contains("labels.classes.7") && err.contains("levitate"),
            "{err}"
        );
        let mut m = map();
        m.classes.insert("3".into(), "walk".into());
        let err = m.check(path, &taxonomy).unwrap_err().to_string();
        assert!(err.contains("labels.classes.3"), "{err}");
        let mut m = map();
        m.unlabelled.push("1".into());
        let err = m.check(path, &taxonomy).unwrap_err().to_string();
        assert!(err.contains("both unlabelled and named"), "{err}");
    }
}
