//! Stage 3's settings, all in the run's `config.json`.
//!
//! Where the defaults come from:
//! - the Q-Former: 2 layers with cross-attention in every layer, trained from scratch
//!   (Video-LLaMA's video Q-Former); width 256 with 4 heads, bridged to the LM's width by
//!   one linear layer (BLIP-2's bridge);
//! - the form: [`QFormerForm::Queries`] with 16 learned queries on this machine's
//!   defaults, because the frozen LM's cost is linear in the prefix length and the
//!   paper's token-preserving form ([`QFormerForm::Preserve`]) puts `n·p` tokens in it —
//!   140 for a 20 s event seen by 14 positions, against 16 (measured in
//!   `docs/notes/experiments.md`); a GPU user turns `--qformer preserve` on;
//! - Adam lr 1e-3 and weight decay 1e-4 (the paper's recipe for every trained module);
//!   batch 8 events and 256 events an epoch, so that an epoch of the frozen 135M LM's
//!   forward and backward stays minutes on 2 cores (the paper's batch is 64);
//! - early stopping on the validation BERTScore-F1 of greedy captions (the paper's
//!   captioning metric, here with all-MiniLM-L6-v2), patience 5 epochs of 256 events.

pub use super::prompt::{CaptionEnd, PromptLayout};
use crate::nn::attention::Width;
use serde::{Deserialize, Serialize};

/// How the Q-Former turns an event's sensor tokens into the LM's prefix.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QFormerForm {
    /// The paper's form: one semantic token per observed sensor token (`n·p`), each input
    /// token's own output after self-attention over all of them (Video-LLaMA's
    /// per-frame tokens with a learned position embedding).
    Preserve,
    /// BLIP-2's form: a fixed number of learned queries cross-attending to the sensor
    /// tokens; the prefix length no longer grows with the positions.
    Queries,
    /// The ablation's "mean pooling" bridge: each observed position's embedded tokens
    /// averaged over the event's chunks (one semantic token per position), no attention.
    Mean,
    /// The ablation's "attention" bridge: each observed position's tokens pooled by one
    /// learned query's multi-head attention over its chunks (one semantic token per
    /// position), no layers across positions.
    Attention,
}

impl QFormerForm {
    /// Every form, in the ablation's order (weakest bridge first).
    pub const ALL: [Self; 4] = [Self::Mean, Self::Attention, Self::Queries, Self::Preserve];
}

impl std::str::FromStr for QFormerForm {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "preserve" => Ok(Self::Preserve),
            "queries" => Ok(Self::Queries),
            "mean" => Ok(Self::Mean),
            "attention" => Ok(Self::Attention),
            _ => Err(format!(
                "Q-Former form `{s}`: expected preserve, queries, mean or attention"
            )),
        }
    }
}

impl std::fmt::Display for QFormerForm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Preserve => "preserve",
            Self::Queries => "queries",
            Self::Mean => "mean",
            Self::Attention => "attention",
        })
    }
}

narrated_dataset::coded_enum! {
    /// How the bridge (the Q-Former's last linear layer into the LM's width) starts.
    ///
    /// The LM never saw inputs at the scale of a freshly initialised linear layer: with
    /// `tch`'s Kaiming-uniform weights over a unit-variance LayerNorm output, the semantic
    /// tokens start at a root mean square of ≈ 1.4 a dimension, where SmolLM2-135M's token
    /// embeddings have 0.136 (row norms 34 against 3.2): the frozen LM reads, at the
    /// prefix, inputs ten times the size of any token it was trained on. Prompt tuning
    /// learns better from the scale of the model's own vocabulary (Lester et al. 2021:
    /// soft prompts initialised from vocabulary embeddings against random uniform).
    /// Whether that holds here is measured in `docs/notes/experiments.md`.
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
    #[serde(rename_all = "kebab-case")]
    pub enum BridgeInit: "bridge initialisation" {
        /// The linear layer's default initialisation. Runs written before the setting
        /// used it.
        #[default]
        Uniform = "uniform",
        /// The default weights and bias scaled at initialisation so that the semantic
        /// tokens start at the RMS of the LM's token embeddings (as its first block
        /// receives them).
        TokenRms = "token-rms",
    }
}

/// The alignment objective of [`super::align`]: BLIP-2's first, representation-learning
/// stage (the Q-Former's outputs contrasted with the captions' sentence embeddings)
/// before the generative one, and as a term beside the caption loss.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AlignConfig {
    /// Passes over the training events with the alignment loss alone before the first
    /// caption epoch (0: none). Each costs the Q-Former's forward and backward only, no
    /// LM: seconds where a caption epoch costs minutes.
    pub epochs: usize,
    /// The alignment loss's weight beside the caption loss in every caption step (0:
    /// none).
    pub weight: f64,
    /// Events per step of the pretraining passes (in-bank negatives do not need a large
    /// batch; a larger one only makes a pass take fewer steps).
    pub batch: usize,
}

impl Default for AlignConfig {
    /// Off: runs written before the objective existed trained without it.
    fn default() -> Self {
        Self {
            epochs: 0,
            weight: 0.0,
            batch: 32,
        }
    }
}

impl AlignConfig {
    /// Whether the run trains the alignment head at all.
    #[must_use]
    pub fn on(&self) -> bool {
        self.epochs > 0 || self.weight > 0.0
    }
}

/// The retrieval-augmented prompt of [`super::memory`]: the captions of the training
/// events whose tokens look most like the event's, in its prompt (SmallCap).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecallConfig {
    /// Captions recalled into each prompt (0: none). SmallCap's is 4.
    pub k: usize,
    /// The length term's weight in the similarity ([`super::memory`] says why 0.1).
    pub length_weight: f64,
    /// Share of training events whose prompt recalls nothing (the paper's prompt), drawn
    /// afresh each epoch: with every prompt holding captions that nearly decide the
    /// caption, the caption loss stops teaching the Q-Former's prefix, and this is the
    /// share of steps in which the prefix is all the LM has. Validation, test and
    /// narration always recall. 0: off (the default, and what runs saved without it did).
    #[serde(default)]
    pub dropout: f64,
    /// State each recalled caption's similarity to the event in the prompt
    /// ([`super::prompt::shown`]), so that how much to trust a recalled caption is
    /// something the LM can read. Off by default (and in runs saved without it).
    #[serde(default)]
    pub similarity: bool,
    /// What a prompt says of each recalled event: its interval's first narration (the
    /// default, and what runs saved without the setting did) or all of them
    /// ([`super::memory`] says why).
    #[serde(default)]
    pub narrations: RecallNarrations,
    /// How the memory compares two events' code histograms (Hellinger's kernel by
    /// default, and in runs saved without the setting).
    #[serde(default)]
    pub kernel: RecallKernel,
    /// Compare each event with the memory's entries mirrored too (its left and right
    /// positions swapped), the better match counting, so that a left-handed subject's
    /// dominant-hand activities find a right-handed one's ([`super::memory`]). Off by
    /// default (and in runs saved without the setting).
    #[serde(default)]
    pub mirror: bool,
    /// The handedness gate: the arm positions of every session whose left arm rotates
    /// more than its right ([`super::hand`]) are compared as the other side's, in the
    /// memory's entries and in the events asked about ([`super::memory`]). Needs the
    /// sessions' IMU (the export) wherever the memory is searched. Off by default (and
    /// in runs saved without the setting).
    #[serde(default)]
    pub hand: bool,
}

/// What a prompt says of a recalled training event.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RecallNarrations {
    /// Its interval's first expert narration.
    #[default]
    First,
    /// Every expert narration of its interval, the first first, joined by ` / `.
    All,
}

impl std::str::FromStr for RecallNarrations {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "first" => Ok(Self::First),
            "all" => Ok(Self::All),
            _ => Err(format!("recall narrations `{s}`: expected first or all")),
        }
    }
}

impl std::fmt::Display for RecallNarrations {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::First => "first",
            Self::All => "all",
        })
    }
}

/// How the memory compares two events' code histograms at one position
/// ([`super::memory`] has the formulas).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RecallKernel {
    /// The Bhattacharyya coefficient of the two histograms (the Hellinger kernel).
    #[default]
    Hellinger,
    /// The cosine of their TF-IDF vectors, a code's weight falling with the share of
    /// training events whose histogram at that position holds it.
    TfIdf,
}

impl std::str::FromStr for RecallKernel {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "hellinger" => Ok(Self::Hellinger),
            "tf-idf" => Ok(Self::TfIdf),
            _ => Err(format!("recall kernel `{s}`: expected hellinger or tf-idf")),
        }
    }
}

impl std::fmt::Display for RecallKernel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Hellinger => "hellinger",
            Self::TfIdf => "tf-idf",
        })
    }
}

impl Default for RecallConfig {
    /// Four captions, `SmallCap`'s number.
    fn default() -> Self {
        Self {
            k: 4,
            length_weight: 0.1,
            dropout: 0.0,
            similarity: false,
            narrations: RecallNarrations::First,
            kernel: RecallKernel::Hellinger,
            mirror: false,
            hand: false,
        }
    }
}

impl RecallConfig {
    /// Whether the settings make sense together.
    ///
    /// # Errors
    /// A dropout outside 0..=1, or a dropout or every narration with no recalled
    /// captions.
    pub fn check(&self) -> std::result::Result<(), String> {
        if !(0.0..=1.0).contains(&self.dropout) {
            return Err(format!(
                "recall dropout {}: a share of the training events, from 0 to 1",
                self.dropout
            ));
        }
        if self.dropout > 0.0 && self.k == 0 {
            return Err(
                "recall dropout without recalled captions (recall 0): nothing to drop".into(),
            );
        }
        if self.narrations == RecallNarrations::All && self.k == 0 {
            return Err(
                "recall narrations all without recalled captions (recall 0): nothing to say".into(),
            );
        }
        Ok(())
    }

    /// No memory: the paper's prompt, which runs written before the memory existed used.
    #[must_use]
    pub fn off() -> Self {
        Self {
            k: 0,
            ..Self::default()
        }
    }
}

/// How a caption is chosen at validation, test and narration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Decoding {
    /// Greedy decoding with the KV cache (the paper's): open vocabulary. Runs written
    /// before the setting used it.
    #[default]
    Greedy,
    /// The recalled captions ranked by the trained model's likelihood, the best said
    /// ([`super::rerank`]): a closed vocabulary, the memory's, chosen by the sensors.
    Rerank,
}

impl std::str::FromStr for Decoding {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "greedy" => Ok(Self::Greedy),
            "rerank" => Ok(Self::Rerank),
            _ => Err(format!("decoding `{s}`: expected greedy or rerank")),
        }
    }
}

impl std::fmt::Display for Decoding {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Greedy => "greedy",
            Self::Rerank => "rerank",
        })
    }
}

/// Everything a stage-3 run is trained with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NarratorConfig {
    /// The Q-Former's form.
    pub form: QFormerForm,
    /// Learned queries of [`QFormerForm::Queries`].
    pub queries: usize,
    /// Where the prompt names the positions.
    #[serde(default)]
    pub prompt: PromptLayout,
    /// Which token ends a caption.
    #[serde(default)]
    pub caption_end: CaptionEnd,
    /// How the bridge into the LM's width starts.
    #[serde(default)]
    pub bridge_init: BridgeInit,
    /// The alignment objective.
    #[serde(default)]
    pub align: AlignConfig,
    /// The retrieval-augmented prompt.
    #[serde(default = "RecallConfig::off")]
    pub recall: RecallConfig,
    /// How captions are chosen (validation, test, narration).
    #[serde(default)]
    pub decoding: Decoding,
    /// The Q-Former's width.
    pub width: Width,
    /// Its layers.
    pub layers: usize,
    /// Most chunks of an event the Q-Former reads per position (`T_ctx / chunk` = 10):
    /// a longer expert interval contributes its middle 20 s, as a segmenter proposal
    /// never spans more than its window.
    pub max_chunks: usize,
    /// Most caption tokens decoded (a length cap; expert captions here are under 16).
    pub max_caption_tokens: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// L2 weight decay.
    pub weight_decay: f64,
    /// Events per batch.
    pub batch: usize,
    /// Training events drawn per epoch (all when 0): an epoch is a validation interval.
    pub events_per_epoch: usize,
    /// Validation events captioned for the early-stopping metric (all when 0).
    pub val_events: usize,
    /// Validation and test events captioned for the closing report (all when 0): the
    /// quick preset's bound on a CPU's decoding time, never a default's.
    #[serde(default)]
    pub report_events: usize,
    /// Epoch limit.
    pub max_epochs: usize,
    /// Epochs without a better validation BERTScore before stopping.
    pub patience: usize,
    /// Seed of initialisation, event order and caption sampling.
    pub seed: u64,
}

impl Default for NarratorConfig {
    fn default() -> Self {
        Self {
            form: QFormerForm::Queries,
            queries: 16,
            prompt: PromptLayout::Paper,
            caption_end: CaptionEnd::Turn,
            bridge_init: BridgeInit::Uniform,
            align: AlignConfig::default(),
            recall: RecallConfig::default(),
            decoding: Decoding::Greedy,
            width: Width {
                d_model: 256,
                heads: 4,
                ffn: 512,
                dropout: 0.1,
            },
            layers: 2,
            max_chunks: 10,
            max_caption_tokens: 24,
            lr: 1e-3,
            weight_decay: 1e-4,
            batch: 8,
            events_per_epoch: 256,
            val_events: 48,
            report_events: 0,
            max_epochs: 40,
            patience: 5,
            seed: 0,
        }
    }
}

impl NarratorConfig {
    /// Whether the settings make sense together.
    ///
    /// # Errors
    /// [`RecallConfig::check`]'s, and reranking with nothing recalled to rank.
    pub fn check(&self) -> std::result::Result<(), String> {
        self.recall.check()?;
        if self.decoding == Decoding::Rerank && self.recall.k == 0 {
            return Err(
                "decoding rerank ranks the recalled captions, and recall is 0: nothing to rank"
                    .into(),
            );
        }
        Ok(())
    }

    /// A few small epochs: tests and the demo.
    #[must_use]
    pub fn quick() -> Self {
        Self {
            events_per_epoch: 16,
            val_events: 6,
            report_events: 8,
            max_epochs: 2,
            patience: 2,
            max_caption_tokens: 12,
            ..Self::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run written before the memory existed has no `recall` and trained without it;
    /// reading it back must not turn on today's default.
    #[test]
    fn runs_written_before_the_memory_read_back_without_it() {
        let mut json = serde_json::to_value(NarratorConfig::default()).unwrap();
        assert_eq!(json["recall"]["k"], 4);
        json.as_object_mut().unwrap().remove("recall");
        let old: NarratorConfig = serde_json::from_value(json).unwrap();
        assert_eq!(old.recall, RecallConfig::off());
        assert_eq!(old.recall.k, 0);
    }

    #[test]
    fn recall_dropout_is_a_share_of_recalled_prompts() {
        let ok = RecallConfig {
            dropout: 0.5,
            ..RecallConfig::default()
        };
        assert_eq!(ok.check(), Ok(()));
        assert!(RecallConfig { dropout: 1.5, ..ok }.check().is_err());
        assert!(
            RecallConfig {
                dropout: f64::NAN,
                ..ok
            }
            .check()
            .is_err()
        );
        assert!(RecallConfig { k: 0, ..ok }.check().is_err());
        assert_eq!(RecallConfig::off().check(), Ok(()));
    }

    #[test]
    fn every_narration_needs_recall_and_old_runs_said_the_first() {
        let all = RecallConfig {
            narrations: RecallNarrations::All,
            ..RecallConfig::default()
        };
        assert_eq!(all.check(), Ok(()));
        let err = RecallConfig { k: 0, ..all }.check().unwrap_err();
        assert!(err.contains("nothing to say"), "{err}");
        let mut json = serde_json::to_value(all).unwrap();
        assert_eq!(json["narrations"], "all");
        json.as_object_mut().unwrap().remove("narrations");
        let old: RecallConfig = serde_json::from_value(json).unwrap();
        assert_eq!(old.narrations, RecallNarrations::First);
        assert_eq!("all".parse::<RecallNarrations>(), Ok(RecallNarrations::All));
        assert!("some".parse::<RecallNarrations>().is_err());
    }

    #[test]
    fn reranking_needs_recalled_captions_and_old_runs_decode_greedily() {
        let rerank = NarratorConfig {
            decoding: Decoding::Rerank,
            ..NarratorConfig::default()
        };
        assert_eq!(rerank.check(), Ok(()));
        let nothing = NarratorConfig {
            recall: RecallConfig::off(),
            ..rerank.clone()
        };
        assert!(nothing.check().unwrap_err().contains("nothing to rank"));
        let mut json = serde_json::to_value(&rerank).unwrap();
        assert_eq!(json["decoding"], "rerank");
        json.as_object_mut().unwrap().remove("decoding");
        let old: NarratorConfig = serde_json::from_value(json).unwrap();
        assert_eq!(old.decoding, Decoding::Greedy);
        assert_eq!("rerank".parse::<Decoding>(), Ok(Decoding::Rerank));
        assert!("beam".parse::<Decoding>().is_err());
    }
}
