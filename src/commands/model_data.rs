//! Options shared by the model commands: where chunks come from and where tensors run.

use clap::Args;
use narrated_model::nn::DeviceChoice;
use narrated_model::tokenizer::Source;
use std::path::PathBuf;

/// `--data` and the options a UEA archive needs.
#[derive(Debug, Args)]
pub struct DataArgs {
    /// Exported shards (a folder with index.json), or a UEA/sktime `.ts` file whose first
    /// three dimensions are acceleration and the next three (if any) gyroscope.
    #[arg(long, value_name = "SHARDS|FILE.ts")]
    pub data: PathBuf,
    /// Sampling rate of a `.ts` file, Hz (the format does not store it).
    #[arg(long, value_name = "HZ")]
    pub ts_rate: Option<f64>,
    /// Body position a `.ts` file was recorded at.
    #[arg(long, default_value = "wrist_r")]
    pub ts_position: String,
}

impl DataArgs {
    pub fn source(&self) -> anyhow::Result<Source> {
        source_of(&self.data, self.ts_rate, &self.ts_position)
    }
}

/// The source for `path`: a `.ts` file needs its rate.
pub fn source_of(
    path: &std::path::Path,
    rate: Option<f64>,
    position: &str,
) -> anyhow::Result<Source> {
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("ts"))
    {
        let rate_hz = rate.ok_or_else(|| {
            anyhow::anyhow!(
                "{}: a .ts file needs --ts-rate (its sampling rate in Hz)",
                path.display()
            )
        })?;
        position
            .parse::<narrated_dataset::BodyPosition>()
            .map_err(|e| anyhow::anyhow!("--ts-position: {e}"))?;
        return Ok(Source::Uea {
            paths: vec![path.to_owned()],
            rate_hz,
            position: position.to_owned(),
        });
    }
    if !path.join("index.json").is_file() {
        anyhow::bail!(
            "{}: neither a shards folder (no index.json; see `narrated export`) nor a .ts file",
            path.display()
        );
    }
    Ok(Source::Shards {
        path: path.to_owned(),
    })
}

/// `--device` and `--threads`.
#[derive(Debug, Args)]
pub struct DeviceArgs {
    /// Where tensors run: auto (CUDA when libtorch has it), cpu, cuda or cuda:N.
    #[arg(long, default_value = "auto")]
    pub device: String,
    /// CPU threads for libtorch kernels (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
}

impl DeviceArgs {
    pub fn choice(&self) -> anyhow::Result<DeviceChoice> {
        narrated_model::nn::device::set_threads(self.threads);
        Ok(self.device.parse()?)
    }
}
