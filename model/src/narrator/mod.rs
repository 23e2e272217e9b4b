//! ActNarrator stage 3: captions for events (paper Section 3.3, Appendix B.4–B.6). Each
//! event's sensor tokens pass through a Q-Former into the embedding space of a frozen
//! small language model, which, prompted with the paper's header, says what happened;
//! the Q-Former and its bridge train by next-token prediction on the expert narrations
//! (alone, or jointly with stage 2, whose encoder the Q-Former then reads).
//!
//! - [`events`]: the events and the tokens each reads;
//! - [`qformer`]: sensor tokens → semantic tokens (token-preserving or learned queries,
//!   and the ablation's mean and attention pooling);
//! - [`prompt`]: the header, its layout and the chat template;
//! - [`align`]: BLIP-2's representation-learning stage — the Q-Former's outputs
//!   contrasted with the captions' sentence embeddings, before and beside the caption
//!   loss;
//! - [`memory`]: the training events' captions, recalled by token similarity into a
//!   retrieval-augmented prompt (SmallCap) and as the nearest-neighbour captioner;
//!   [`hand`]: which arm a session's wearer favours, for the memory's handedness gate;
//! - [`model`]: the caption loss through the frozen LM, greedy decoding;
//! - [`rerank`]: the other decoding, the recalled captions ranked by the model;
//! - [`config`]: every setting of a run, with where its default comes from;
//! - [`train`]: the resumable training run, early-stopped on validation BERTScore;
//! - [`joint`]: stage 2 trained in the same steps (the paper's full objective), the
//!   Q-Former reading its encoder;
//! - [`score`], [`retrieval`], [`classes`]: captions scored by BERTScore, by retrieval
//!   against the part's candidate pool, and through the taxonomy's classes;
//! - [`dependence`]: whether captions depend on the sensors (own tokens against another
//!   event's);
//! - [`departures`]: how often the captions are the nearest training caption, and
//!   whether they are right where they are not;
//! - [`probe`]: what a linear probe on the same tokens gets in the closed set, the
//!   ceiling the tokens set for the captions' classes;
//! - [`narrate`]: the whole model on new recordings, on stage 2's events or on
//!   [`given`] ones;
//! - [`ablation`]: the bridge and token rows of paper Tables 4–5 over folds and seeds.

pub mod ablation;
pub mod align;
pub mod classes;
pub mod config;
pub mod consensus;
pub mod departures;
pub mod dependence;
pub mod events;
pub mod given;
pub mod hand;
pub mod joint;
pub mod memory;
pub mod model;
pub mod narrate;
pub mod probe;
pub mod prompt;
pub mod qformer;
pub mod rerank;
pub mod retrieval;
pub mod score;
pub mod train;

pub use config::{
    AlignConfig, BridgeInit, CaptionEnd, Decoding, NarratorConfig, PromptLayout, QFormerForm,
    RecallConfig, RecallKernel, RecallNarrations,
};
