//! `truth.json`: everything the simulator knows and ingest must recover — never read by
//! ingest, only by tests and evaluations.

use crate::imu::{Clock, Recording, SensorSpec};
use crate::participant::Participant;
use crate::script::Script;
use serde::Serialize;

/// Format tag of truth files.
pub const TRUTH_FORMAT: &str = "narrated.truth/1";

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

/// One activity event.
#[derive(Debug, Serialize)]
pub struct Event {
    /// Start, session seconds.
    pub start: f64,
    /// End, session seconds.
    pub end: f64,
    /// Motion program.
    pub activity: String,
    /// Action root (= taxonomy class key).
    pub root: &'static str,
    /// Class id in the default taxonomy.
    pub class_id: u16,
    /// Expert paraphrases.
    pub paraphrases: Vec<String>,
    /// Story index.
    pub story: Option<usize>,
    /// Whether this event overlaps another (gesturing while walking).
    pub overlay: bool,
}

/// One spoken narration.
#[derive(Debug, Serialize)]
pub struct SpokenNarration {
    /// Speech start, session seconds.
    pub start: f64,
    /// Speech end, session seconds.
    pub end: f64,
    /// The words.
    pub text: String,
    /// Every word's audible span on the session clock.
    pub words: Vec<SpokenWord>,
}

/// One spoken word.
#[derive(Debug, Serialize)]
pub struct SpokenWord {
    /// Onset, session seconds.
    pub start: f64,
    /// Offset, session seconds.
    pub end: f64,
    /// The word as written in the script.
    pub text: String,
}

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
            root,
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
                root: "gesture",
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
