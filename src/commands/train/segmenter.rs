//! `narrated train segmenter`.

use crate::commands::defaults::{help, set};
use crate::commands::model_data::DeviceArgs;
use crate::output::Output;
use crate::progress::Bars;
use clap::Args;
use narrated_model::segmenter::eval::Scores;
use narrated_model::segmenter::{SegmenterTrainConfig, TrainOptions, TrainReport, train};
use narrated_model::split::SplitSpec;
use std::path::PathBuf;
use std::process::ExitCode;

/// Train stage 2, dense event segmentation over the token timeline (paper Section 3.2).
///
/// Reads stage 1's tokens (a `narrated tokenize` folder) and the expert intervals of the
/// export they came from, cuts every training session into 20 s windows at every chunk
/// offset, and trains event queries matched one to one with each window's intervals
/// (Hungarian; confidence, ℓ1, GIoU and identity losses). Early stopping on validation
/// mAP; the output threshold is then chosen on validation (max F1 at tIoU 0.5) and the
/// test part is scored with it. The run folder holds model.safetensors, a resumable
/// checkpoint, metrics.jsonl, loss_curve.svg, map_curve.svg and report.json.
///
/// Examples:
///   narrated train segmenter --tokens tokens/ --data shards/ --split xs:fold=P03 --out runs/seg
///   narrated train segmenter --tokens tokens/ --data shards/ --split xs:fold=P03 --out runs/seg --resume
///   narrated train segmenter --tokens tokens/ --data shards/ --split none --out runs/seg --quick
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct SegmenterArgs {
    /// A `narrated tokenize` folder (tokens.arrow, tokens.json).
    #[arg(long, value_name = "TOKENS")]
    tokens: PathBuf,
    /// The export (shards) whose `intervals` table holds the expert intervals.
    #[arg(long, value_name = "SHARDS")]
    data: PathBuf,
    /// xs:fold=ID | xsp:fold=ID (participant or fold-NN) | none.
    #[arg(long, default_value = "none")]
    split: String,
    /// Body positions to use, comma-separated (default: every position the tokens have).
    #[arg(long, value_delimiter = ',')]
    positions: Option<Vec<String>>,
    /// Run folder.
    #[arg(long)]
    out: PathBuf,
    /// Continue the run in --out (settings must match; --epochs, --patience and
    /// --patience-steps may change).
    #[arg(long)]
    resume: bool,
    #[command(flatten)]
    settings: SegmenterSettings,
    #[command(flatten)]
    device: DeviceArgs,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

/// A setting that is on or off.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Toggle {
    On,
    Off,
}

/// The settings of a segmenter run (shared by `train segmenter` and
/// `train segmenter-ablation`): the library's defaults, then `--quick`, then every flag.
#[derive(Debug, Args)]
pub struct SegmenterSettings {
    /// A small network for a few epochs (width 64, stride 4 s, at most 6 epochs): tests
    /// and the demo.
    #[arg(long)]
    quick: bool,
    #[arg(long, help = help("Event queries Q.", SegmenterTrainConfig::default().queries))]
    queries: Option<usize>,
    #[arg(long, help = help("Epoch limit.", SegmenterTrainConfig::default().max_epochs))]
    epochs: Option<usize>,
    #[arg(long, help = help("Early-stopping patience, epochs.", SegmenterTrainConfig::default().patience))]
    patience: Option<usize>,
    #[arg(long, help = help("The fewest optimizer steps without a better validation mAP before stopping: the patience is the longer of --patience epochs and this (0: epochs only).", SegmenterTrainConfig::default().patience_steps))]
    patience_steps: Option<usize>,
    #[arg(long, help = help("Windows per batch.", SegmenterTrainConfig::default().batch))]
    batch: Option<usize>,
    #[arg(long, help = help("Learning rate.", SegmenterTrainConfig::default().lr))]
    lr: Option<f64>,
    #[arg(long, help = help("Seed.", SegmenterTrainConfig::default().seed))]
    seed: Option<u64>,
    /// Token augmentations in training: on (the configured probabilities) or off.
    #[arg(long, value_enum, default_value_t = Toggle::On)]
    augment: Toggle,
    /// The auxiliary class head (matched queries predict their interval's taxonomy class).
    #[arg(long, value_enum, default_value_t = Toggle::On)]
    class_head: Toggle,
    /// The dense auxiliary head (every chunk predicts background or its interval's class).
    #[arg(long, value_enum, default_value_t = Toggle::Off)]
    dense_head: Toggle,
    #[arg(long, value_enum, help = help(
        "Anchored event queries refined layer by layer (Deformable DETR's box refinement); \
         off: DETR's free queries.",
        if SegmenterTrainConfig::default().refine { "on" } else { "off" },
    ))]
    refine: Option<Toggle>,
}

impl SegmenterSettings {
    /// The library's defaults, then `--quick`, then every flag given.
    pub fn config(&self) -> SegmenterTrainConfig {
        let defaults = SegmenterTrainConfig::default();
        let mut c = if self.quick {
            defaults.quick()
        } else {
            defaults
        };
        set(&mut c.queries, self.queries);
        set(&mut c.max_epochs, self.epochs);
        set(&mut c.patience, self.patience);
        set(&mut c.patience_steps, self.patience_steps);
        set(&mut c.batch, self.batch);
        set(&mut c.lr, self.lr);
        set(&mut c.seed, self.seed);
        c.class_head = self.class_head == Toggle::On;
        c.dense_head = self.dense_head == Toggle::On;
        if let Some(refine) = self.refine {
            c.refine = refine == Toggle::On;
        }
        if self.augment == Toggle::Off {
            c.augment = narrated_model::segmenter::augment::AugmentConfig::off();
        }
        c
    }

    /// Whether `--quick` was given.
    pub const fn quick(&self) -> bool {
        self.quick
    }
}

impl SegmenterArgs {
    pub fn run(&self, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        let positions = self
            .positions
            .as_ref()
            .map(|p| crate::commands::segment::positions(p))
            .transpose()?;
        let opts = TrainOptions {
            config: self.settings.config(),
            tokens: self.tokens.clone(),
            shards: self.data.clone(),
            split: self.split.parse::<SplitSpec>()?,
            positions,
            out: self.out.clone(),
            resume: self.resume,
            device: self.device.choice()?,
        };
        let report = train(&opts, &Bars::new(quiet))?;
        if self.json {
            out.json(&report)?;
        } else {
            print_report(&report, &self.out, out)?;
        }
        Ok(ExitCode::SUCCESS)
    }
}

fn print_report(r: &TrainReport, run: &std::path::Path, out: &Output) -> anyhow::Result<()> {
    out.heading(&format!(
        "{}: {} epochs (patience {}), best validation mAP {:.1} at epoch {}; threshold {:.3} \
         (chosen on validation, F1 {:.3}) ({:.0} s)",
        run.display(),
        r.epochs,
        r.patience,
        r.best_val_map,
        r.best_epoch,
        r.threshold,
        r.val_f1,
        r.seconds
    ))?;
    out.line(
        "part        sessions  events  proposals   mAP  ranked  R@0.5  boundary (s)  R@0.5 > T_ctx",
    )?;
    for (name, s) in [
        ("validation", Some(&r.validation)),
        ("test", r.test.as_ref()),
    ] {
        if let Some(s) = s {
            out.line(&score_line(name, s))?;
        }
    }
    out.line(
        "post-processing (threshold re-chosen on validation)     val mAP  test mAP  test R@0.5",
    )?;
    for v in &r.postprocessing {
        out.line(&format!(
            "  fusion {:<5}  NMS {:<14} threshold {:.3}  {:>7.1}  {:>8}  {:>10}",
            match (v.fuse, v.fuse_agree > 0.0) {
                (false, _) => "off",
                (true, false) => "on",
                (true, true) => "agree",
            },
            if v.identity_nms {
                "identity-aware"
            } else {
                "plain"
            },
            v.threshold,
            v.validation.map,
            v.test
                .as_ref()
                .map_or_else(|| "-".to_owned(), |t| format!("{:.1}", t.map)),
            v.test
                .as_ref()
                .map_or_else(|| "-".to_owned(), |t| format!("{:.1}", t.recall_05)),
        ))?;
    }
    let t = &r.targets_per_window;
    out.line(&format!(
        "targets per training window: mean {:.1}, p99 {}, max {} ({} windows over the queries)",
        t.mean, t.p99, t.max, t.over_queries
    ))?;
    Ok(())
}

pub fn score_line(name: &str, s: &Scores) -> String {
    let opt = |v: Option<f64>, p: usize| v.map_or_else(|| "-".to_owned(), |v| format!("{v:.p$}"));
    format!(
        "{name:<10} {:>9} {:>7} {:>10} {:>5.1} {:>7.1} {:>6.1} {:>13} {:>9} of {}",
        s.sessions,
        s.n_gt,
        s.n_pred,
        s.map,
        s.map_ranked,
        s.recall_05,
        opt(s.boundary_error_s, 2),
        opt(s.recall_05_long, 1),
        s.n_long
    )
}
