//! Typed settings from an optional TOML file; command-line flags override them where the
//! commands read them (one place per setting: `flag.or(settings.x)`).

use anyhow::Context as _;
use narrated_eval::metrics::detection::DEFAULT_TIOU;
use narrated_eval::metrics::qa::DEFAULT_TIME_TOLERANCE_S;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Everything a settings file may say. Unknown keys are errors, so typos are caught.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Settings {
    /// Taxonomy file to use instead of the bundled default.
    pub taxonomy: Option<PathBuf>,
    /// Metric settings.
    pub eval: EvalSettings,
    /// Transcription settings.
    pub transcribe: TranscribeSettings,
    /// Annotation UI settings.
    pub annotate: AnnotateSettings,
}

/// `[annotate]` settings.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AnnotateSettings {
    /// A keymap file (`[keys] action = "key"`).
    pub keymap: Option<PathBuf>,
}

/// `[transcribe]` settings.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TranscribeSettings {
    /// A Whisper model to use instead of the bundled tiny.en: a CTranslate2 folder or a
    /// whisper.cpp ggml file.
    pub model: Option<PathBuf>,
    /// The engine (`ct2` or `whispercpp`; default: the one the model is for, else ct2).
    pub engine: Option<narrated_transcribe::decode::Engine>,
}

/// `[eval]` settings.
#[derive(Clone, Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalSettings {
    /// tIoU thresholds for detection.
    pub tiou: Vec<f64>,
    /// Time tolerance of time-localization QA answers, seconds.
    pub time_tolerance_s: f64,
    /// Bootstrap resamples (0 = no confidence interval).
    pub bootstrap: usize,
    /// Bootstrap confidence level.
    pub confidence: f64,
    /// Bootstrap seed.
    pub seed: u64,
}

impl Default for EvalSettings {
    fn default() -> Self {
        Self {
            tiou: DEFAULT_TIOU.to_vec(),
            time_tolerance_s: DEFAULT_TIME_TOLERANCE_S,
            bootstrap: 0,
            confidence: 0.95,
            seed: 0,
        }
    }
}

impl Settings {
    /// Reads `path`, or the defaults when no file is given. Relative paths inside the file
    /// are resolved against the file's folder.
    pub fn load(path: Option<&Path>) -> anyhow::Result<Self> {
        let Some(path) = path else {
            return Ok(Self::default());
        };
        let text = fs_err::read_to_string(path)?;
        let mut settings: Settings = toml::from_str(&text)
            .with_context(|| format!("invalid settings file {}", path.display()))?;
        if let Some(dir) = path.parent() {
            if let Some(t) = &settings.taxonomy {
                settings.taxonomy = Some(dir.join(t));
            }
            if let Some(m) = &settings.transcribe.model {
                settings.transcribe.model = Some(dir.join(m));
            }
            if let Some(k) = &settings.annotate.keymap {
                settings.annotate.keymap = Some(dir.join(k));
            }
        }
        Ok(settings)
    }

    /// The taxonomy in force: `flag`, else the settings file's, else the bundled default.
    pub fn taxonomy(&self, flag: Option<&Path>) -> anyhow::Result<narrated_dataset::Taxonomy> {
        match flag.or(self.taxonomy.as_deref()) {
            Some(p) => Ok(narrated_dataset::Taxonomy::load(p)?),
            None => Ok(narrated_dataset::Taxonomy::default_v1()),
        }
    }
}
