//! The results file: one metric run, machine-readable, from which tables are generated.

use narrated_eval::metrics::uncertainty::{ConfidenceInterval, bootstrap_ci};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Format tag of results files.
pub const RESULTS_FORMAT: &str = "narrated.results/1";

#[derive(Debug, Serialize, Deserialize)]
pub struct ResultsFile {
    /// Always [`RESULTS_FORMAT`].
    pub format: String,
    /// Which task produced it (`detection`, `classes`, ...).
    pub task: String,
    /// Tool and version.
    pub tool: String,
    /// Input files and parameters.
    pub inputs: BTreeMap<String, String>,
    /// Headline metrics on their reporting scale (`null` when undefined).
    pub metrics: BTreeMap<String, Option<f64>>,
    /// Bootstrap intervals of some metrics.
    #[serde(default)]
    pub ci: BTreeMap<String, ConfidenceInterval>,
    /// The full report.
    pub details: serde_json::Value,
}

impl ResultsFile {
    pub fn new(task: &str, inputs: BTreeMap<String, String>, details: serde_json::Value) -> Self {
        Self {
            format: RESULTS_FORMAT.to_owned(),
            task: task.to_owned(),
            tool: format!("narrated {}", env!("CARGO_PKG_VERSION")),
            inputs,
            metrics: BTreeMap::new(),
            ci: BTreeMap::new(),
            details,
        }
    }

    pub fn write(&self, path: &Path) -> anyhow::Result<()> {
        let mut bytes = serde_json::to_vec_pretty(self)?;
        bytes.push(b'\n');
        narrated_dataset::write_atomic(path, &bytes)?;
        Ok(())
    }
}

/// Bootstrap settings resolved from flags and settings.
pub struct Bootstrap {
    pub resamples: usize,
    pub level: f64,
    pub seed: u64,
}

impl Bootstrap {
    pub fn resolve(
        flag_n: Option<usize>,
        flag_seed: Option<u64>,
        s: &crate::settings::EvalSettings,
    ) -> Self {
        Self {
            resamples: flag_n.unwrap_or(s.bootstrap),
            level: s.confidence,
            seed: flag_seed.unwrap_or(s.seed),
        }
    }

    /// Runs a bootstrap over `n` units with a progress bar; `None` when disabled.
    pub fn interval(
        &self,
        label: &str,
        n: usize,
        statistic: impl Fn(&[usize]) -> f64,
    ) -> Option<ConfidenceInterval> {
        if self.resamples == 0 {
            return None;
        }
        let bars = crate::progress::Bars::new(false);
        narrated_dataset::Progress::start(&bars, label, Some(self.resamples as u64));
        let ci = bootstrap_ci(n, self.resamples, self.level, self.seed, |idx| {
            narrated_dataset::Progress::advance(&bars, 1);
            statistic(idx)
        });
        narrated_dataset::Progress::finish(&bars);
        ci
    }
}

pub fn describe_ci(ci: Option<&ConfidenceInterval>, scale: f64) -> String {
    ci.map_or_else(String::new, |c| {
        format!(
            "  [{:.0}% CI {:.2}–{:.2}]",
            100.0 * c.level,
            scale * c.low,
            scale * c.high
        )
    })
}
