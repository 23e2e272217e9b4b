//! `narrated tokenize`.

use crate::commands::model_data::{DataArgs, DeviceArgs};
use crate::output::Output;
use crate::progress::Bars;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

/// Turn IMU streams into motion-token sequences with a trained tokenizer.
///
/// Writes OUT/tokens.arrow — one row per 2 s chunk of every position of every session:
/// session, participant, position, chunk, start_ns, end_ns, token (null where the chunk
/// overlaps a sensor gap), label — and OUT/tokens.json (run, counts, codebook use). The
/// folder appears whole or not at all.
///
/// Examples:
///   narrated tokenize --model runs/tok --data shards/ --out tokens/
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct TokenizeArgs {
    /// A run folder of `narrated train tokenizer`.
    #[arg(long, value_name = "RUN")]
    model: PathBuf,
    #[command(flatten)]
    data: DataArgs,
    /// Output folder (must not exist or be empty).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    device: DeviceArgs,
}

impl TokenizeArgs {
    pub fn run(&self, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        let device = self.device.choice()?.resolve()?;
        let meta = narrated_model::tokenizer::tokens::write(
            &self.model,
            &self.data.source()?,
            &self.out,
            device,
            &Bars::new(quiet),
        )?;
        out.line(&format!(
            "{}: {} tokens ({} masked chunks), {} of {} codes active, perplexity {:.1}",
            self.out.join("tokens.arrow").display(),
            meta.tokens,
            meta.masked,
            meta.active_codes,
            meta.codebook,
            meta.perplexity
        ))?;
        Ok(ExitCode::SUCCESS)
    }
}
