//! `--split`: which sessions (and positions) a model trains, selects and is tested on,
//! with the paper's protocols computed by the dataset crate's split builder — the same
//! folds a release writes to `splits/*.json`.
//!
//! - `xs:fold=P03` — leave-one-subject-out, P03 held out (also `xs:fold=fold-03`);
//! - `xsp:fold=P03` — the same subjects, and one position group held out for the test;
//! - `test=PATH` — a separate test source (UEA archives ship TRAIN and TEST files);
//!   validation is then ⌈15 %⌉ of the training sessions, the first by sha256 of the id;
//! - `none` — everything trains, validation as for `test=`, no test.

use crate::{Error, Result};
use narrated_release::export::sha256_hex;
use narrated_release::splits::SplitData;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::str::FromStr;

/// A parsed `--split`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "protocol", rename_all = "snake_case")]
pub enum SplitSpec {
    /// Leave one subject out.
    Xs {
        /// Participant id or fold name.
        fold: String,
    },
    /// Leave one subject and one position group out.
    Xsp {
        /// Participant id or fold name.
        fold: String,
    },
    /// A separate test source.
    Test {
        /// Its path.
        path: PathBuf,
    },
    /// No test.
    None,
}

impl FromStr for SplitSpec {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        let bad = || {
            Error::Invalid(format!(
                "--split `{s}`: expected xs:fold=ID, xsp:fold=ID, test=PATH or none"
            ))
        };
        if s == "none" {
            return Ok(Self::None);
        }
        if let Some(p) = s.strip_prefix("test=") {
            return Ok(Self::Test { path: p.into() });
        }
        let (protocol, rest) = s.split_once(':').ok_or_else(bad)?;
        let fold = rest.strip_prefix("fold=").ok_or_else(bad)?.to_owned();
        match protocol {
            "xs" => Ok(Self::Xs { fold }),
            "xsp" => Ok(Self::Xsp { fold }),
            _ => Err(bad()),
        }
    }
}

impl std::fmt::Display for SplitSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Xs { fold } => write!(f, "xs:fold={fold}"),
            Self::Xsp { fold } => write!(f, "xsp:fold={fold}"),
            Self::Test { path } => write!(f, "test={}", path.display()),
            Self::None => f.write_str("none"),
        }
    }
}

/// The sessions and positions of each part.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SplitParts {
    /// Fold name (`fold-03`), where the protocol has folds.
    pub fold: Option<String>,
    /// Training sessions.
    pub train: BTreeSet<String>,
    /// Validation sessions.
    pub validation: BTreeSet<String>,
    /// Test sessions (empty for `test=` and `none`: the test is another source).
    pub test: BTreeSet<String>,
    /// Positions training and validation may use; `None`: all.
    pub train_positions: Option<BTreeSet<String>>,
    /// Positions the test uses; `None`: all.
    pub test_positions: Option<BTreeSet<String>>,
}

impl SplitParts {
    /// Whether a chunk of `session` at `position` trains.
    #[must_use]
    pub fn trains(&self, session: &str, position: &str) -> bool {
        self.train.contains(session) && allowed(self.train_positions.as_ref(), position)
    }

    /// Whether it validates.
    #[must_use]
    pub fn validates(&self, session: &str, position: &str) -> bool {
        self.validation.contains(session) && allowed(self.train_positions.as_ref(), position)
    }

    /// Whether it tests.
    #[must_use]
    pub fn tests(&self, session: &str, position: &str) -> bool {
        self.test.contains(session) && allowed(self.test_positions.as_ref(), position)
    }
}

fn allowed(set: Option<&BTreeSet<String>>, position: &str) -> bool {
    set.is_none_or(|s| s.contains(position))
}

/// Resolves `spec` over `participants` (session → participant).
pub fn resolve(spec: &SplitSpec, participants: &BTreeMap<String, String>) -> Result<SplitParts> {
    let (fold, protocol) = match spec {
        SplitSpec::Xs { fold } => (fold, "xs"),
        SplitSpec::Xsp { fold } => (fold, "xsp"),
        SplitSpec::Test { .. } | SplitSpec::None => {
            let all: Vec<&String> = participants.keys().collect();
            let (validation, train) = hold_out_validation(&all);
            return Ok(SplitParts {
                train,
                validation,
                ..SplitParts::default()
            });
        }
    };
    let data = SplitData {
        sessions: participants
            .iter()
            .map(|(s, p)| (s.clone(), (p.clone(), Vec::new())))
            .collect(),
        intervals: Vec::new(),
    };
    let files = data.build(&[]);
    let file = files
        .iter()
        .find(|f| f.protocol == protocol)
        .ok_or_else(|| Error::Invalid(format!("no {protocol} protocol")))?;
    let f = file
        .folds
        .iter()
        .find(|f| &f.name == fold || f.test.participants.iter().any(|p| p == fold))
        .ok_or_else(|| {
            Error::Invalid(format!(
                "--split {spec}: no fold `{fold}`; participants are {}",
                file.folds
                    .iter()
                    .flat_map(|f| f.test.participants.clone())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })?;
    Ok(SplitParts {
        fold: Some(f.name.clone()),
        train: f.train.sessions.iter().cloned().collect(),
        validation: f.validation.sessions.iter().cloned().collect(),
        test: f.test.sessions.iter().cloned().collect(),
        train_positions: f.train_positions.clone().map(|v| v.into_iter().collect()),
        test_positions: f.test_positions.clone().map(|v| v.into_iter().collect()),
    })
}

/// ⌈15 %⌉ of `sessions` (at least one of two or more) for validation, by sha256 order.
#[must_use]
pub fn hold_out_validation(sessions: &[&String]) -> (BTreeSet<String>, BTreeSet<String>) {
    let mut order: Vec<&String> = sessions.to_vec();
    order.sort_by_cached_key(|s| sha256_hex(format!("validation\0{s}").as_bytes()));
    let n_val = if order.len() >= 2 {
        (order.len() * 15).div_ceil(100).max(1)
    } else {
        0
    };
    (
        order[..n_val].iter().map(|s| (*s).clone()).collect(),
        order[n_val..].iter().map(|s| (*s).clone()).collect(),
    )
}
