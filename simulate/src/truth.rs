//! `truth.json`: everything the simulator knows and ingest must recover — never read by
//! ingest's pipeline, only by tests, evaluations and `--truth-from`. The parts readers use
//! (clocks, events, narrations) are the vocabulary's types (`narrated_dataset::truth`);
//! the rest (placements, biases, losses) is written here for inspection.

use crate::imu::{Clock, Recording, SensorSpec};
use crate::participant::Participant;
use crate::script::Script;
use serde::Serialize;

/// The whole truth of one session.
#[derive(Debug, Serialize)]
pub struct Truth<'a> {
    /// Always [`TRUTH_FORMAT`].
    pub format: &'static str,
    /// Session id.
    pub session: String,
    /// The participant and their style.
    pub participant: &'a Participant,
    /// Seed the session was generated from.
    pub seed: u64,
    /// Session length, seconds (session clock).
    pub duration_s: f64,
    /// Every recorded stream's clock and defects.
    pub streams: Streams<'a>,
    /// Activity events.
    pub events: Vec<Event>,
    /// Goal-level stories.
    pub stories: &'a [crate::script::Story],
    /// What the participant said, and when.
    pub narrations: Vec<SpokenNarration>,
    /// Sync gestures: clap contacts and jump impacts, session seconds.
    pub sync: Sync<'a>,
}

/// Streams and their clocks.
#[derive(Debug, Serialize)]
pub struct Streams<'a> {
    /// IMUs.
    pub imu: Vec<ImuTruth<'a>>,
    /// The camera (video and its audio track share its clock).
    pub video: Option<MediaTruth>,
    /// The separate audio recorder (`audio.wav`).
    pub audio_recorder: Option<MediaTruth>,
}

/// One IMU's truth.
#[derive(Debug, Serialize)]
pub struct ImuTruth<'a> {
    /// Hidden parameters (clock, placement, biases, start/end, failure).
    #[serde(flatten)]
    pub spec: &'a SensorSpec,
    /// File written (relative to the session folder), if any.
    pub file: Option<String>,
    /// Orientation columns of the CSV.
    pub orientation: crate::dot_csv::Orientation,
    /// Whether the CSV begins with an all-zero row.
    pub zero_first_row: bool,
    /// Packets written (duplicates included).
    pub packets: usize,
    /// Lost packets as (first counter, count); counters unwrapped.
    pub dropped: &'a [(u64, u64)],
    /// Counters received twice.
    pub duplicated: &'a [u64],
}

/// A camera's or recorder's clock.
#[derive(Debug, Serialize)]
pub struct MediaTruth {
    /// File (relative).
    pub file: String,
    /// Clock: media time = offset + session time · (1 + drift).
    pub clock: Clock,
    /// Frame rate (video) or sample rate (audio).
    pub rate: f64,
}

pub use narrated_dataset::truth::{
    TRUTH_FORMAT, TrueEvent as Event, TrueNarration as SpokenNarration, TrueWord as SpokenWord,
};

/// Sync gesture instants.
#[derive(Debug, Serialize)]
pub struct Sync<'a> {
    /// Clap contacts.
    pub claps: &'a [f64],
    /// Jump impacts.
    pub jumps: &'a [f64],
}

/// Events of a script, overlays as events of their own.
#[must_use]
pub fn events(script: &Script) -> Vec<Event> {
    let taxonomy = narrated_dataset::Taxonomy::default_v1();
    let mut out = Vec::new();
    for seg in &script.segments {
        let root = seg.kind.class_key();
        out.push(Event {
            start: seg.start,
            end: seg.end(),
            activity: format!("{:?}", seg.kind).to_lowercase(),
            root: root.into(),
            class_id: taxonomy.id_of(root).unwrap_or(taxonomy.fallback().id),
            paraphrases: seg.paraphrases.clone(),
            story: seg.story,
            overlay: false,
        });
        if let Some((a, b)) = seg.overlay {
            out.push(Event {
                start: seg.start + a,
                end: seg.start + b,
                activity: "gesture".into(),
                root: "gesture".into(),
                class_id: taxonomy.id_of("gesture").unwrap_or(taxonomy.fallback().id),
                paraphrases: vec![
                    "gesturing while walking".into(),
                    "talking with the hands on the way".into(),
                ],
                story: seg.story,
                overlay: true,
            });
        }
    }
    out
}

/// Helper to build an [`ImuTruth`].
#[must_use]
pub fn imu<'a>(
    spec: &'a SensorSpec,
    rec: &'a Recording,
    file: Option<String>,
    orientation: crate::dot_csv::Orientation,
    zero_first_row: bool,
) -> ImuTruth<'a> {
    ImuTruth {
        spec,
        file,
        orientation,
        zero_first_row,
        packets: rec.samples.len(),
        dropped: &rec.dropped,
        duplicated: &rec.duplicated,
    }
}
