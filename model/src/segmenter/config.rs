//! Stage 2's settings: the network, the windows, the loss, the augmentations, the
//! optimisation and the inference post-processing — all in the run's `config.json`.
//!
//! Where the defaults come from: Adam lr 1e-3, weight decay 1e-4, batch 64, patience 10
//! (the and the paper's training recipe) with a floor of 900 optimizer steps
//! (`patience_steps`: measured, short epochs); 2 encoder + 2 decoder layers (PDVC's
//! `anet_c3d_pdvcl.yml`); anchored queries with layer-by-layer refinement (Deformable
//! DETR's `with_box_refine`, DAB-DETR's anchors); matching and loss weights from DETR
//! (see [`super::matcher`] and [`super::loss`]). Width 128 with 4 heads keeps an epoch of
//! the 22-participant set under two minutes on 2 cores. `Q` = 16 event queries: on the
//! simulated 22-participant set (seed 42) a 20 s window holds 3.9 expert intervals on
//! average, 9 at the 99th percentile and 11 at most (`report.json` prints the
//! distribution of the data trained on), and DETR's lesson is that queries must exceed
//! the most objects a sample holds.

use super::augment::AugmentConfig;
use super::loss::LossWeights;
use super::matcher::MatchWeights;
use super::windows::WindowSpec;
use crate::nn::attention::Width;
use serde::{Deserialize, Serialize};

/// How proposals become a timeline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InferenceConfig {
    /// Window stride over a session, s (a whole number of chunks).
    pub stride_s: f64,
    /// Proposals below this confidence are dropped before post-processing.
    pub floor: f64,
    /// tIoU above which the weaker of two proposals is a duplicate candidate.
    pub nms_tiou: f64,
    /// Identity-aware NMS: a duplicate must also have an identity cosine ≥ `nms_identity`
    /// (off: plain temporal NMS).
    pub identity_nms: bool,
    /// Identity cosine of duplicates.
    pub nms_identity: f64,
    /// Fragment fusion: proposals of different windows that touch or overlap, one of them
    /// at its window's edge, with identity cosine ≥ `fuse_identity`, become one.
    pub fuse: bool,
    /// Identity cosine of fragments of one event.
    pub fuse_identity: f64,
    /// Largest gap between fragments, s.
    pub fuse_gap_s: f64,
    /// A boundary this close to its window's edge touches the edge, s.
    pub edge_s: f64,
    /// Fragments must also agree where both their windows see the session: the tIoU of
    /// their parts inside the two windows' shared span at least this (0: not asked, the
    /// rule above alone). One event's fragments cover the same part of the shared span;
    /// two events either side of a short gap do not, and without this rule fusion chains
    /// them (HAPT's walking bouts across their 2–4 s turns).
    #[serde(default)]
    pub fuse_agree: f64,
}

impl Default for InferenceConfig {
    fn default() -> Self {
        Self {
            stride_s: 10.0,
            floor: 0.01,
            nms_tiou: 0.5,
            identity_nms: true,
            nms_identity: 0.5,
            fuse: true,
            fuse_identity: 0.5,
            fuse_gap_s: 1.0,
            edge_s: 1.0,
            fuse_agree: 0.0,
        }
    }
}

/// Everything a stage-2 run is trained with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmenterTrainConfig {
    /// Context windows (`T_ctx`, the inference stride is in `inference`).
    pub windows: WindowSpec,
    /// Window stride of training, s: every chunk offset by default, so an event is seen
    /// at every place in the window.
    pub train_stride_s: f64,
    /// Transformer width.
    pub width: Width,
    /// Encoder layers.
    pub encoder_layers: usize,
    /// Decoder layers.
    pub decoder_layers: usize,
    /// Event queries `Q`.
    pub queries: usize,
    /// Identity embedding size.
    pub identity_dim: usize,
    /// The auxiliary class head: matched queries also predict their interval's taxonomy
    /// class (cost and loss terms, DETR's); the output stays class-agnostic.
    #[serde(default)]
    pub class_head: bool,
    /// The dense auxiliary head: per-chunk background-or-class supervision of the encoder.
    #[serde(default)]
    pub dense_head: bool,
    /// Anchored queries refined layer by layer (see [`super::model::SegmenterConfig`]);
    /// on by default: on fold P03 of the simulated 22-participant set its validation mAP
    /// was ahead of free queries' at 76 of the 83 epochs both ran from the 10th, by 6.1
    /// points on average, and its best was higher (see `docs/notes/experiments.md`).
    /// Runs saved before it existed read as off.
    #[serde(default)]
    pub refine: bool,
    /// Matching cost.
    pub matching: MatchWeights,
    /// Loss weights.
    pub loss: LossWeights,
    /// Token augmentations (training only).
    pub augment: AugmentConfig,
    /// Adam learning rate.
    pub lr: f64,
    /// L2 weight decay.
    pub weight_decay: f64,
    /// Windows per batch.
    pub batch: usize,
    /// Consecutive windows of one session kept together in a batch, so that the identity
    /// loss sees one event from several windows.
    pub block: usize,
    /// Epoch limit: 200 by default, a cap rather than the stopping rule (patience is):
    /// anchored runs on the 22-participant set were still improving at epoch 100 on both
    /// folds measured, and fold P03 early-stopped at 117 (≈ 23 s an epoch on 2 cores).
    pub max_epochs: usize,
    /// Epochs without a better validation mAP before stopping (the paper's 10), and at
    /// least [`Self::patience_steps`]' worth.
    pub patience: usize,
    /// The fewest optimizer steps without a better validation mAP before stopping: 900,
    /// which is 30 epochs of the 22-participant, 4-minute simulated set (30 steps an
    /// epoch) and less than the 10 epochs of UCI HAPT (132 steps). Under 10 epochs alone
    /// (300 steps) two of six runs of that set stopped at ≈ 1 000 steps early in a climb
    /// ([`crate::nn::run::patience_epochs`]). Runs saved before it existed read 0: the
    /// rule they were trained under.
    #[serde(default)]
    pub patience_steps: usize,
    /// Seed of initialisation, shuffling and augmentation.
    pub seed: u64,
    /// Post-processing.
    pub inference: InferenceConfig,
}

impl Default for SegmenterTrainConfig {
    fn default() -> Self {
        Self {
            windows: WindowSpec::default(),
            train_stride_s: 2.0,
            width: Width {
                d_model: 128,
                heads: 4,
                ffn: 256,
                dropout: 0.1,
            },
            encoder_layers: 2,
            decoder_layers: 2,
            queries: 16,
            identity_dim: 32,
            class_head: true,
            dense_head: false,
            refine: true,
            matching: MatchWeights::default(),
            loss: LossWeights::default(),
            augment: AugmentConfig::default(),
            lr: 1e-3,
            weight_decay: 1e-4,
            batch: 64,
            block: 4,
            max_epochs: 200,
            patience: 10,
            patience_steps: 900,
            seed: 0,
            inference: InferenceConfig::default(),
        }
    }
}

impl SegmenterTrainConfig {
    /// The patience in epochs for `windows` training windows an epoch (`patience`
    /// epochs, at least `patience_steps` steps).
    #[must_use]
    pub fn patience_for(&self, windows: usize) -> usize {
        crate::nn::run::patience_epochs(
            self.patience,
            self.patience_steps,
            windows.div_ceil(self.batch.max(1)),
        )
    }

    /// The `--quick` settings: a small network for a few epochs (tests, the demo).
    #[must_use]
    pub fn quick(mut self) -> Self {
        self.width = Width {
            d_model: 64,
            heads: 4,
            ffn: 128,
            dropout: 0.1,
        };
        self.train_stride_s = 4.0;
        self.max_epochs = self.max_epochs.min(6);
        self.patience = self.patience.min(3);
        self.patience_steps = 0;
        self
    }
}
