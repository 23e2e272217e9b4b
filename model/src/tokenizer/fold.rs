//! A fold's tokens for the ablations that train on them (stage 2's, stage 3's): the
//! fold's tokenizer, trained on its training part or resumed, and its tokens of the
//! export, both in the ablation's folder and reused when there.
//!
//! Folder names: `OUT/tokenizer-<variant>-<fold>` and `OUT/tokens-<variant>-<fold>`; a
//! tokens folder put there beforehand is used as it is. The Raw tokenizer takes the
//! settings of the run that made the fold's Spectral tokens ([`settings_of`]), so the
//! two differ in the variant only.

use super::tokens::TokensMeta;
use super::{RunConfig, Source, TokenizerConfig, TrainOptions};
use crate::Result;
use crate::nn::DeviceChoice;
use crate::nn::checkpoint::load_json;
use crate::split::SplitSpec;
use narrated_dataset::Progress;
use std::path::{Path, PathBuf};

/// Where an ablation keeps its tokens, and what it tokenizes.
#[derive(Clone, Copy, Debug)]
pub struct FoldTokens<'a> {
    /// The ablation's folder.
    pub out: &'a Path,
    /// The export.
    pub shards: &'a Path,
    /// Device.
    pub device: DeviceChoice,
}

impl FoldTokens<'_> {
    /// The fold's tokenizer with `config` (trained or resumed) and its tokens of the
    /// export: the tokens folder.
    pub fn tokens(
        &self,
        config: &TokenizerConfig,
        fold: &str,
        progress: &dyn Progress,
    ) -> Result<PathBuf> {
        let variant = config.variant.code();
        let run = self.out.join(format!("tokenizer-{variant}-{fold}"));
        let out = self.out.join(format!("tokens-{variant}-{fold}"));
        if out.join("tokens.json").is_file() {
            return Ok(out);
        }
        let source = Source::Shards {
            path: self.shards.to_owned(),
        };
        if !run.join("report.json").is_file() {
            super::train(
                &TrainOptions {
                    config: config.clone(),
                    source: source.clone(),
                    split: SplitSpec::Xs {
                        fold: fold.to_owned(),
                    },
                    out: run.clone(),
                    resume: run.join("config.json").is_file(),
                    device: self.device,
                },
                progress,
            )?;
        }
        super::tokens::write(&run, &source, &out, self.device.resolve()?, progress)?;
        Ok(out)
    }
}

/// The settings `tokens` were made with — those of the run their `tokens.json` names,
/// also when the tokens were put in the ablation's folder beforehand — or `fallback` when
/// that run folder is not at hand (with a warning).
#[must_use]
pub fn settings_of(tokens: &Path, fallback: &TokenizerConfig) -> TokenizerConfig {
    let run = load_json::<TokensMeta>(&tokens.join("tokens.json"))
        .and_then(|meta| load_json::<RunConfig>(&meta.run.join("config.json")));
    match run {
        Ok(run) => run.tokenizer,
        Err(e) => {
            tracing::warn!(
                "{}: the run that made these tokens is not readable ({e}); the Raw \
                 tokenizer gets the ablation's tokenizer settings",
                tokens.display()
            );
            fallback.clone()
        }
    }
}
