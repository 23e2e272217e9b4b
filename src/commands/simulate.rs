//! `narrated simulate`: raw recording sessions with known ground truth.

use crate::output::Output;
use crate::progress::Bars;
use anyhow::Context as _;
use clap::{Args, ValueEnum};
use narrated_dataset::BodyPosition;
use narrated_simulate::imu::Imperfections;
use narrated_simulate::session::{self, Format, Options};
use std::path::PathBuf;
use std::process::ExitCode;

/// Simulate raw recording sessions (15 IMUs, sensor map, session metadata) with known truth.
///
/// Writes one folder per participant — DOT CSV exports and/or an MCAP file, video.mp4 (a
/// stick-figure camera view with sound), audio.wav (a separate recorder), sensors.toml and
/// session.toml — exactly like a lab's raw session, plus truth.json (true clocks, events,
/// paraphrases, narrations, dropped packets) that ingest never reads. Same seed, same bytes.
///
/// Examples:
///   narrated simulate --participants 2 --minutes 5 --seed 7 --out raw/
///   narrated simulate --participants 22 --minutes 60 --format both --out raw/
///   narrated simulate --positions wrist_r,thigh_l,head --minutes 2 --out raw/
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct SimulateArgs {
    /// Number of participants (one session each).
    #[arg(long, default_value_t = 1)]
    participants: usize,
    /// Session length in minutes.
    #[arg(long, default_value_t = 5.0)]
    minutes: f64,
    /// Random seed.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Output folder (one sub-folder per session).
    #[arg(long)]
    out: PathBuf,
    /// Sensor positions: `all` or a comma-separated list of codes (wrist_r, thigh_l, ...).
    #[arg(long, default_value = "all")]
    positions: String,
    /// IMU file format.
    #[arg(long, value_enum, default_value_t = FormatArg::DotCsv)]
    format: FormatArg,
    /// Probability that one sensor of a session fails part-way.
    #[arg(long, default_value_t = 0.15)]
    fail_probability: f64,
    /// Ideal sensors: no noise, bias, misplacement or packet loss.
    #[arg(long)]
    ideal: bool,
    /// Do not render video.mp4.
    #[arg(long)]
    no_video: bool,
    /// Do not synthesize audio (audio.wav and the video's sound track; needs espeak-ng).
    #[arg(long)]
    no_audio: bool,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum FormatArg {
    /// Movella DOT CSV exports.
    DotCsv,
    /// One ROS 2 MCAP file.
    Mcap,
    /// Both.
    Both,
}

impl SimulateArgs {
    pub fn run(&self, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        let positions: Vec<BodyPosition> = if self.positions.trim() == "all" {
            BodyPosition::ALL.to_vec()
        } else {
            self.positions
                .split(',')
                .map(str::parse::<BodyPosition>)
                .collect::<Result<_, _>>()
                .context("--positions")?
        };
        let opts = Options {
            participants: self.participants,
            minutes: self.minutes,
            seed: self.seed,
            positions,
            format: match self.format {
                FormatArg::DotCsv => Format::DotCsv,
                FormatArg::Mcap => Format::Mcap,
                FormatArg::Both => Format::Both,
            },
            imperfections: if self.ideal {
                Imperfections::ideal()
            } else {
                Imperfections::realistic()
            },
            fail_probability: self.fail_probability,
            audio: !self.no_audio,
            video: !self.no_video,
        };
        let dirs = session::simulate(&opts, &self.out, &Bars::new(quiet))?;
        for d in dirs {
            out.line(&d.display().to_string())?;
        }
        Ok(ExitCode::SUCCESS)
    }
}
