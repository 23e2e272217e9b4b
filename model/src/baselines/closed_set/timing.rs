//! `RUN/timing.json`: the wall time a closed-set run has cost, summed over every process
//! that worked on it, kept apart from `metrics.jsonl` and `report.json` because those
//! files' bytes must not depend on the machine's speed (a resumed run ends in the same
//! bytes as one that never stopped).
//!
//! The trainer rewrites the file after every epoch and once more after the final scoring,
//! so a process killed mid-run leaves its time up to its last finished epoch, and the
//! process that resumes adds its own. A run scored again (its `report.json` removed, no
//! epoch left to train) adds the seconds of that scoring.

use crate::Result;
use crate::nn::checkpoint::{load_json, save_json};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The file's content.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Wall seconds spent on the run, over all its processes.
    pub seconds: f64,
    /// libtorch's intra-op thread count in the last process that worked on it.
    pub threads: i32,
}

impl Timing {
    /// Reads `RUN/timing.json`; `None` when the run has none (or an unreadable one).
    #[must_use]
    pub fn read(run: &Path) -> Option<Self> {
        load_json(&path(run)).ok()
    }
}

fn path(run: &Path) -> PathBuf {
    run.join("timing.json")
}

/// This process's clock on a run: the seconds earlier processes recorded plus its own.
pub(super) struct Stopwatch {
    before: f64,
    started: Instant,
}

impl Stopwatch {
    /// Starts counting; `resumed`: the run already has trained epochs, whose processes'
    /// time is carried on (a fresh run starts at zero whatever the folder held).
    pub(super) fn start(run: &Path, resumed: bool) -> Self {
        let before = if resumed {
            Timing::read(run).map_or(0.0, |t| t.seconds)
        } else {
            0.0
        };
        Stopwatch {
            before,
            started: Instant::now(),
        }
    }

    /// Writes the file as of now.
    pub(super) fn save(&self, run: &Path) -> Result<()> {
        save_json(
            &path(run),
            &Timing {
                seconds: self.before + self.started.elapsed().as_secs_f64(),
                threads: tch::get_num_threads(),
            },
        )
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_resumed_run_adds_its_time_and_a_fresh_one_starts_at_zero() {
        let dir = tempfile::tempdir().unwrap();
        let earlier = Timing {
            seconds: 100.0,
            threads: 2,
        };
        fs_err::write(
            dir.path().join("timing.json"),
            serde_json::to_vec(&earlier).unwrap(),
        )
        .unwrap();
        let resumed = Stopwatch::start(dir.path(), true);
        resumed.save(dir.path()).unwrap();
        let t = Timing::read(dir.path()).unwrap();
        assert!(t.seconds >= 100.0 && t.seconds < 110.0, "{t:?}");
        assert_eq!(t.threads, tch::get_num_threads());
        let fresh = Stopwatch::start(dir.path(), false);
        fresh.save(dir.path()).unwrap();
        assert!(Timing::read(dir.path()).unwrap().seconds < 10.0);
        assert_eq!(Timing::read(&dir.path().join("none")), None);
    }
}
