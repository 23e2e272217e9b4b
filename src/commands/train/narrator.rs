//! `narrated train narrator`.

use crate::commands::defaults::{help, set};
use crate::commands::model_data::DeviceArgs;
use crate::output::Output;
use crate::progress::Bars;
use anyhow::Context;
use clap::Args;
use narrated_model::narrator::joint::JointOptions;
use narrated_model::narrator::train::{TrainOptions, TrainReport, train};
use narrated_model::narrator::{
    BridgeInit, CaptionEnd, Decoding, NarratorConfig, PromptLayout, QFormerForm, RecallKernel,
    RecallNarrations,
};
use narrated_model::segmenter::config::SegmenterTrainConfig;
use narrated_model::split::SplitSpec;
use narrated_weights::registry;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Train stage 3: a Q-Former into a frozen language model that captions each event
/// (paper Section 3.3).
///
/// Reads stage 1's tokens and the narrated expert intervals of the export they came
/// from. Each interval's sensor tokens pass through the Q-Former into the LM's embedding
/// space, followed by the paper's header ("Describe the activity between s and e seconds
/// using IMU evidence from ..."); the Q-Former and its bridge learn by next-token
/// prediction on one of the interval's narrations per step, the LM stays frozen. Early
/// stopping on the validation BERTScore-F1 of greedy captions; the test part is then
/// captioned and scored. The run folder holds model.safetensors, a resumable checkpoint,
/// metrics.jsonl, loss_curve.svg, bertscore_curve.svg, report.json and captions.jsonl.
///
/// With --joint (--joint RUN: starting from that trained segmenter), stage 2 trains in
/// the same steps: the paper's full objective, the segmenter's losses on a
/// batch of windows plus the caption loss (weighted by --caption-weight), the Q-Former
/// reading the segmenter's encoder so that captions train it too. The run then also
/// holds segmenter/, the jointly trained segmenter's own run folder, and `narrated
/// narrate --model RUN` uses both.
///
/// The LM defaults to the installed SmolLM2-135M-Instruct (`narrated models install
/// smollm2`), BERTScore's encoder to all-MiniLM-L6-v2 (`narrated models install minilm`).
///
/// Examples:
///   narrated train narrator --tokens tokens/ --data shards/ --split xs:fold=P03 --out runs/cap
///   narrated train narrator --tokens tokens/ --data shards/ --split xs:fold=P03 --out runs/cap --resume
///   narrated train narrator --tokens tokens/ --data shards/ --split xs:fold=P03 --out runs/cap \
///       --qformer preserve --lm other-llama.gguf
///   narrated train narrator --tokens tokens/ --data shards/ --split xs:fold=P03 --out runs/model \
///       --joint runs/seg
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct NarratorArgs {
    /// A `narrated tokenize` folder (tokens.arrow, tokens.json).
    #[arg(long, value_name = "TOKENS")]
    tokens: PathBuf,
    /// The export (shards) whose `intervals` table holds the narrated intervals.
    #[arg(long, value_name = "SHARDS")]
    data: PathBuf,
    /// xs:fold=ID | xsp:fold=ID (participant or fold-NN) | none.
    #[arg(long, default_value = "none")]
    split: String,
    /// Body positions to use, comma-separated (default: every position the tokens have).
    #[arg(long, value_delimiter = ',')]
    positions: Option<Vec<String>>,
    #[command(flatten)]
    models: NarratorModels,
    /// Run folder.
    #[arg(long)]
    out: PathBuf,
    /// Continue the run in --out (settings must match; --epochs and --patience may change).
    #[arg(long)]
    resume: bool,
    #[command(flatten)]
    settings: NarratorSettings,
    #[arg(long, help = help("Seed.", NarratorConfig::default().seed))]
    seed: Option<u64>,
    /// Train stage 2 jointly: from this `narrated train segmenter` run (its settings and
    /// weights), or, with no RUN, from fresh weights with stage 2's default settings
    /// (the --quick ones with --quick).
    #[arg(long, value_name = "RUN", num_args = 0..=1)]
    #[allow(clippy::option_option)]
    // clap's form of a flag whose value is optional: absent, bare, or RUN
    joint: Option<Option<PathBuf>>,
    /// Classes to hold out (the held-out-classes protocol; the paper's: walk,sit,jump):
    /// their intervals leave the training and validation sessions, and the test report
    /// adds held-out accuracy and Macro-F1 of the captions' classes.
    #[arg(long, value_delimiter = ',', value_name = "CLASS")]
    held_out: Vec<String>,
    /// The taxonomy the closed-set view maps captions with: the export's classes with
    /// synonyms of its own (UCI HAPT's names: examples/hapt/taxonomy.toml); default: the
    /// export's. Recorded in the run, and `narrate` reads it unless given another.
    #[arg(long, value_name = "FILE")]
    taxonomy: Option<PathBuf>,
    #[arg(long, help = help("The caption loss's weight beside stage 2's terms (λcap) when joint.", 1.0))]
    caption_weight: Option<f64>,
    #[command(flatten)]
    device: DeviceArgs,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

/// The frozen LM and BERTScore's encoder, by path or installed.
#[derive(Debug, Args)]
pub struct NarratorModels {
    /// The frozen LM, a llama-architecture GGUF file (default: the installed SmolLM2).
    #[arg(long, value_name = "FILE")]
    lm: Option<PathBuf>,
    /// BERTScore's encoder folder (default: the installed all-MiniLM-L6-v2).
    #[arg(long, value_name = "DIR")]
    text_model: Option<PathBuf>,
}

impl NarratorModels {
    /// The LM's file: the one given, or the installed SmolLM2.
    pub fn lm(&self) -> anyhow::Result<PathBuf> {
        installed(
            self.lm.as_deref(),
            "smollm2",
            Some("SmolLM2-135M-Instruct.Q4_1.gguf"),
        )
    }

    /// BERTScore's encoder folder: the one given, or the installed MiniLM.
    pub fn text_model(&self) -> anyhow::Result<PathBuf> {
        installed(self.text_model.as_deref(), "minilm", None)
    }
}

/// Stage 3's training settings on the command line (the seed apart).
#[derive(Debug, Args)]
#[allow(clippy::struct_excessive_bools)] // independent on/off flags, as clap spells them
pub struct NarratorSettings {
    /// Two epochs of 16 events, 6 validation events: tests and the demo.
    #[arg(long)]
    pub quick: bool,
    #[arg(long, help = help("Q-Former form: preserve (one semantic token per sensor token, the paper's), queries (learned queries, BLIP-2's), or the ablation's weaker bridges mean (each position's chunks averaged) and attention (each position's chunks pooled by one learned query).", NarratorConfig::default().form))]
    qformer: Option<QFormerForm>,
    #[arg(long, help = help("Learned queries of --qformer queries.", NarratorConfig::default().queries))]
    queries: Option<usize>,
    #[arg(long, help = help("Prompt layout: paper (semantic tokens, then the header with the interval and the positions) or positions-first (the positions, the semantic tokens, the interval: the shared start runs once per batch).", NarratorConfig::default().prompt))]
    prompt: Option<PromptLayout>,
    #[arg(long, help = help("Token that ends a caption: turn (the chat template's end of turn, for an instruction-tuned LM) or eos (end of sequence, for a base LM such as Gemma 3 270M).", NarratorConfig::default().caption_end))]
    caption_end: Option<CaptionEnd>,
    #[arg(long, help = help("How the bridge into the LM starts: uniform (the linear layer's default initialisation) or token-rms (scaled so that the semantic tokens start at the RMS of the LM's token embeddings).", NarratorConfig::default().bridge_init))]
    bridge_init: Option<BridgeInit>,
    #[arg(long, help = help("Passes of the alignment objective alone (the Q-Former's outputs contrasted with the training captions' sentence embeddings, BLIP-2's first stage; no LM, seconds a pass) before the first caption epoch.", NarratorConfig::default().align.epochs))]
    align_epochs: Option<usize>,
    #[arg(long, help = help("Weight of the alignment loss beside the caption loss in every caption step (0: none).", NarratorConfig::default().align.weight))]
    align_weight: Option<f64>,
    #[arg(long, value_name = "K", help = help("Captions recalled into each prompt: those of the training events whose sensor tokens are most like the event's (a retrieval-augmented prompt, SmallCap's; a training event recalls only other participants'). 0: the paper's prompt.", NarratorConfig::default().recall.k))]
    recall: Option<usize>,
    #[arg(long, value_name = "P", help = help("Share of training events whose prompt recalls no captions, drawn each epoch, so that the caption loss keeps passing through the Q-Former's prefix (0 to 1; validation, test and narrate always recall).", NarratorConfig::default().recall.dropout))]
    recall_dropout: Option<f64>,
    /// State each recalled caption's similarity to the event in the prompt (two decimals
    /// after it), in training, validation, test and narrate.
    #[arg(long)]
    recall_similarity: bool,
    #[arg(long, value_name = "WHICH", help = help("What a prompt says of each recalled training event: first (its interval's first expert narration) or all (every narration of its interval, joined by ` / `, so that a neighbour of the right activity always holds the words of the paraphrase the caption loss drew).", NarratorConfig::default().recall.narrations))]
    recall_narrations: Option<RecallNarrations>,
    #[arg(long, value_name = "KERNEL", help = help("How the memory compares two events' code histograms at a position: hellinger (the Bhattacharyya coefficient) or tf-idf (the cosine of TF-IDF vectors: a code most training events hold there weighs little). `narrated eval tokens --recall-kernel` scores both in seconds.", NarratorConfig::default().recall.kernel))]
    recall_kernel: Option<RecallKernel>,
    /// Compare each event with the memory mirrored too (its left and right positions
    /// swapped), the better match counting: a left-handed subject's dominant-hand
    /// activities then find a right-handed one's. `narrated eval tokens --recall-mirror`
    /// scores it in seconds.
    #[arg(long)]
    recall_mirror: bool,
    /// The memory's handedness gate: every session whose left arm rotates more than its
    /// right (the gyroscopes of the arm positions it has on both sides) has its arm
    /// positions compared as the other side's, in the memory and in the events asked
    /// about, so that a left-handed subject's manipulations find a right-handed one's.
    /// `narrated eval tokens --recall-hand` scores it in seconds.
    #[arg(long)]
    recall_hand: bool,
    #[arg(long, value_name = "HOW", help = help("How validation, test and narrate choose captions: greedy (greedy decoding, open vocabulary) or rerank (the recalled captions ranked by the model's likelihood, the most likely said; needs --recall 1 or more). A finished run resumed with another decoding is closed again with it.", NarratorConfig::default().decoding))]
    decoding: Option<Decoding>,
    #[arg(long, help = help("Epoch limit.", NarratorConfig::default().max_epochs))]
    epochs: Option<usize>,
    #[arg(long, help = help("Training events per epoch (0: all).", NarratorConfig::default().events_per_epoch))]
    events_per_epoch: Option<usize>,
    #[arg(long, help = help("Validation events captioned each epoch (0: all).", NarratorConfig::default().val_events))]
    val_events: Option<usize>,
    #[arg(long, help = help("Early-stopping patience, epochs.", NarratorConfig::default().patience))]
    patience: Option<usize>,
    #[arg(long, help = help("Events per batch.", NarratorConfig::default().batch))]
    batch: Option<usize>,
    #[arg(long, help = help("Learning rate.", NarratorConfig::default().lr))]
    lr: Option<f64>,
}

impl NarratorSettings {
    /// The settings: the defaults (the quick ones with --quick) and the flags given.
    pub fn config(&self) -> NarratorConfig {
        let mut c = if self.quick {
            NarratorConfig::quick()
        } else {
            NarratorConfig::default()
        };
        set(&mut c.form, self.qformer);
        set(&mut c.queries, self.queries);
        set(&mut c.prompt, self.prompt);
        set(&mut c.caption_end, self.caption_end);
        set(&mut c.bridge_init, self.bridge_init);
        set(&mut c.align.epochs, self.align_epochs);
        set(&mut c.align.weight, self.align_weight);
        set(&mut c.recall.k, self.recall);
        set(&mut c.recall.dropout, self.recall_dropout);
        c.recall.similarity |= self.recall_similarity;
        set(&mut c.recall.narrations, self.recall_narrations);
        set(&mut c.recall.kernel, self.recall_kernel);
        c.recall.mirror |= self.recall_mirror;
        c.recall.hand |= self.recall_hand;
        set(&mut c.decoding, self.decoding);
        set(&mut c.max_epochs, self.epochs);
        set(&mut c.events_per_epoch, self.events_per_epoch);
        set(&mut c.val_events, self.val_events);
        set(&mut c.patience, self.patience);
        set(&mut c.batch, self.batch);
        set(&mut c.lr, self.lr);
        c
    }
}

/// An installed registry model's file or folder, or the path given.
pub fn installed(given: Option<&Path>, name: &str, file: Option<&str>) -> anyhow::Result<PathBuf> {
    if let Some(p) = given {
        return Ok(p.to_owned());
    }
    let dir = registry::installed(&registry::default_cache_dir(), name)?
        .map(|m| m.dir)
        .with_context(|| {
            format!("`{name}` is not installed: run `narrated models install {name}`")
        })?;
    Ok(file.map_or_else(|| dir.clone(), |f| dir.join(f)))
}

impl NarratorArgs {
    fn config(&self) -> NarratorConfig {
        let mut c = self.settings.config();
        set(&mut c.seed, self.seed);
        c
    }

    fn joint(&self) -> Option<JointOptions> {
        self.joint.as_ref().map(|from| {
            let segmenter = SegmenterTrainConfig::default();
            JointOptions {
                segmenter: if self.settings.quick {
                    segmenter.quick()
                } else {
                    segmenter
                },
                from: from.clone(),
                caption_weight: self.caption_weight.unwrap_or(1.0),
            }
        })
    }

    pub fn run(&self, quiet: bool, out: &Output) -> anyhow::Result<ExitCode> {
        let positions = self
            .positions
            .as_ref()
            .map(|p| crate::commands::segment::positions(p))
            .transpose()?;
        let opts = TrainOptions {
            config: self.config(),
            tokens: self.tokens.clone(),
            shards: self.data.clone(),
            split: self.split.parse::<SplitSpec>()?,
            positions,
            lm: self.models.lm()?,
            text_model: self.models.text_model()?,
            out: self.out.clone(),
            resume: self.resume,
            device: self.device.choice()?,
            joint: self.joint(),
            held_out: self.held_out.clone(),
            taxonomy: self.taxonomy.clone(),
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

fn print_report(r: &TrainReport, run: &Path, out: &Output) -> anyhow::Result<()> {
    out.heading(&format!(
        "{}: {} epochs, best validation BERTScore-F1 {:.3} at epoch {} ({:.1} s a step, {:.0} s)",
        run.display(),
        r.epochs,
        r.best_val_bertscore,
        r.best_epoch,
        r.step_seconds,
        r.seconds
    ))?;
    out.line(
        "part        events  BERTScore-F1  exact  distinct captions  class accuracy  \
         macro-F1 all/present   pool  Hit@1  Hit@5    MRR  nDCG@5",
    )?;
    for (name, s) in [
        ("validation", Some(&r.validation)),
        ("test", r.test.as_ref()),
    ] {
        if let Some(s) = s {
            let (acc, f1) = s.closed_set.as_ref().map_or_else(
                || ("-".to_owned(), "-".to_owned()),
                |c| {
                    (
                        format!("{:.3}", c.accuracy),
                        format!("{:.3}/{:.3}", c.macro_f1, c.macro_f1_present),
                    )
                },
            );
            let retrieval = s.retrieval.as_ref().map_or_else(
                || format!("{:>5} {:>6} {:>6} {:>6} {:>7}", "-", "-", "-", "-", "-"),
                |q| {
                    let f =
                        |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |v| format!("{v:.3}"));
                    format!(
                        "{:>5} {:>6} {:>6} {:>6} {:>7}",
                        q.pool_size,
                        f(q.hit_at_1),
                        f(q.hit_at_5),
                        f(q.mrr),
                        f(q.ndcg_at_5)
                    )
                },
            );
            out.line(&format!(
                "{name:<10} {:>7} {:>13.3} {:>6.2} {:>17} {:>15} {:>21} {retrieval}",
                s.events, s.bertscore_f1, s.exact, s.distinct, acc, f1
            ))?;
        }
    }
    print_diagnostics(r, out)?;
    if let Some(seg) = &r.segmenter {
        let test = seg
            .test
            .as_ref()
            .map_or_else(String::new, |t| format!(", test mAP {:.1}", t.map));
        out.line(&format!(
            "stage 2 (trained jointly, {}/segmenter): threshold {:.2}, validation mAP {:.1}{test}",
            run.display(),
            seg.threshold,
            seg.validation.map
        ))?;
    }
    if let Some(b) = &r.bertscore {
        out.line(&format!(
            "BERTScore: {} layer {}, no idf, no rescaling",
            b.model, b.layer
        ))?;
    }
    Ok(())
}

/// The closing report's lines on where the captions' classes come from: the held-out
/// classes, the tokens' linear probe beside the captions, the sensors' worth.
fn print_diagnostics(r: &TrainReport, out: &Output) -> anyhow::Result<()> {
    if let Some(h) = r
        .test
        .as_ref()
        .and_then(|t| t.closed_set.as_ref())
        .and_then(|c| c.held_out.as_ref())
    {
        out.line(&format!(
            "held-out classes {} (never trained on): {} test events, accuracy {:.3}, macro-F1 {:.3}",
            h.classes.join(", "),
            h.events,
            h.accuracy,
            h.macro_f1
        ))?;
    }
    for (name, s) in [
        ("validation", Some(&r.validation)),
        ("test", r.test.as_ref()),
    ] {
        if let Some((p, c)) = s.and_then(|s| s.token_probe.as_ref().zip(s.closed_set.as_ref())) {
            out.line(&format!(
                "{name}: a linear probe on the same events' sensor tokens (fitted on {} \
                 training events): accuracy {:.3}, macro-F1 {:.3}/{:.3}; the captions' \
                 {:.3}, {:.3}/{:.3}",
                p.trained_on,
                p.accuracy,
                p.macro_f1,
                p.macro_f1_present,
                c.accuracy,
                c.macro_f1,
                c.macro_f1_present
            ))?;
        }
    }
    for (name, a) in ["validation", "test"]
        .into_iter()
        .zip(r.align.iter().flatten())
    {
        if let Some((a, c)) = a.as_ref().and_then(|a| Some(a).zip(a.closed_set.as_ref())) {
            out.line(&format!(
                "{name}: the alignment head's nearest training caption (no LM): class \
                 accuracy {:.3}, mapped {:.3}, macro-F1 {:.3}/{:.3}; one of the event's own \
                 narrations {:.3}",
                a.class_accuracy, c.accuracy, c.macro_f1, c.macro_f1_present, a.hit1
            ))?;
        }
    }
    for (name, s) in [
        ("validation", Some(&r.validation)),
        ("test", r.test.as_ref()),
    ] {
        if let Some((n, c)) = s
            .and_then(|s| s.nearest.as_deref())
            .and_then(|n| Some(n).zip(n.closed_set.as_ref()))
        {
            out.line(&format!(
                "{name}: the nearest training event's caption (by sensor tokens, no model): \
                 BERTScore {:.3}, accuracy {:.3}, macro-F1 {:.3}/{:.3}",
                n.bertscore_f1, c.accuracy, c.macro_f1, c.macro_f1_present
            ))?;
        }
    }
    if let Some(d) = &r.validation.sensor_dependence {
        out.line(&format!(
            "validation caption loss: {:.3} nats a token with each event's own sensor tokens, \
             {:.3} with another event's: the sensors are worth {:.3} ({} events)",
            d.own,
            d.swapped,
            d.gain(),
            d.events
        ))?;
    }
    Ok(())
}
