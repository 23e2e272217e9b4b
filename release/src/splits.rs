//! The paper's evaluation protocols as split files (`splits/*.json`), computed from the
//! released tables alone — so `release verify` recomputes them and any drift shows.
//!
//! - **XS** (`xs.json`): leave-one-subject-out, one fold per participant. Validation
//!   participants come from the training ones: ⌈15 %⌉ of them (at least one when two or
//!   more remain), the first by `sha256(fold ‖ participant)` — deterministic, different per
//!   fold, independent of id order.
//! - **XSP** (`xsp.json`): the XS folds, each also holding out one of three position
//!   groups (fold k → group k mod 3) — training and validation see only the other
//!   positions, the test only the held-out ones. The groups interleave the canonical
//!   position order, so each spans trunk, arms and legs on both sides:
//!   `head upper_arm_l forearm_r thigh_l shin_r` · `chest upper_arm_r wrist_l thigh_r
//!   foot_l` · `pelvis forearm_l wrist_r shin_l foot_r`.
//! - **Missing sensor** (`missing_sensor.json`): the XS folds evaluated with only a subset
//!   of positions available (the paper's seven subsets, from one position to all 15); each
//!   subset lists the sessions that carry all of its positions. Models may be trained on
//!   all positions or on the subset only — the paper reports both.
//! - **Held-out classes** (`held_out_classes.json`): the XS folds with every interval of
//!   the held-out classes (default `walk sit jump`; never the fallback) removed from
//!   training and validation, and the test restricted to those classes.
//!
//! Every fold carries its **candidate pool**: the sorted unique normalized descriptions
//! ([`narrated_dataset::normalize_description`]: lower-case, punctuation removed, whitespace
//! collapsed) of the expert narrations of its test intervals.

use crate::export::sha256_hex;
use arrow_array::{Array, ListArray, RecordBatch, StringArray, StructArray};
use narrated_dataset::BodyPosition;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Format tag of split files.
pub const SPLITS_FORMAT: &str = "narrated.splits/1";

/// The paper's held-out classes.
pub const DEFAULT_HELD_OUT: [&str; 3] = ["walk", "sit", "jump"];

/// The paper's missing-sensor subsets.
pub const MISSING_SENSOR_SUBSETS: [(&str, &[BodyPosition]); 7] = [
    ("all", &BodyPosition::ALL),
    ("wrist_r", &[BodyPosition::WristRight]),
    ("thigh_l", &[BodyPosition::ThighLeft]),
    ("head", &[BodyPosition::Head]),
    (
        "head+wrist_r",
        &[BodyPosition::Head, BodyPosition::WristRight],
    ),
    (
        "thigh_l+wrist_r",
        &[BodyPosition::ThighLeft, BodyPosition::WristRight],
    ),
    (
        "head+thigh_l+wrist_r",
        &[
            BodyPosition::Head,
            BodyPosition::ThighLeft,
            BodyPosition::WristRight,
        ],
    ),
];

/// What the splits are computed from (ids already pseudonymized).
#[derive(Clone, Debug, Default)]
pub struct SplitData {
    /// Session → (participant, positions present).
    pub sessions: BTreeMap<String, (String, Vec<String>)>,
    /// Intervals: session, class key, expert narration texts.
    pub intervals: Vec<(String, Option<String>, Vec<String>)>,
}

/// Participants and their sessions.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Part {
    /// Participants, sorted.
    pub participants: Vec<String>,
    /// Their sessions, sorted.
    pub sessions: Vec<String>,
}

/// One fold of a protocol.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Fold {
    /// `fold-00`, ...
    pub name: String,
    /// Training data.
    pub train: Part,
    /// Model selection data (participants disjoint from train and test).
    pub validation: Part,
    /// Test data.
    pub test: Part,
    /// Positions training and validation may use (XSP); absent: all.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub train_positions: Option<Vec<String>>,
    /// Positions the test uses (XSP); absent: all.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub test_positions: Option<Vec<String>>,
    /// Intervals removed from train and validation (held-out classes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub train_intervals_removed: Option<usize>,
    /// Intervals evaluated.
    pub test_intervals: usize,
    /// Unique normalized descriptions of the test intervals, sorted.
    pub candidate_pool: Vec<String>,
}

/// A missing-sensor subset.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Subset {
    /// `head+wrist_r`, ...
    pub name: String,
    /// Its positions.
    pub positions: Vec<String>,
    /// Sessions that carry every one of them.
    pub sessions: Vec<String>,
}

/// One `splits/<protocol>.json`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SplitFile {
    /// Always [`SPLITS_FORMAT`].
    pub format: String,
    /// `xs`, `xsp`, `missing_sensor`, `held_out_classes`.
    pub protocol: String,
    /// What the protocol tests.
    pub description: String,
    /// How candidate-pool descriptions were normalized.
    pub normalization: String,
    /// The folds.
    pub folds: Vec<Fold>,
    /// Missing-sensor subsets.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subsets: Option<Vec<Subset>>,
    /// Held-out class keys.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub held_out_classes: Option<Vec<String>>,
}

const NORMALIZATION: &str = "Unicode lower-case; every character that is neither alphanumeric nor whitespace removed; whitespace runs collapsed to one space; trimmed";

/// The three XSP position groups (see the module docs).
#[must_use]
pub fn position_groups() -> [Vec<String>; 3] {
    let mut g: [Vec<String>; 3] = Default::default();
    for (i, p) in BodyPosition::ALL.iter().enumerate() {
        g[i % 3].push(p.code().to_owned());
    }
    g
}

impl SplitData {
    fn participants(&self) -> BTreeSet<&str> {
        self.sessions.values().map(|(p, _)| p.as_str()).collect()
    }

    fn part(&self, who: &BTreeSet<&str>) -> Part {
        Part {
            participants: who.iter().map(|s| (*s).to_owned()).collect(),
            sessions: self
                .sessions
                .iter()
                .filter(|(_, (p, _))| who.contains(p.as_str()))
                .map(|(s, _)| s.clone())
                .collect(),
        }
    }

    /// Intervals of `sessions` whose class passes `keep`.
    fn intervals_of<'a>(
        &'a self,
        sessions: &'a [String],
        keep: impl Fn(Option<&str>) -> bool + 'a,
    ) -> impl Iterator<Item = &'a (String, Option<String>, Vec<String>)> + 'a {
        self.intervals
            .iter()
            .filter(move |(s, c, _)| sessions.binary_search(s).is_ok() && keep(c.as_deref()))
    }

    /// The XS folds.
    fn xs(&self) -> Vec<Fold> {
        let everyone = self.participants();
        everyone
            .iter()
            .enumerate()
            .map(|(k, test)| {
                let name = format!("fold-{k:02}");
                let mut rest: Vec<&str> = everyone.iter().copied().filter(|p| p != test).collect();
                let n_val = if rest.len() >= 2 {
                    (rest.len() * 15).div_ceil(100).max(1)
                } else {
                    0
                };
                rest.sort_by_cached_key(|p| sha256_hex(format!("{name}\0{p}").as_bytes()));
                let validation: BTreeSet<&str> = rest[..n_val].iter().copied().collect();
                let train: BTreeSet<&str> = rest[n_val..].iter().copied().collect();
                let test_part = self.part(&BTreeSet::from([*test]));
                let (pool, n) = self.pool(&test_part.sessions, |_| true);
                Fold {
                    name,
                    train: self.part(&train),
                    validation: self.part(&validation),
                    test: test_part,
                    train_positions: None,
                    test_positions: None,
                    train_intervals_removed: None,
                    test_intervals: n,
                    candidate_pool: pool,
                }
            })
            .collect()
    }

    fn pool(
        &self,
        sessions: &[String],
        keep: impl Fn(Option<&str>) -> bool,
    ) -> (Vec<String>, usize) {
        let mut n = 0;
        let mut pool = BTreeSet::new();
        for (_, _, texts) in self.intervals_of(sessions, keep) {
            n += 1;
            pool.extend(
                texts
                    .iter()
                    .map(|t| narrated_dataset::normalize_description(t))
                    .filter(|t| !t.is_empty()),
            );
        }
        (pool.into_iter().collect(), n)
    }

    /// Every protocol, in file order.
    #[must_use]
    pub fn build(&self, held_out: &[String]) -> Vec<SplitFile> {
        let file = |protocol: &str, description: &str, folds| SplitFile {
            format: SPLITS_FORMAT.to_owned(),
            protocol: protocol.to_owned(),
            description: description.to_owned(),
            normalization: NORMALIZATION.to_owned(),
            folds,
            subsets: None,
            held_out_classes: None,
        };
        let xs = self.xs();
        let groups = position_groups();
        let xsp = xs
            .iter()
            .enumerate()
            .map(|(k, f)| {
                let test_positions = groups[k % 3].clone();
                Fold {
                    train_positions: Some(
                        BodyPosition::ALL
                            .iter()
                            .map(|p| p.code().to_owned())
                            .filter(|p| !test_positions.contains(p))
                            .collect(),
                    ),
                    test_positions: Some(test_positions),
                    ..f.clone()
                }
            })
            .collect();
        let is_held = |c: Option<&str>| c.is_some_and(|c| held_out.iter().any(|h| h == c));
        let held = xs
            .iter()
            .map(|f| {
                let removed = self
                    .intervals_of(&f.train.sessions, is_held)
                    .chain(self.intervals_of(&f.validation.sessions, is_held))
                    .count();
                let (pool, n) = self.pool(&f.test.sessions, is_held);
                Fold {
                    train_intervals_removed: Some(removed),
                    test_intervals: n,
                    candidate_pool: pool,
                    ..f.clone()
                }
            })
            .collect();
        let subsets = MISSING_SENSOR_SUBSETS
            .iter()
            .map(|(name, positions)| Subset {
                name: (*name).to_owned(),
                positions: positions.iter().map(|p| p.code().to_owned()).collect(),
                sessions: self
                    .sessions
                    .iter()
                    .filter(|(_, (_, have))| {
                        positions.iter().all(|p| have.iter().any(|h| h == p.code()))
                    })
                    .map(|(s, _)| s.clone())
                    .collect(),
            })
            .collect();
        vec![
            file(
                "xs",
                "Cross-subject: leave one participant out per fold; validation participants drawn from the training ones.",
                xs.clone(),
            ),
            file(
                "xsp",
                "Cross-subject-and-position: the XS folds, each also holding out a position group (training sees only train_positions, the test only test_positions).",
                xsp,
            ),
            SplitFile {
                subsets: Some(subsets),
                ..file(
                    "missing_sensor",
                    "Missing-sensor robustness: the XS folds evaluated with only a subset's positions available; train on all positions or on the subset.",
                    xs,
                )
            },
            SplitFile {
                held_out_classes: Some(held_out.to_vec()),
                ..file(
                    "held_out_classes",
                    "Held-out activity classes: the XS folds with every interval of the held-out classes removed from training and validation; the test evaluates only those classes.",
                    held,
                )
            },
        ]
    }
}

impl SplitData {
    /// Reads what the splits need from the released `sessions` and `intervals` tables.
    ///
    /// # Errors
    /// A column is missing or of the wrong type.
    pub fn from_tables(
        sessions: &RecordBatch,
        intervals: Option<&RecordBatch>,
    ) -> crate::Result<Self> {
        let path = Path::new("sessions");
        let ids = super::input::strings(sessions, "session", path)?;
        let who = super::input::strings(sessions, "participant", path)?;
        let positions = list_column(sessions, "positions", path)?;
        let mut out = Self::default();
        for i in 0..sessions.num_rows() {
            let here = positions.value(i);
            let here = here
                .as_any()
                .downcast_ref::<StringArray>()
                .ok_or_else(|| schema_err(path, "positions"))?;
            out.sessions.insert(
                ids.value(i).to_owned(),
                (
                    who.value(i).to_owned(),
                    here.iter().flatten().map(str::to_owned).collect(),
                ),
            );
        }
        let Some(b) = intervals else {
            return Ok(out);
        };
        let path = Path::new("intervals");
        let ids = super::input::strings(b, "session", path)?;
        let class = super::input::strings(b, "class_key", path)?;
        let narrations = list_column(b, "narrations", path)?;
        for i in 0..b.num_rows() {
            let items = narrations.value(i);
            let items = items
                .as_any()
                .downcast_ref::<StructArray>()
                .ok_or_else(|| schema_err(path, "narrations"))?;
            let text = items
                .column_by_name("text")
                .and_then(|c| c.as_any().downcast_ref::<StringArray>())
                .ok_or_else(|| schema_err(path, "narrations.text"))?;
            let source = items
                .column_by_name("source")
                .and_then(|c| c.as_any().downcast_ref::<StringArray>())
                .ok_or_else(|| schema_err(path, "narrations.source"))?;
            let expert = (0..items.len())
                .filter(|&k| source.value(k) == narrated_dataset::NarrationSource::Expert.code())
                .map(|k| text.value(k).to_owned())
                .collect();
            out.intervals.push((
                ids.value(i).to_owned(),
                class.is_valid(i).then(|| class.value(i).to_owned()),
                expert,
            ));
        }
        Ok(out)
    }
}

fn schema_err(path: &Path, column: &str) -> crate::Error {
    crate::Error::Schema {
        path: path.to_owned(),
        detail: format!("column `{column}` is missing or of the wrong type"),
    }
}

fn list_column<'a>(b: &'a RecordBatch, name: &str, path: &Path) -> crate::Result<&'a ListArray> {
    b.column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<ListArray>())
        .ok_or_else(|| schema_err(path, name))
}

/// Independent invariants of a split file against the released sessions: parts are
/// disjoint by participant, every session belongs to its part's participants, XS tests
/// every participant exactly once. Returns the problems (empty when sound).
#[must_use]
pub fn check(file: &SplitFile, data: &SplitData) -> Vec<String> {
    let mut problems = Vec::new();
    let name = &file.protocol;
    for f in &file.folds {
        let parts = [
            ("train", &f.train),
            ("validation", &f.validation),
            ("test", &f.test),
        ];
        for (i, (a, pa)) in parts.iter().enumerate() {
            for (b, pb) in &parts[i + 1..] {
                if let Some(p) = pa.participants.iter().find(|p| pb.participants.contains(p)) {
                    problems.push(format!(
                        "{name} {}: participant {p} in both {a} and {b}",
                        f.name
                    ));
                }
            }
            for s in &pa.sessions {
                match data.sessions.get(s) {
                    None => problems.push(format!("{name} {}: unknown session {s}", f.name)),
                    Some((p, _)) if !pa.participants.contains(p) => problems.push(format!(
                        "{name} {}: session {s} of {p} is not a {a} participant's",
                        f.name
                    )),
                    Some(_) => {}
                }
            }
        }
    }
    if name == "xs" {
        let tested: Vec<&String> = file
            .folds
            .iter()
            .flat_map(|f| &f.test.participants)
            .collect();
        let unique: BTreeSet<&String> = tested.iter().copied().collect();
        let everyone = data.participants();
        if tested.len() != unique.len()
            || unique.len() != everyone.len()
            || !unique.iter().all(|p| everyone.contains(p.as_str()))
        {
            problems.push("xs: folds do not test every participant exactly once".into());
        }
    }
    problems
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(n: usize) -> SplitData {
        let mut d = SplitData::default();
        for i in 0..n {
            let s = format!("s{i}");
            let positions = if i % 2 == 0 {
                vec!["head".into(), "wrist_r".into()]
            } else {
                vec!["thigh_l".into()]
            };
            d.sessions.insert(s.clone(), (format!("p{i}"), positions));
            d.intervals.push((
                s.clone(),
                Some("walk".into()),
                vec![format!("Walking, {i}!")],
            ));
            d.intervals
                .push((s, Some("pour".into()), vec!["pouring  WATER".into()]));
        }
        d
    }

    #[test]
    fn xs_folds_hold_out_each_participant_once_with_disjoint_validation() {
        let d = data(22);
        let files = d.build(&["walk".into()]);
        let xs = &files[0];
        assert_eq!(xs.folds.len(), 22);
        for f in &xs.folds {
            assert_eq!(f.test.participants.len(), 1);
            assert_eq!(f.validation.participants.len(), 4); // ⌈0.15 · 21⌉
            assert_eq!(f.train.participants.len(), 17);
            assert_eq!(f.test_intervals, 2);
        }
        for f in &files {
            assert!(check(f, &d).is_empty(), "{:?}", check(f, &d));
        }
        // Validation differs between folds.
        assert_ne!(xs.folds[0].validation, xs.folds[1].validation);
        // Participants sort as strings: fold 3 tests p11.
        assert_eq!(xs.folds[3].test.participants, vec!["p11".to_owned()]);
        assert_eq!(
            xs.folds[3].candidate_pool,
            vec!["pouring water".to_owned(), "walking 11".to_owned()]
        );
    }

    #[test]
    fn held_out_and_subsets_follow_the_classes_and_positions() {
        let d = data(4);
        let files = d.build(&["walk".into()]);
        let held = &files[3];
        for f in &held.folds {
            assert_eq!(f.test_intervals, 1);
            assert_eq!(f.train_intervals_removed, Some(3));
            assert_eq!(f.candidate_pool.len(), 1);
            assert!(f.candidate_pool[0].starts_with("walking"));
        }
        let subsets = files[2].subsets.as_ref().unwrap();
        let by: BTreeMap<&str, &Subset> = subsets.iter().map(|s| (s.name.as_str(), s)).collect();
        assert_eq!(by["head+wrist_r"].sessions, vec!["s0", "s2"]);
        assert_eq!(by["thigh_l"].sessions, vec!["s1", "s3"]);
        assert!(by["all"].sessions.is_empty());
        let xsp = &files[1];
        let groups = position_groups();
        assert_eq!(groups.iter().map(Vec::len).sum::<usize>(), 15);
        for (k, f) in xsp.folds.iter().enumerate() {
            let test = f.test_positions.as_ref().unwrap();
            assert_eq!(test, &groups[k % 3]);
            assert!(
                f.train_positions
                    .as_ref()
                    .unwrap()
                    .iter()
                    .all(|p| !test.contains(p))
            );
        }
    }

    #[test]
    fn a_leak_is_reported() {
        let d = data(3);
        let mut xs = d.build(&[]).remove(0);
        let leaked = xs.folds[0].test.participants[0].clone();
        xs.folds[0].train.participants.push(leaked);
        let problems = check(&xs, &d);
        assert!(
            problems
                .iter()
                .any(|p| p.contains("in both train and test")),
            "{problems:?}"
        );
    }
}
