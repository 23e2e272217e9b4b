//! `narrated train`: the ActNarrator stages, one subcommand each.

mod ablate;
mod baseline;
mod grid;
pub(crate) mod narrator;
mod narrator_ablation;
mod segmenter;
mod segmenter_ablation;
mod tokenizer;

use crate::output::Output;
use clap::{Args, Subcommand};
use std::process::ExitCode;

/// Train ActNarrator's stages on exported shards (or UEA archives).
#[derive(Debug, Args)]
pub struct TrainArgs {
    #[command(subcommand)]
    stage: Stage,
}

#[derive(Debug, Subcommand)]
enum Stage {
    /// Stage 1: the Spectral VQ-VAE IMU tokenizer (2 s chunks → K motion tokens).
    Tokenizer(tokenizer::TokenizerArgs),
    /// The tokenizer ablation grid (views × codebook sizes × chunk lengths) as a table.
    TokenizerAblation(ablate::AblateArgs),
    /// Stage 2: dense event segmentation over the token timeline (event queries, Hungarian
    /// matching, identity embeddings).
    Segmenter(segmenter::SegmenterArgs),
    /// The sliding-window segmentation baseline (a classifier on 2 s windows of tokens).
    SegmenterBaseline(baseline::BaselineArgs),
    /// The stage-2 ablation over XS folds and seeds (paper Table 4's segmentation rows).
    SegmenterAblation(segmenter_ablation::SegmenterAblationArgs),
    /// Stage 3: a Q-Former into the frozen language model that captions each event.
    Narrator(narrator::NarratorArgs),
    /// The stage-3 ablation over XS folds and seeds (paper Tables 4–5's bridge and token
    /// rows).
    NarratorAblation(narrator_ablation::NarratorAblationArgs),
}

impl TrainArgs {
    pub fn run(&self, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        match &self.stage {
            Stage::Tokenizer(a) => a.run(quiet, out),
            Stage::TokenizerAblation(a) => a.run(quiet, out),
            Stage::Segmenter(a) => a.run(quiet, out),
            Stage::SegmenterBaseline(a) => a.run(quiet, out),
            Stage::SegmenterAblation(a) => a.run(quiet, out),
            Stage::Narrator(a) => a.run(quiet, out),
            Stage::NarratorAblation(a) => a.run(quiet, out),
        }
    }
}
