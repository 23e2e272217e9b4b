//! `truth.json`: what the simulator knows and ingest must recover — every stream's true
//! clock, the scripted activity events, the spoken words. Written by `narrated-simulate`,
//! read by ingest (`--truth-from`: the true sync error), the truth import of annotate and
//! the scoring of transcripts and weak labels. The simulator writes more than is read here
//! (placements, biases, packet losses); readers see only these fields, and a missing or
//! malformed one is an error naming the file and line.

use crate::{BodyPosition, Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Format tag of truth files.
pub const TRUTH_FORMAT: &str = "narrated.truth/1";

/// A device clock as the simulator drew it: `device = offset + session · (1 + drift)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrueClock {
    /// Device time at session time 0, seconds.
    pub offset_s: f64,
    /// Rate error, parts per million.
    pub drift_ppm: f64,
}

impl TrueClock {
    /// Device time of a session instant.
    #[must_use]
    pub fn device(&self, t: f64) -> f64 {
        self.offset_s + t * (1.0 + self.drift_ppm * 1e-6)
    }

    /// Session time of a device instant.
    #[must_use]
    pub fn session(&self, device: f64) -> f64 {
        (device - self.offset_s) / (1.0 + self.drift_ppm * 1e-6)
    }
}

/// One IMU's true clock and when it recorded (truth-clock seconds).
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct TrueImu {
    /// Device tag (the name the IMU's file and `sync.json` give it).
    pub tag: String,
    /// Body position.
    pub position: BodyPosition,
    /// Its clock.
    pub clock: TrueClock,
    /// First recorded instant.
    pub start_s: f64,
    /// Last recorded instant.
    pub end_s: f64,
}

/// A recorder's or camera's true clock.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct TrueMedia {
    /// Its clock.
    pub clock: TrueClock,
}

/// Every recorded stream.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct TrueStreams {
    /// IMUs.
    pub imu: Vec<TrueImu>,
    /// The camera (video and its audio track share its clock).
    pub video: Option<TrueMedia>,
    /// The separate audio recorder (`audio.wav`).
    pub audio_recorder: Option<TrueMedia>,
}

/// One scripted activity event.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrueEvent {
    /// Start, truth-clock seconds.
    pub start: f64,
    /// End, truth-clock seconds.
    pub end: f64,
    /// The motion program (`walk`, `sitdown`, `type`, ...).
    pub activity: String,
    /// Action root (= taxonomy class key).
    pub root: String,
    /// Class id in the default taxonomy.
    pub class_id: u16,
    /// Expert paraphrases.
    pub paraphrases: Vec<String>,
    /// Story index.
    pub story: Option<usize>,
    /// Whether this event overlaps another (gesturing while walking).
    pub overlay: bool,
}

/// One spoken word.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrueWord {
    /// Onset, truth-clock seconds.
    pub start: f64,
    /// Offset, truth-clock seconds.
    pub end: f64,
    /// The word as written in the script.
    pub text: String,
}

/// One spoken narration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrueNarration {
    /// Speech start, truth-clock seconds.
    pub start: f64,
    /// Speech end, truth-clock seconds.
    pub end: f64,
    /// The words.
    pub text: String,
    /// Every word's audible span.
    pub words: Vec<TrueWord>,
}

/// The parts of a `truth.json` that readers use.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct Truth {
    /// Always [`TRUTH_FORMAT`].
    pub format: String,
    /// Session length, seconds.
    pub duration_s: f64,
    /// Every stream's clock.
    pub streams: TrueStreams,
    /// The scripted events.
    pub events: Vec<TrueEvent>,
    /// What the participant said, and when.
    pub narrations: Vec<TrueNarration>,
}

impl Truth {
    /// Reads a `truth.json`.
    pub fn read(path: &Path) -> Result<Self> {
        Self::parse(&fs_err::read_to_string(path)?, path)
    }

    /// Parses the text of `path`.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        // The tag first: a foreign file is named as such, not by its first missing field.
        #[derive(Deserialize)]
        struct Tag {
            format: Option<String>,
        }
        let json = |source| Error::Json {
            path: path.to_owned(),
            source,
        };
        let tag: Tag = serde_json::from_str(text).map_err(json)?;
        if tag.format.as_deref() != Some(TRUTH_FORMAT) {
            return Err(Error::invalid(
                path,
                "format",
                format!(
                    "{}, expected {TRUTH_FORMAT}: not a simulator truth file (its streams' \
                     clocks, events and narrations)",
                    tag.format.as_deref().unwrap_or("missing")
                ),
            ));
        }
        serde_json::from_str(text).map_err(json)
    }
}

impl Truth {
    /// The map from the truth clock to a session's clock: the true clock of the first
    /// stream `sync` synchronized composed with its fitted model (all synchronized
    /// streams agree to the sync error, milliseconds). `None` when no synchronized stream
    /// is in the truth.
    #[must_use]
    pub fn session_map(&self, sync: &crate::sync::SyncRecord) -> Option<crate::ClockModel> {
        sync.synchronized().find_map(|(device, _, model)| {
            let t = self.streams.imu.iter().find(|s| s.tag == device)?;
            // session = mo + mr·device, device = o + t·(1 + dr)
            Some(crate::ClockModel {
                offset_s: model.offset_s + model.rate * t.clock.offset_s,
                rate: model.rate * (1.0 + t.clock.drift_ppm * 1e-6),
            })
        })
    }
}
