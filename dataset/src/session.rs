//! `session.json`: what a session directory holds and where it came from.

use crate::{BodyPosition, Duration, Error, ParticipantId, Result, Sensor, SessionId};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::Path;

/// The session-store format version this build writes, and the newest it reads.
///
/// Bump it when a file's layout or a table's schema changes incompatibly; readers refuse
/// anything newer instead of misreading it. Version 2 added `consent` to `session.json`
/// (optional, so version-1 stores still open).
pub const FORMAT_VERSION: u32 = 2;

/// The self-description of one session directory (`session.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionMeta {
    /// Session-store format version (see [`FORMAT_VERSION`]).
    pub format_version: u32,
    /// The session's id (also its folder name).
    pub session_id: SessionId,
    /// The participant's pseudonym.
    pub participant: ParticipantId,
    /// Recording date (ISO 8601 `YYYY-MM-DD`), where known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub date: Option<String>,
    /// Rate of the synchronized IMU grid in Hz (30 for the paper's data).
    pub sample_rate_hz: f64,
    /// Length of the synchronized recording.
    pub duration_ns: Duration,
    /// The session's sensors, one per body position, in canonical position order.
    pub sensors: Vec<Sensor>,
    /// Where the data came from and what made this directory.
    pub provenance: Provenance,
    /// What the participant consented to (from the raw session's `session.toml`), where known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub consent: Option<Consent>,
}

/// A participant's consent, as the lab recorded it. Release builds obey it: a withdrawn
/// participant appears in no file, raw media only where allowed.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(clippy::struct_excessive_bools)] // consent is a set of independent yes/no answers
pub struct Consent {
    /// IMU data and annotations may be released.
    #[serde(default = "yes")]
    pub data_release: bool,
    /// Transcripts of the participant's speech may be released.
    #[serde(default)]
    pub transcript_release: bool,
    /// Raw audio may leave the lab.
    #[serde(default)]
    pub audio_release: bool,
    /// Raw video may leave the lab.
    #[serde(default)]
    pub video_release: bool,
    /// Consent withdrawn: nothing of this participant may be released.
    #[serde(default)]
    pub withdrawn: bool,
}

fn yes() -> bool {
    true
}

/// Provenance of a session directory.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// Tool and version that wrote the directory, e.g. `narrated 0.1.0`.
    pub tool: String,
    /// Command line or pipeline step that produced it.
    #[serde(default)]
    pub command: String,
    /// Raw input files, relative to the raw session folder.
    #[serde(default)]
    pub sources: Vec<String>,
}

impl SessionMeta {
    /// The metadata of a new session in the current format: no date, consent or
    /// provenance yet (set the fields that apply).
    #[must_use]
    pub fn new(
        session_id: SessionId,
        participant: ParticipantId,
        sample_rate_hz: f64,
        duration: Duration,
        sensors: Vec<Sensor>,
    ) -> Self {
        Self {
            format_version: FORMAT_VERSION,
            session_id,
            participant,
            date: None,
            sample_rate_hz,
            duration_ns: duration,
            sensors,
            provenance: Provenance::default(),
            consent: None,
        }
    }

    /// Body positions present, in canonical order.
    #[must_use]
    pub fn positions(&self) -> Vec<BodyPosition> {
        let set: BTreeSet<_> = self.sensors.iter().map(|s| s.position).collect();
        set.into_iter().collect()
    }

    /// The sensor worn at `position`, if any.
    #[must_use]
    pub fn sensor_at(&self, position: BodyPosition) -> Option<&Sensor> {
        self.sensors.iter().find(|s| s.position == position)
    }

    /// Checks the invariants serde cannot: version, one sensor per position, rate, duration.
    /// `path` names the file in errors.
    pub fn validate(&self, path: &Path) -> Result<()> {
        if self.format_version > FORMAT_VERSION || self.format_version == 0 {
            return Err(Error::UnsupportedVersion {
                path: path.to_owned(),
                found: self.format_version,
                supported: FORMAT_VERSION,
            });
        }
        if !self.sensors.is_sorted_by_key(|s| s.position) {
            return Err(Error::invalid(
                path,
                "sensors",
                "must be listed in canonical position order",
            ));
        }
        let mut seen = BTreeSet::new();
        let mut tags = BTreeSet::new();
        for (i, s) in self.sensors.iter().enumerate() {
            if !seen.insert(s.position) {
                return Err(Error::invalid(
                    path,
                    format!("sensors[{i}].position"),
                    format!("position `{}` is used by more than one sensor", s.position),
                ));
            }
            if !tags.insert(s.device_tag.as_str()) {
                return Err(Error::invalid(
                    path,
                    format!("sensors[{i}].device_tag"),
                    format!("device `{}` appears twice", s.device_tag),
                ));
            }
            if s.channels.is_empty() {
                return Err(Error::invalid(
                    path,
                    format!("sensors[{i}].channels"),
                    "a sensor must provide at least one channel group",
                ));
            }
        }
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz > 0.0) {
            return Err(Error::invalid(
                path,
                "sample_rate_hz",
                "must be a positive number",
            ));
        }
        if self.duration_ns.ns() < 0 {
            return Err(Error::invalid(path, "duration_ns", "must not be negative"));
        }
        Ok(())
    }
}
