//! Ingesting one raw session folder into a session store.
//!
//! ```text
//! RAW/ sensors.toml | sensors.csv   device → position (required)
//!      session.toml                 participant and session ids (optional)
//!      imu/*.csv                    Movella DOT exports, or any CSV layout with
//!      imu_format.toml              its column mapping (see `formats::generic_csv`)
//!      imu.mcap                     (instead of imu/) ROS 2 Imu topics
//! ```
//! The session directory is assembled beside the store and renamed into place when
//! complete: a failed or interrupted ingest leaves no half-written session.

use crate::formats::dot_csv;
use crate::raw::{RawImu, Warning};
use crate::report::{IngestReport, StreamReport};
use crate::sync::imu::{StreamSync, SyncOptions, align_all, reference_model};
use crate::sync::resample::resample;
use crate::{Error, Result};
use narrated_dataset::{
    BodyPosition, Duration, FORMAT_VERSION, ParticipantId, Provenance, Sensor, SensorMap,
    SessionId, SessionMeta,
};
use std::path::{Path, PathBuf};

mod labels;
mod media;
mod write;

use media::{Media, sync_media};
use write::{Assembled, write_store};

/// Grid rate of the synchronized IMU, Hz.
pub const GRID_HZ: f64 = 30.0;

/// How to ingest.
#[derive(Clone, Debug)]
pub struct IngestOptions {
    /// Longest gap between two samples that is still interpolated across, seconds.
    pub max_gap_s: f64,
    /// How synchronization judges its evidence.
    pub sync: SyncOptions,
    /// Simulated sessions: a `truth.json`, or a folder holding `<raw folder
    /// name>/truth.json`, whose true clocks add every stream's true sync error to the
    /// report.
    pub truth_from: Option<PathBuf>,
}

impl Default for IngestOptions {
    fn default() -> Self {
        Self {
            max_gap_s: 0.1,
            sync: SyncOptions::default(),
            truth_from: None,
        }
    }
}

#[derive(serde::Deserialize, Default)]
struct SessionToml {
    participant: Option<String>,
    session: Option<String>,
    date: Option<String>,
    consent: Option<narrated_dataset::Consent>,
}

fn sensor_map(raw_dir: &Path) -> Result<SensorMap> {
    for name in ["sensors.toml", "sensors.csv"] {
        let p = raw_dir.join(name);
        if p.is_file() {
            return Ok(SensorMap::load(&p)?);
        }
    }
    Err(Error::File {
        path: raw_dir.join("sensors.toml"),
        message: "missing sensor map (sensors.toml or sensors.csv)".into(),
    })
}

/// Reads every DOT export in `imu/`, two files at a time.
fn read_exports(raw_dir: &Path) -> Result<Vec<RawImu>> {
    let dir = raw_dir.join("imu");
    let mut files: Vec<PathBuf> = if dir.is_dir() {
        fs_err::read_dir(&dir)?
            .filter_map(std::result::Result::ok)
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv")))
            .collect()
    } else {
        Vec::new()
    };
    files.sort();
    if files.is_empty() {
        // No CSV exports: an MCAP recording with one topic per sensor.
        let mut mcaps: Vec<PathBuf> = fs_err::read_dir(raw_dir)?
            .filter_map(std::result::Result::ok)
            .map(|e| e.path())
            .filter(|p| {
                p.extension()
                    .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
            })
            .collect();
        mcaps.sort();
        if mcaps.is_empty() {
            return Err(Error::File {
                path: dir,
                message: "no IMU exports (imu/*.csv or *.mcap)".into(),
            });
        }
        let mut all = Vec::new();
        for m in mcaps {
            all.extend(crate::formats::mcap::read(&m)?);
        }
        return Ok(all);
    }
    // A lab's own CSV layout, described by imu_format.toml.
    let mapping_file = raw_dir.join("imu_format.toml");
    if mapping_file.is_file() {
        let mapping = crate::formats::generic_csv::CsvMapping::load(&mapping_file)?;
        let mut all = Vec::new();
        for f in &files {
            all.extend(crate::formats::generic_csv::read(f, &mapping)?);
        }
        return Ok(all);
    }
    // A shared queue of files (not fixed halves), so both cores stay busy to the end.
    crate::par::parallel(None, files.len(), |i| dot_csv::read(&files[i]))
        .into_iter()
        .collect()
}

/// Ingests `raw_dir` into `store`; returns the session directory and its report.
/// The stages, in order: [`read_streams`] (read and map), [`reference_index`] (the
/// session clock), align, resample, [`sync_media`] (recorder and camera), [`write_store`].
#[allow(clippy::too_many_lines)] // align and resample share the per-stream reports
pub fn ingest(
    raw_dir: &Path,
    store: &Path,
    opts: &IngestOptions,
) -> Result<(PathBuf, IngestReport)> {
    let map = sensor_map(raw_dir)?;
    let meta_toml: SessionToml = match fs_err::read_to_string(raw_dir.join("session.toml")) {
        Ok(text) => toml::from_str(&text).map_err(|e| Error::File {
            path: raw_dir.join("session.toml"),
            message: e.to_string(),
        })?,
        Err(_) => SessionToml::default(),
    };
    let folder = raw_dir.file_name().map_or_else(
        || "session".to_owned(),
        |n| n.to_string_lossy().into_owned(),
    );
    let session_id = SessionId::new(meta_toml.session.clone().unwrap_or(folder.clone()))?;
    let participant = ParticipantId::new(meta_toml.participant.clone().unwrap_or(folder))?;

    let mut warnings: Vec<Warning> = Vec::new();
    let streams = read_streams(raw_dir, &map, &mut warnings)?;
    let ref_idx = reference_index(&streams);
    let reference = &streams[ref_idx].1;
    // What the terminal summary repeats: every doubt about a stream's clock or coverage.
    let mut highlights: Vec<String> = Vec::new();
    let views: Vec<(BodyPosition, &RawImu)> = streams.iter().map(|(p, r)| (*p, r)).collect();
    let ref_model = reference_model(reference);
    let duration = ref_model.to_session(*reference.device_time_s.last().unwrap_or(&0.0));
    let mut aligned = align_all(&views, ref_idx, &opts.sync);
    crate::sync::gestures::correct_arms(&views, &mut aligned, ref_idx, duration, &opts.sync);
    crate::sync::gestures::cross_check(&views, &mut aligned, duration, &opts.sync);
    let methods = crate::sync::shared::share_clocks(&views, ref_idx, &mut aligned);
    let mut syncs: Vec<Option<StreamSync>> = Vec::new();
    for ((pos, raw), result) in streams.iter().zip(aligned) {
        match result {
            Ok(s) => {
                highlights.extend(s.notes.iter().cloned());
                warnings.extend(s.notes.iter().map(|n| Warning {
                    file: raw.source.display().to_string(),
                    line: None,
                    message: n.clone(),
                }));
                syncs.push(Some(s));
            }
            Err(reason) if std::ptr::eq(raw, reference) => {
                return Err(Error::Sync {
                    session: raw_dir.to_owned(),
                    reason,
                });
            }
            Err(message) => {
                highlights.push(format!("{pos} left out: {message}"));
                warnings.push(Warning {
                    file: raw.source.display().to_string(),
                    line: None,
                    message: format!("{pos} left out: {message}"),
                });
                syncs.push(None);
            }
        }
    }
    let n = (duration * GRID_HZ).floor() as usize + 1;
    let grid: Vec<f64> = (0..n).map(|k| k as f64 / GRID_HZ).collect();
    let mut positions = Vec::new();
    let mut sensors = Vec::new();
    let mut reports = Vec::new();
    for (((pos, raw), sync), method) in streams.iter().zip(&syncs).zip(&methods) {
        let entry = lookup(&map, raw)?;
        let sensor = Sensor {
            device_tag: raw.device.clone(),
            mac: entry.mac.clone(),
            position: *pos,
            channels: raw.groups.clone(),
        };
        let mut report = StreamReport::new(raw, *pos, sync.as_ref(), &ref_model, duration);
        report.sync_method = method.map(crate::sync::shared::SyncMethod::code);
        reports.push(report);
        let Some(sync) = sync else { continue };
        positions.push(resample(
            raw,
            &sync.fit.model,
            &grid,
            opts.max_gap_s,
            sensor.clone(),
        ));
        sensors.push(sensor);
    }
    let taxonomy = narrated_dataset::Taxonomy::default_v1();
    let intervals = labels::intervals(&streams, &syncs, duration, &taxonomy, &mut warnings);
    if !intervals.is_empty() {
        highlights.push(format!(
            "{} expert intervals from the label column (taxonomy {})",
            intervals.len(),
            taxonomy.version()
        ));
    }
    let before = warnings.len();
    coverage_warnings(&reports, &mut warnings);
    let meta = SessionMeta {
        format_version: FORMAT_VERSION,
        session_id: session_id.clone(),
        participant,
        date: meta_toml.date.clone(),
        sample_rate_hz: GRID_HZ,
        duration_ns: Duration::from_secs_f64(duration),
        sensors,
        provenance: Provenance {
            tool: format!("narrated-ingest {}", env!("CARGO_PKG_VERSION")),
            command: format!("ingest {}", raw_dir.display()),
            sources: streams
                .iter()
                .map(|(_, r)| {
                    r.source
                        .strip_prefix(raw_dir)
                        .unwrap_or(&r.source)
                        .display()
                        .to_string()
                })
                .collect(),
        },
        consent: meta_toml.consent.clone(),
    };
    let Media {
        reports: mut media,
        recorder,
        video_index,
    } = sync_media(raw_dir, &streams, &syncs, duration, opts, &mut warnings)?;
    highlights.extend(
        warnings[before..]
            .iter()
            .filter(|w| w.line.is_none())
            .map(|w| w.message.clone()),
    );
    if let Some(truth) = truth_for(raw_dir, opts)? {
        let imu: Vec<_> = streams
            .iter()
            .zip(&syncs)
            .map(|((p, _), s)| (*p, s.as_ref().map(|s| s.fit.model)))
            .collect();
        let kinds: Vec<_> = media.iter().map(|m| (m.kind, m.model)).collect();
        let (imu_errors, media_errors) = crate::sync::truth::errors(&truth, &imu, &kinds);
        for (r, e) in reports.iter_mut().zip(imu_errors) {
            r.true_error_ms = e;
        }
        for (m, e) in media.iter_mut().zip(media_errors) {
            m.true_error_ms = e;
        }
    }
    let report = IngestReport {
        media,
        session: session_id.to_string(),
        raw_dir: raw_dir.display().to_string(),
        reference: streams[ref_idx].1.device.clone(),
        grid_hz: GRID_HZ,
        duration_s: duration,
        streams: reports,
        warnings,
        highlights,
    };

    let target = write_store(
        store,
        Assembled {
            meta,
            grid: &grid,
            positions,
            streams: &streams,
            syncs: &syncs,
            report: &report,
            recorder: recorder.as_ref(),
            video_index: video_index.as_ref(),
            duration,
            intervals: (!intervals.is_empty()).then(|| (intervals, taxonomy.version().to_owned())),
        },
    )?;
    Ok((target, report))
}

/// Reads every IMU export of `raw_dir`, each mapped to its body position (sorted by
/// position); warnings for rate mismatches and for mapped sensors without a recording.
fn read_streams(
    raw_dir: &Path,
    map: &SensorMap,
    warnings: &mut Vec<Warning>,
) -> Result<Vec<(BodyPosition, RawImu)>> {
    let mut streams: Vec<(BodyPosition, RawImu)> = Vec::new();
    for raw in read_exports(raw_dir)? {
        let entry = lookup(map, &raw).map_err(|e| Error::File {
            path: raw.source.clone(),
            message: e.to_string(),
        })?;
        if streams.iter().any(|(p, _)| *p == entry.position) {
            return Err(Error::File {
                path: raw.source.clone(),
                message: format!("a second recording for position {}", entry.position),
            });
        }
        warnings.extend(raw.warnings.iter().cloned());
        if let (Some(d), Some(m)) = (raw.stats.declared_rate_hz, raw.stats.measured_rate_hz)
            && (m - d).abs() > 0.02 * d
        {
            warnings.push(Warning {
                file: raw.source.display().to_string(),
                line: None,
                message: format!("declares {d} Hz but samples at {m:.2} Hz"),
            });
        }
        streams.push((entry.position, raw));
    }
    for e in map.entries() {
        if !streams.iter().any(|(p, _)| *p == e.position) {
            warnings.push(Warning {
                file: "sensors.toml".into(),
                line: None,
                message: format!("sensor {} ({}) has no recording", e.tag, e.position),
            });
        }
    }
    streams.sort_by_key(|(p, _)| *p);
    Ok(streams)
}

/// The reference stream, whose device clock becomes the session clock.
fn reference_index(streams: &[(BodyPosition, RawImu)]) -> usize {
    // The reference: the trunk sees every jump most clearly — among the streams that cover
    // the session (the session clock and length are the reference's: a trunk sensor that
    // died after two minutes must not cut the session to two).
    let priority = [
        BodyPosition::Pelvis,
        BodyPosition::Chest,
        BodyPosition::ThighLeft,
        BodyPosition::ThighRight,
        BodyPosition::Head,
    ];
    let span = |r: &RawImu| {
        r.device_time_s.last().copied().unwrap_or(0.0)
            - r.device_time_s.first().copied().unwrap_or(0.0)
    };
    let longest = streams.iter().map(|(_, r)| span(r)).fold(0.0, f64::max);
    let covers = |i: usize| span(&streams[i].1) >= 0.9 * longest;
    priority
        .iter()
        .find_map(|p| {
            streams
                .iter()
                .position(|(q, _)| q == p)
                .filter(|&i| covers(i))
        })
        .or_else(|| (0..streams.len()).find(|&i| covers(i)))
        .unwrap_or(0)
}

/// A stream that starts this much later or ends this much earlier than the session's
/// others is reported: a sensor that died, was switched on late, or an export cut short.
const SHORT_COVERAGE_S: f64 = 10.0;

/// Warnings for streams that cover much less of the session than the others.
fn coverage_warnings(reports: &[crate::report::StreamReport], warnings: &mut Vec<Warning>) {
    let spans: Vec<(f64, f64)> = reports.iter().filter_map(|r| r.coverage_s).collect();
    let (Some(first), Some(last)) = (
        spans.iter().map(|s| s.0).min_by(f64::total_cmp),
        spans.iter().map(|s| s.1).max_by(f64::total_cmp),
    ) else {
        return;
    };
    for r in reports {
        let Some((a, b)) = r.coverage_s else { continue };
        let (late, early) = (a - first, last - b);
        if late > SHORT_COVERAGE_S || early > SHORT_COVERAGE_S {
            let mut what = Vec::new();
            if late > SHORT_COVERAGE_S {
                what.push(format!("starts {late:.1} s late"));
            }
            if early > SHORT_COVERAGE_S {
                what.push(format!("ends {early:.1} s early"));
            }
            warnings.push(Warning {
                file: r.file.clone(),
                line: None,
                message: format!(
                    "{}: covers {a:.1}–{b:.1} s of the session's {first:.1}–{last:.1} s: {}",
                    r.position,
                    what.join(" and ")
                ),
            });
        }
    }
}

/// The true clocks to judge this session against, when asked for.
fn truth_for(
    raw_dir: &Path,
    opts: &IngestOptions,
) -> Result<Option<crate::sync::truth::TrueClocks>> {
    let Some(from) = &opts.truth_from else {
        return Ok(None);
    };
    let file = if from.is_dir() {
        let name = raw_dir.file_name().unwrap_or(raw_dir.as_os_str());
        [from.join(name).join("truth.json"), from.join("truth.json")]
            .into_iter()
            .find(|p| p.is_file())
            .ok_or_else(|| Error::File {
                path: from.join(name).join("truth.json"),
                message: "no truth file for this session (--truth-from)".into(),
            })?
    } else {
        from.clone()
    };
    crate::sync::truth::TrueClocks::read(&file).map(Some)
}

fn to_json(v: &impl serde::Serialize) -> Result<Vec<u8>> {
    let mut b = serde_json::to_vec_pretty(v).map_err(|e| Error::File {
        path: PathBuf::from("<json>"),
        message: e.to_string(),
    })?;
    b.push(b'\n');
    Ok(b)
}

/// The sensor-map entry of a stream: by device tag, by the last segment of an MCAP topic
/// (`/imu/DOT-1` → `DOT-1`), or by the topic's `frame_id`.
fn lookup<'m>(map: &'m SensorMap, raw: &RawImu) -> Result<&'m narrated_dataset::SensorMapEntry> {
    let tail = raw.device.rsplit('/').next().unwrap_or(&raw.device);
    let frame = raw.metadata.get("frame_id").map(String::as_str);
    [Some(raw.device.as_str()), Some(tail), frame]
        .into_iter()
        .flatten()
        .find_map(|d| map.lookup(d).ok())
        .map_or_else(|| Ok(map.lookup(&raw.device)?), Ok)
}
