//! The sensor map a lab writes next to a recording: which device was worn where.
//!
//! `sensors.toml`:
//! ```toml
//! [[sensor]]
//! tag = "DOT-1A2B"               # the DeviceTag the vendor app writes (or the MCAP topic)
//! mac = "D4:22:CD:00:1A:2B"      # optional
//! position = "wrist_r"           # a position code, display name or the paper's "wrist(r)"
//! ```
//! or `sensors.csv` with the header `tag,mac,position`. Unknown positions, a position or
//! device used twice, and lookups of devices the map does not list are errors that name
//! the file and the entry.

use crate::{BodyPosition, Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One device → position entry.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorMapEntry {
    /// Device tag.
    pub tag: String,
    /// Bluetooth MAC address, if known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mac: Option<String>,
    /// Body position (any accepted spelling; stored as the code).
    #[serde(with = "position_text")]
    pub position: BodyPosition,
}

mod position_text {
    use crate::BodyPosition;
    use serde::{Deserialize, Deserializer, Serializer};

    #[allow(clippy::trivially_copy_pass_by_ref)] // serde's `with` signature
    pub fn serialize<S: Serializer>(p: &BodyPosition, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(p.code())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<BodyPosition, D::Error> {
        String::deserialize(d)?
            .parse()
            .map_err(serde::de::Error::custom)
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SensorMapFile {
    #[serde(default)]
    sensor: Vec<SensorMapEntry>,
}

/// A validated sensor map.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SensorMap {
    path: PathBuf,
    entries: Vec<SensorMapEntry>,
}

impl SensorMap {
    /// Validates entries read from `path` (named in errors).
    pub fn new(entries: Vec<SensorMapEntry>, path: &Path) -> Result<Self> {
        let mut positions = BTreeMap::new();
        let mut devices = BTreeMap::new();
        for (i, e) in entries.iter().enumerate() {
            if e.tag.trim().is_empty() {
                return Err(Error::invalid(
                    path,
                    format!("sensor[{i}].tag"),
                    "must not be empty",
                ));
            }
            if let Some(j) = positions.insert(e.position, i) {
                return Err(Error::invalid(
                    path,
                    format!("sensor[{i}].position"),
                    format!(
                        "position `{}` is already used by sensor[{j}] ({})",
                        e.position, entries[j].tag
                    ),
                ));
            }
            for key in std::iter::once(e.tag.to_ascii_lowercase())
                .chain(e.mac.iter().map(|m| m.to_ascii_lowercase()))
            {
                if let Some(j) = devices.insert(key.clone(), i) {
                    return Err(Error::invalid(
                        path,
                        format!("sensor[{i}]"),
                        format!("device `{key}` is already listed as sensor[{j}]"),
                    ));
                }
            }
        }
        Ok(Self {
            path: path.to_owned(),
            entries,
        })
    }

    /// Reads `sensors.toml` or `sensors.csv` (by extension).
    pub fn load(path: &Path) -> Result<Self> {
        let text = fs_err::read_to_string(path)?;
        let is_csv = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
        let entries = if is_csv {
            parse_csv(&text, path)?
        } else {
            toml::from_str::<SensorMapFile>(&text)
                .map_err(|e| Error::Toml {
                    path: path.to_owned(),
                    source: Box::new(e),
                })?
                .sensor
        };
        Self::new(entries, path)
    }

    /// The map as `sensors.toml` text.
    #[must_use]
    pub fn to_toml_string(&self) -> String {
        toml::to_string(&SensorMapFile {
            sensor: self.entries.clone(),
        })
        .unwrap_or_default()
    }

    /// The entries, in file order.
    #[must_use]
    pub fn entries(&self) -> &[SensorMapEntry] {
        &self.entries
    }

    /// The entry of a device, looked up by tag or MAC (case-insensitive).
    pub fn lookup(&self, device: &str) -> Result<&SensorMapEntry> {
        let d = device.trim();
        self.entries
            .iter()
            .find(|e| {
                e.tag.eq_ignore_ascii_case(d)
                    || e.mac.as_deref().is_some_and(|m| m.eq_ignore_ascii_case(d))
            })
            .ok_or_else(|| {
                Error::invalid(
                    &self.path,
                    "sensor",
                    format!(
                        "device `{d}` is not in the sensor map (known: {})",
                        self.entries
                            .iter()
                            .map(|e| e.tag.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
            })
    }
}

/// Reads a `tag,position[,mac]` table (RFC 4180 quoting, `#` comment lines).
fn parse_csv(text: &str, path: &Path) -> Result<Vec<SensorMapEntry>> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let line_of = |p: Option<&csv::Position>| format!("line {}", p.map_or(1, csv::Position::line));
    let mut records = reader
        .records()
        .map(|r| r.map_err(|e| Error::invalid(path, line_of(e.position()), e.to_string())))
        .filter(|r| r.as_ref().map_or(true, |r| r.iter().any(|c| !c.is_empty())));
    let Some(header) = records.next().transpose()? else {
        return Ok(Vec::new());
    };
    let cols: Vec<String> = header.iter().map(str::to_ascii_lowercase).collect();
    let col = |name: &str| cols.iter().position(|c| c == name);
    let (Some(tag), Some(position)) = (col("tag"), col("position")) else {
        return Err(Error::invalid(
            path,
            line_of(header.position()),
            "header must name the columns `tag` and `position` (and optionally `mac`)",
        ));
    };
    let mac = col("mac");
    records
        .map(|record| {
            let record = record?;
            let field = |k: usize| record.get(k).unwrap_or("");
            let at = line_of(record.position());
            Ok(SensorMapEntry {
                tag: field(tag).to_owned(),
                mac: mac.map(field).filter(|m| !m.is_empty()).map(str::to_owned),
                position: field(position)
                    .parse()
                    .map_err(|e: Error| Error::invalid(path, &at, e.to_string()))?,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        fs_err::write(&p, text).unwrap();
        p
    }

    #[test]
    fn toml_and_csv_maps_and_their_errors() {
        let dir = tempfile::tempdir().unwrap();
        let toml = write(
            dir.path(),
            "sensors.toml",
            "[[sensor]]\ntag = \"DOT-1\"\nmac = \"D4:22:CD:00:00:01\"\nposition = \"wrist(r)\"\n\n[[sensor]]\ntag = \"DOT-2\"\nposition = \"Thigh (left)\"\n",
        );
        let map = SensorMap::load(&toml).unwrap();
        assert_eq!(
            map.lookup("d4:22:cd:00:00:01").unwrap().position,
            BodyPosition::WristRight
        );
        assert_eq!(
            map.lookup("dot-2").unwrap().position,
            BodyPosition::ThighLeft
        );
        let err = map.lookup("DOT-9").unwrap_err().to_string();
        assert!(
            err.contains("sensors.toml") && err.contains("DOT-9") && err.contains("DOT-1"),
            "{err}"
        );
        let again =
            SensorMap::load(&write(dir.path(), "again.toml", &map.to_toml_string())).unwrap();
        assert_eq!(again.entries(), map.entries());

        let csv = write(
            dir.path(),
            "sensors.csv",
            "tag,mac,position\nA,,head\nB,00:11,chest\n",
        );
        assert_eq!(SensorMap::load(&csv).unwrap().entries().len(), 2);
        // Quoted cells (a tag holding the delimiter), comment lines, blank lines.
        let quoted = write(
            dir.path(),
            "quoted.csv",
            "# lab A, 2026\n\"tag\",\"position\"\n\"DOT, spare\",head\n\nC,\"chest\"\n",
        );
        let entries = SensorMap::load(&quoted).unwrap().entries().to_vec();
        assert_eq!(entries.len(), 2);
        assert_eq!(entries[0].tag, "DOT, spare");
        assert_eq!(entries[1].position, BodyPosition::Chest);
        let bad = write(dir.path(), "bad.csv", "tag,position\nA,head\nB,elbow\n");
        let err = SensorMap::load(&bad).unwrap_err().to_string();
        assert!(
            err.contains("bad.csv") && err.contains("line 3") && err.contains("elbow"),
            "{err}"
        );
        let dup = write(
            dir.path(),
            "dup.toml",
            "[[sensor]]\ntag = \"A\"\nposition = \"head\"\n[[sensor]]\ntag = \"B\"\nposition = \"head\"\n",
        );
        let err = SensorMap::load(&dup).unwrap_err().to_string();
        assert!(
            err.contains("sensor[1].position") && err.contains("already used by sensor[0]"),
            "{err}"
        );
        let err = SensorMap::load(&dir.path().join("missing.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("missing.toml"), "{err}");
    }
}
