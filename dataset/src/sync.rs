//! `sync.json` and `video.json`: how every stream of a session was put on its clock, and
//! where the camera's frames fall on it. Ingest writes them; the truth import, the weak
//! labeller and the captioner protocol read them. One schema, typed on both sides: a
//! missing or malformed field is an error naming the file, never a default.

use crate::store::SessionDir;
use crate::{BodyPosition, Error, Result, write_atomic};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The sync record's file name in a session directory.
pub const SYNC_FILE: &str = "sync.json";
/// The video index's file name in a session directory.
pub const VIDEO_FILE: &str = "video.json";

/// An affine map from a stream's clock to the session clock:
/// `session = offset + rate · device`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClockModel {
    /// Session time at device time 0, seconds.
    pub offset_s: f64,
    /// Session seconds per device second (1 + drift).
    pub rate: f64,
}

impl ClockModel {
    /// The identity shifted by `offset_s`.
    #[must_use]
    pub const fn shift(offset_s: f64) -> Self {
        Self {
            offset_s,
            rate: 1.0,
        }
    }

    /// Session time of a device instant.
    #[must_use]
    pub fn to_session(&self, device: f64) -> f64 {
        self.offset_s + self.rate * device
    }

    /// Device time of a session instant.
    #[must_use]
    pub fn to_device(&self, session: f64) -> f64 {
        (session - self.offset_s) / self.rate
    }

    /// Clock drift of the stream relative to the session clock, parts per million.
    #[must_use]
    pub fn drift_ppm(&self) -> f64 {
        (1.0 / self.rate - 1.0) * 1e6
    }
}

/// A least-squares clock fit and how well it explains its events.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    /// The model.
    pub model: ClockModel,
    /// Events used.
    pub events: usize,
    /// Events rejected as outliers.
    pub rejected: usize,
    /// Residuals of the used events, seconds (session − model).
    pub residuals_s: Vec<f64>,
}

/// One matched instant: a device time and the session time it corresponds to.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Anchor {
    /// On the stream's own clock, seconds.
    pub device_s: f64,
    /// On the session clock, seconds.
    pub session_s: f64,
    /// Correlation of the match (1 for exact events).
    pub corr: f64,
    /// Whether the fit used it (false: it disagreed with the consistent subset).
    pub used: bool,
}

/// A correlation peak and how far it can be trusted.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Peak {
    /// The shift `δ`, seconds: stream time = reference time + δ.
    pub shift_s: f64,
    /// Normalized correlation at the peak (−1…1).
    pub corr: f64,
    /// The best correlation well away from the peak (ingest's `SECOND_PEAK_GAP_S`),
    /// divided by the peak's (0 when nothing else in the search range correlates
    /// positively). Near 1 the window is ambiguous: periodic gait matches at every step.
    pub second_ratio: f64,
    /// Curvature of the correlation at the peak, 1/s²: a sharp peak (a jump, a sit-down)
    /// locates the shift far better than the broad hump of slow movement.
    pub sharpness: f64,
}

/// One correlation anchor, as evidence.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AnchorRecord {
    /// The match.
    #[serde(flatten)]
    pub anchor: Anchor,
    /// Its peak's quality (first pass, against the reference).
    pub peak: Peak,
}

/// The synchronization of one stream.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StreamSync {
    /// Device identity.
    pub device: String,
    /// The clock model and its residuals.
    pub fit: Fit,
    /// Every anchor found, used or not.
    pub anchors: Vec<AnchorRecord>,
    /// Stated bound on its typical (median over the recording) error, milliseconds.
    pub uncertainty_ms: f64,
    /// Stated bound on its error at the recording's worst instant, milliseconds.
    pub uncertainty_max_ms: f64,
    /// Ways the evidence fell short, each a sentence for the report's warnings.
    pub notes: Vec<String>,
    /// Where the clock was put on a gesture other streams felt with it, how far off its
    /// own anchors had it. Absent in stores written before ingest made corrections: none
    /// was made there, which is what the default says.
    #[serde(default)]
    pub correction: Option<GestureCorrection>,
}

/// A stream's clock moved onto a sync gesture that other streams felt at the same
/// instant (the arms' claps): the line through its own timings of the opening and closing
/// gesture, mapped onto the median timing of every stream that felt it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GestureCorrection {
    /// The gesture (`claps`).
    pub gesture: String,
    /// The median session time of the opening and the closing gesture, seconds.
    pub session_s: [f64; 2],
    /// How far its own clock had put each from that, milliseconds (its − median).
    pub offsets_ms: [f64; 2],
    /// How many streams felt each (itself included).
    pub felt_by: [usize; 2],
}

/// One IMU stream of the session: its position and, when it could be aligned, how.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SyncEntry {
    /// Where it was worn.
    pub position: BodyPosition,
    /// Its synchronization (`None`: left out, the quality report says why).
    pub sync: Option<StreamSync>,
}

/// `sync.json`: every IMU stream of the session in ingest's order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct SyncRecord {
    /// The streams.
    pub streams: Vec<SyncEntry>,
}

impl SyncRecord {
    /// The synchronized streams: device, position and clock model.
    pub fn synchronized(&self) -> impl Iterator<Item = (&str, BodyPosition, ClockModel)> {
        self.streams.iter().filter_map(|e| {
            e.sync
                .as_ref()
                .map(|s| (s.device.as_str(), e.position, s.fit.model))
        })
    }
}

/// `video.json`: the camera's file and every frame's time on the session clock, with the
/// motion energy ingest measured per frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VideoIndex {
    /// The video file, relative to the raw session folder.
    pub file: PathBuf,
    /// The camera clock → session clock.
    pub clock: ClockModel,
    /// Session time of every frame, seconds.
    pub frame_times_s: Vec<f64>,
    /// Mean absolute luma change to the previous frame (0 for the first), per frame.
    pub motion_energy: Vec<f64>,
}

impl VideoIndex {
    fn check(&self, path: &Path) -> Result<()> {
        if self.frame_times_s.len() != self.motion_energy.len() {
            return Err(Error::invalid(
                path,
                "motion_energy",
                format!(
                    "{} values for {} frames",
                    self.motion_energy.len(),
                    self.frame_times_s.len()
                ),
            ));
        }
        Ok(())
    }
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Option<T>> {
    if !path.is_file() {
        return Ok(None);
    }
    let text = fs_err::read_to_string(path)?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|source| Error::Json {
            path: path.to_owned(),
            source,
        })
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let mut bytes = serde_json::to_vec_pretty(value).map_err(|source| Error::Json {
        path: path.to_owned(),
        source,
    })?;
    bytes.push(b'\n');
    write_atomic(path, &bytes)
}

impl SessionDir {
    /// The session's `sync.json`; `None` when the session has none (stores not made by
    /// ingest).
    pub fn read_sync(&self) -> Result<Option<SyncRecord>> {
        read_json(&self.path().join(SYNC_FILE))
    }

    /// The session's `sync.json`, which the caller needs: its absence is an error naming
    /// the file and `why` it is needed.
    pub fn require_sync(&self, why: &str) -> Result<SyncRecord> {
        let path = self.path().join(SYNC_FILE);
        self.read_sync()?
            .ok_or_else(|| Error::invalid(&path, "file", format!("missing; {why}")))
    }

    /// Writes `sync.json` (atomically).
    pub fn write_sync(&self, record: &SyncRecord) -> Result<()> {
        write_json(&self.path().join(SYNC_FILE), record)
    }

    /// The session's `video.json`; `None` when the session has no synchronized camera.
    pub fn read_video_index(&self) -> Result<Option<VideoIndex>> {
        let path = self.path().join(VIDEO_FILE);
        let index: Option<VideoIndex> = read_json(&path)?;
        if let Some(v) = &index {
            v.check(&path)?;
        }
        Ok(index)
    }

    /// Writes `video.json` (atomically).
    pub fn write_video_index(&self, index: &VideoIndex) -> Result<()> {
        let path = self.path().join(VIDEO_FILE);
        index.check(&path)?;
        write_json(&path, index)
    }
}
