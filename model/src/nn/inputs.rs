//! What a run was trained on, by content: the digests of its tokens and of its export,
//! recorded in `config.json` beside their paths. Resuming compares the digests, so a run
//! folder, its tokens or its export may move (another working directory, another disk)
//! and the run still resumes, while different data under the same path is refused.

use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Content digests of a run's inputs (lower-case hex sha256).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Inputs {
    /// Of `TOKENS/tokens.arrow`.
    pub tokens_sha256: String,
    /// Of `SHARDS/index.json`, which lists every shard table with its own sha256.
    pub shards_sha256: String,
}

/// An export's digest: the sha256 of its `index.json` (which lists every shard table
/// with its own sha256, so it names the whole export).
pub fn export_digest(shards: &Path) -> Result<String> {
    Ok(narrated_release::sha256_hex(&fs_err::read(
        shards.join("index.json"),
    )?))
}

/// For a reader of finished runs (the benchmark): the run whose `config` records export
/// digest `saved` was trained on the export with digest `expected`. A run saved before
/// digests were recorded (`saved` empty) cannot be checked, and says how to record it.
pub fn check_export(config: &Path, saved: &str, expected: &str) -> Result<()> {
    if saved == expected {
        return Ok(());
    }
    Err(Error::Model {
        path: config.to_owned(),
        message: if saved.is_empty() {
            "saved before runs recorded their export's digest, so which export it was \
             trained on cannot be checked: run the command that trained it again (a finished \
             run resumes without training and records it)"
                .into()
        } else {
            format!("trained on another export (index.json sha256 {saved}, this one's {expected})")
        },
    })
}

impl Inputs {
    /// The digests of a tokens folder and an export.
    pub fn of(tokens: &Path, shards: &Path) -> Result<Self> {
        Ok(Self {
            tokens_sha256: narrated_release::sha256_hex(&fs_err::read(
                tokens.join("tokens.arrow"),
            )?),
            shards_sha256: export_digest(shards)?,
        })
    }

    /// For a resume's check (`saved` from the run folder, `new` from the command): `true`
    /// when both name the same content, so their paths need not agree. A run saved before
    /// digests were recorded takes the new ones and is judged by its paths, as it was.
    pub fn same_content(saved: &mut Self, new: &Self) -> bool {
        if *saved == Self::default() {
            saved.clone_from(new);
            return false;
        }
        saved == new
    }
}

/// `run::open`'s relax for a run's inputs: where `saved` and `new` name the same content,
/// each saved path takes the new one (the data moved), so only content is compared.
pub fn follow_moves(saved: &mut Inputs, new: &Inputs, paths: [(&mut PathBuf, &PathBuf); 2]) {
    if Inputs::same_content(saved, new) {
        for (old, moved) in paths {
            old.clone_from(moved);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Inputs;

    #[test]
    fn digests_decide_and_old_runs_keep_their_paths() {
        let a = Inputs {
            tokens_sha256: "aa".into(),
            shards_sha256: "bb".into(),
        };
        let mut saved = a.clone();
        assert!(Inputs::same_content(&mut saved, &a));
        let other = Inputs {
            tokens_sha256: "cc".into(),
            ..a.clone()
        };
        assert!(!Inputs::same_content(&mut saved, &other));
        assert_eq!(
            saved, a,
            "a mismatch is left for the settings check to refuse"
        );
        let mut legacy = Inputs::default();
        assert!(!Inputs::same_content(&mut legacy, &a));
        assert_eq!(legacy, a);
    }
}
