//! `narrated eval tokens`.

use super::results::ResultsFile;
use crate::commands::train::narrator::installed;
use crate::output::Output;
use clap::Args;
use narrated_model::narrator::score::CaptionScores;
use narrated_model::narrator::train::{EvidenceOptions, PartEvidence, TokenEvidence, evidence};
use narrated_model::narrator::{NarratorConfig, RecallKernel};
use narrated_model::split::SplitSpec;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// What a fold's sensor tokens say of its events' classes, before stage 3 is trained.
///
/// Scores the two captioners that need no language model on the split's validation and
/// test events: a linear probe on each event's token histograms (fitted on the training
/// part's classes), and the nearest training caption (the narration of the training
/// event whose tokens are most similar). These are the `token_probe` and `nearest`
/// figures of a `narrated train narrator` report, with the same events, scorers and
/// taxonomy, in a minute instead of hours: a probe well above a run's captions says the
/// tokens carry the class and stage 3 has not learned to say it; a probe as low says the
/// tokens are the limit. Compare tokenizers' outputs on one fold with it.
///
/// Examples:
///   narrated eval tokens --tokens tokens/ --data shards/ --split xs:fold=P03
///   narrated eval tokens --tokens tokens/ --data shards/ --split xs:fold=P01 --results r/P01.json
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct TokensArgs {
    /// A `narrated tokenize` folder (tokens.arrow, tokens.json).
    #[arg(long, value_name = "TOKENS")]
    tokens: PathBuf,
    /// The export (shards) whose `intervals` table holds the narrated intervals.
    #[arg(long, value_name = "SHARDS")]
    data: PathBuf,
    /// xs:fold=ID | xsp:fold=ID (participant or fold-NN).
    #[arg(long)]
    split: String,
    /// Body positions to use, comma-separated (default: every position the tokens have).
    #[arg(long, value_delimiter = ',')]
    positions: Option<Vec<String>>,
    /// The closed-set view's taxonomy, as `train narrator --taxonomy` (default: the export's).
    #[arg(long, value_name = "FILE")]
    taxonomy: Option<PathBuf>,
    /// BERTScore's encoder folder, also the class mapping's fallback (default: the
    /// installed all-MiniLM-L6-v2, as `train narrator`).
    #[arg(long, value_name = "DIR")]
    text_model: Option<PathBuf>,
    /// Most chunks an event reads (stage 3's setting; default: its default).
    #[arg(long)]
    max_chunks: Option<usize>,
    /// Score an evenly spread N of each part's events, as a `--quick` run's report
    /// scores 8 (default: every event, as a default run's report).
    #[arg(long, value_name = "N", default_value_t = 0)]
    events: usize,
    /// Also score the consensus caption of each event's K nearest training events (the
    /// one that agrees most with the others, Devlin et al. 2015), for each K given (0:
    /// none; default: stage 3's number of recalled captions).
    #[arg(long, value_name = "K", value_delimiter = ',')]
    consensus: Option<Vec<usize>>,
    /// How the memory compares histograms, as `train narrator --recall-kernel`:
    /// hellinger (the default) or tf-idf.
    #[arg(long, value_name = "KERNEL", default_value_t = RecallKernel::Hellinger)]
    recall_kernel: RecallKernel,
    /// Compare events mirrored too (left and right positions swapped), as `train
    /// narrator --recall-mirror`.
    #[arg(long)]
    recall_mirror: bool,
    /// The memory's handedness gate (the arms of left-dominant sessions swapped), as
    /// `train narrator --recall-hand`.
    #[arg(long)]
    recall_hand: bool,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    /// Also write a results file (JSON; the test part's figures, else validation's) for
    /// `narrated eval summarize`.
    #[arg(long, value_name = "FILE")]
    results: Option<PathBuf>,
}

impl TokensArgs {
    pub fn run(&self, out: &Output) -> anyhow::Result<()> {
        let defaults = NarratorConfig::default();
        let opts = EvidenceOptions {
            tokens: self.tokens.clone(),
            shards: self.data.clone(),
            split: self.split.parse::<SplitSpec>()?,
            positions: self
                .positions
                .as_ref()
                .map(|p| crate::commands::segment::positions(p))
                .transpose()?,
            taxonomy: self.taxonomy.clone(),
            text_model: installed(self.text_model.as_deref(), "minilm", None)?,
            max_chunks: self.max_chunks.unwrap_or(defaults.max_chunks),
            length_weight: defaults.recall.length_weight,
            kernel: self.recall_kernel,
            mirror: self.recall_mirror,
            hand: self.recall_hand,
            events: self.events,
            consensus: self
                .consensus
                .clone()
                .unwrap_or_else(|| vec![defaults.recall.k])
                .into_iter()
                .filter(|&k| k > 0)
                .collect(),
        };
        let report = evidence(&opts)?;
        if self.json {
            out.json(&report)?;
        } else {
            print(&report, out)?;
        }
        if let Some(path) = &self.results {
            self.results_file(&report).write(path)?;
        }
        Ok(())
    }

    fn results_file(&self, r: &TokenEvidence) -> ResultsFile {
        let inputs = BTreeMap::from([
            ("tokens".to_owned(), self.tokens.display().to_string()),
            ("data".to_owned(), self.data.display().to_string()),
            ("split".to_owned(), r.split.clone()),
        ]);
        let mut file = ResultsFile::new("tokens", inputs, serde_json::json!(r));
        let part = r.test.as_ref().unwrap_or(&r.validation);
        let pct = |v: f64| Some(100.0 * v);
        let probe = part.token_probe.as_ref();
        for (name, value) in [
            ("probe_accuracy", probe.and_then(|p| pct(p.accuracy))),
            ("probe_macro_f1", probe.and_then(|p| pct(p.macro_f1))),
            (
                "probe_macro_f1_present",
                probe.and_then(|p| pct(p.macro_f1_present)),
            ),
        ] {
            file.metrics.insert(name.into(), value);
        }
        insert_scores(&mut file, "nearest", &part.nearest);
        for c in &part.consensus {
            insert_scores(&mut file, &format!("consensus{}", c.k), &c.scores);
        }
        file
    }
}

/// A captioner's closed-set figures and BERTScore as `PREFIX_accuracy`, … (percent).
fn insert_scores(file: &mut ResultsFile, prefix: &str, scores: &CaptionScores) {
    let set = scores.closed_set.as_ref();
    for (name, value) in [
        ("accuracy", set.map(|s| s.accuracy)),
        ("macro_f1", set.map(|s| s.macro_f1)),
        ("macro_f1_present", set.map(|s| s.macro_f1_present)),
        ("bertscore_f1", Some(scores.bertscore_f1)),
    ] {
        file.metrics
            .insert(format!("{prefix}_{name}"), value.map(|v| 100.0 * v));
    }
}

fn print(r: &TokenEvidence, out: &Output) -> anyhow::Result<()> {
    out.heading(&format!(
        "{}: what the tokens say, with no LM ({} training events)",
        r.split, r.training_events
    ))?;
    out.line(
        "part        events  probe acc  probe macro-F1 all/present  \
         nearest acc  nearest macro-F1 all/present  nearest BERTScore-F1",
    )?;
    for (name, part) in [
        ("validation", Some(&r.validation)),
        ("test", r.test.as_ref()),
    ] {
        if let Some(p) = part {
            out.line(&row(name, p))?;
        }
    }
    if !r.arms_swapped.is_empty() {
        out.line(&format!(
            "handedness gate: arms swapped in {}",
            r.arms_swapped.join(", ")
        ))?;
    }
    if !r.validation.consensus.is_empty() {
        out.line("")?;
        out.line(
            "consensus of the k nearest  part        acc    macro-F1 all/present  BERTScore-F1",
        )?;
        for (name, part) in [
            ("validation", Some(&r.validation)),
            ("test", r.test.as_ref()),
        ] {
            for c in part.map_or(&[][..], |p| &p.consensus) {
                let (acc, f1) = caption_figures(&c.scores);
                out.line(&format!(
                    "k = {:<24} {name:<11} {acc:>5}  {f1:>20}  {:>12.3}",
                    c.k, c.scores.bertscore_f1
                ))?;
            }
        }
    }
    Ok(())
}

fn row(name: &str, p: &PartEvidence) -> String {
    let (acc, f1) = figures(
        p.token_probe
            .as_ref()
            .map(|t| (t.accuracy, t.macro_f1, t.macro_f1_present)),
    );
    let (near_acc, near_f1) = caption_figures(&p.nearest);
    format!(
        "{name:<11} {:>6}  {acc:>9}  {f1:>26}  {near_acc:>11}  {near_f1:>28}  {:>20.3}",
        p.events, p.nearest.bertscore_f1
    )
}

/// A captioner's closed-set accuracy and Macro-F1 all/present, as printed.
fn caption_figures(scores: &CaptionScores) -> (String, String) {
    figures(
        scores
            .closed_set
            .as_ref()
            .map(|c| (c.accuracy, c.macro_f1, c.macro_f1_present)),
    )
}

/// Accuracy and Macro-F1 all/present as printed, `-` where there are none.
fn figures(scores: Option<(f64, f64, f64)>) -> (String, String) {
    scores.map_or_else(
        || ("-".to_owned(), "-".to_owned()),
        |(acc, all, present)| (format!("{acc:.3}"), format!("{all:.3}/{present:.3}")),
    )
}
