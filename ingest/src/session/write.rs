//! Writing a session's store entry: staged beside the store, renamed into place when
//! complete.

use super::media::session_wav;
use super::{GRID_HZ, to_json};
use crate::raw::RawImu;
use crate::report::IngestReport;
use crate::sync::imu::StreamSync;
use crate::{Error, Result};
use narrated_dataset::sync::{SyncEntry, SyncRecord, VideoIndex};
use narrated_dataset::{
    BodyPosition, ImuTable, PositionChannels, SessionDir, SessionMeta, StagedDir, write_atomic,
};
use std::path::{Path, PathBuf};

/// Everything a store entry is written from (moved in: the meta and the grids are
/// written, not kept).
pub(super) struct Assembled<'a> {
    pub(super) meta: SessionMeta,
    pub(super) grid: &'a [f64],
    pub(super) positions: Vec<PositionChannels>,
    pub(super) streams: &'a [(BodyPosition, RawImu)],
    pub(super) syncs: &'a [Option<StreamSync>],
    pub(super) report: &'a IngestReport,
    pub(super) recorder: Option<&'a (crate::media::Audio, crate::sync::model::ClockModel)>,
    pub(super) video_index: Option<&'a VideoIndex>,
    pub(super) duration: f64,
    /// Expert intervals from a label column, and the taxonomy version of their classes.
    pub(super) intervals: Option<(Vec<narrated_dataset::AnnotatedInterval>, String)>,
}

/// Writes the session's entry under a staged name beside it and renames it into place:
/// a failure or a kill leaves no half-written session in the store.
pub(super) fn write_store(store: &Path, a: Assembled<'_>) -> Result<PathBuf> {
    let id = a.meta.session_id.clone();
    fs_err::create_dir_all(store)?;
    let target = store.join(id.as_str());
    if target.exists() {
        return Err(Error::File {
            path: target,
            message: "session already in the store; remove it to ingest again".into(),
        });
    }
    let staged = StagedDir::new(&target)?;
    let dir = SessionDir::create_at(staged.path(), a.meta)?;
    dir.write_imu(&ImuTable {
        sample_rate_hz: GRID_HZ,
        t_ns: a.grid.iter().map(|t| (t * 1e9).round() as i64).collect(),
        positions: a.positions,
    })?;
    if let Some((rows, taxonomy_version)) = &a.intervals {
        dir.write_intervals(rows, Some(taxonomy_version))?;
    }
    dir.write_sync(&SyncRecord {
        streams: a
            .streams
            .iter()
            .zip(a.syncs)
            .map(|((p, _), s)| SyncEntry {
                position: *p,
                sync: s.clone(),
            })
            .collect(),
    })?;
    fs_err::create_dir_all(dir.path().join("report"))?;
    write_atomic(dir.path().join("report/quality.json"), &to_json(a.report)?)?;
    write_atomic(
        dir.path().join("report/summary.txt"),
        a.report.summary().as_bytes(),
    )?;
    write_atomic(
        dir.path().join("report/availability.svg"),
        a.report.availability_svg().as_bytes(),
    )?;
    let traces: Vec<(
        BodyPosition,
        &RawImu,
        Option<crate::sync::model::ClockModel>,
    )> = a
        .streams
        .iter()
        .zip(a.syncs)
        .map(|((p, r), s)| (*p, r, s.as_ref().map(|s| s.fit.model)))
        .collect();
    write_atomic(
        dir.path().join("report/sync.svg"),
        crate::report::sync_svg(id.as_str(), 0.0, &traces).as_bytes(),
    )?;
    // The raw exports, as read, beside the synchronized grid.
    fs_err::create_dir_all(dir.path().join("imu_raw"))?;
    let mut copied = std::collections::BTreeSet::new();
    for (_, r) in a.streams {
        if copied.insert(r.source.clone())
            && let Some(name) = r.source.file_name()
        {
            fs_err::copy(&r.source, dir.path().join("imu_raw").join(name))?;
        }
    }
    if let Some((audio, model)) = a.recorder {
        write_atomic(
            dir.path().join("audio.wav"),
            &session_wav(audio, model, a.duration),
        )?;
    }
    if let Some(v) = a.video_index {
        dir.write_video_index(v)?;
    }
    staged.commit()?;
    Ok(target)
}
