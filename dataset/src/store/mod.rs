//! The session store: one self-describing, versioned folder per session.
//!
//! ```text
//! STORE/<session_id>/
//!   session.json                  SessionMeta: format version, ids, sensors, provenance
//!   imu.arrow                     synchronized grid (schema::imu_schema)
//!   annotations/intervals.arrow   annotated intervals (schema::intervals_schema)
//!   transcript.arrow              transcript segments + words
//!   weak_labels.arrow             weak labels, one tier per source
//!   predictions.arrow             a model's proposals (segmenter, then captions)
//! ```
//! Every file is replaced atomically. Opening validates the format version and the schema
//! of every table present, so a newer or damaged store fails at open, naming the file.

mod ipc;

pub use ipc::read_any as read_ipc;
pub use ipc::write_batch as write_ipc;

use crate::schema::{
    intervals_schema, predictions_schema, schema_difference, transcript_schema, weak_labels_schema,
};
use crate::tables::predictions::{self, Predictions};
use crate::tables::{intervals, transcript, weak_labels};
use crate::{
    AnnotatedInterval, Error, ImuTable, Result, SessionMeta, TranscriptEntry, WeakLabel,
    write_atomic,
};
use arrow_schema::Schema;
use std::path::{Path, PathBuf};

/// The tables a session directory may hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TableKind {
    /// `imu.arrow`.
    Imu,
    /// `annotations/intervals.arrow`.
    Intervals,
    /// `transcript.arrow`.
    Transcript,
    /// `weak_labels.arrow`.
    WeakLabels,
    /// `predictions.arrow`.
    Predictions,
}

impl TableKind {
    /// All tables.
    pub const ALL: [TableKind; 5] = [
        Self::Imu,
        Self::Intervals,
        Self::Transcript,
        Self::WeakLabels,
        Self::Predictions,
    ];

    /// Path of the table inside a session directory.
    #[must_use]
    pub const fn file_name(self) -> &'static str {
        match self {
            Self::Imu => "imu.arrow",
            Self::Intervals => "annotations/intervals.arrow",
            Self::Transcript => "transcript.arrow",
            Self::WeakLabels => "weak_labels.arrow",
            Self::Predictions => "predictions.arrow",
        }
    }
}

/// Name of the metadata file of a session directory.
pub const SESSION_FILE: &str = "session.json";

/// An opened (validated) session directory.
#[derive(Clone, Debug)]
pub struct SessionDir {
    path: PathBuf,
    meta: SessionMeta,
}

impl SessionDir {
    /// Creates `store/<session_id>/` with its `session.json`; refuses an existing session.
    pub fn create(store: &Path, meta: SessionMeta) -> Result<Self> {
        Self::create_at(&store.join(meta.session_id.as_str()), meta)
    }

    /// Creates a session directory at `path` (a staged folder that is renamed to
    /// `<session_id>` when complete, see `StagedDir`); refuses an existing session.
    pub fn create_at(path: &Path, meta: SessionMeta) -> Result<Self> {
        let path = path.to_owned();
        meta.validate(&path.join(SESSION_FILE))?;
        if path.join(SESSION_FILE).exists() {
            return Err(Error::invalid(
                &path,
                "session_id",
                "a session with this id already exists",
            ));
        }
        fs_err::create_dir_all(path.join("annotations"))?;
        let dir = Self { path, meta };
        dir.write_meta()?;
        Ok(dir)
    }

    /// Opens and validates a session directory: the version of `session.json` and the
    /// schema of every table present.
    pub fn open(path: &Path) -> Result<Self> {
        let meta_path = path.join(SESSION_FILE);
        if !meta_path.is_file() {
            return Err(Error::NotASession {
                path: path.to_owned(),
            });
        }
        let text = fs_err::read_to_string(&meta_path)?;
        // Check the version before the full schema, so a newer file gets the version
        // message instead of a confusing "unknown field" one.
        let version: Option<u32> = serde_json::from_str::<serde_json::Value>(&text)
            .map_err(|source| Error::Json {
                path: meta_path.clone(),
                source,
            })?
            .get("format_version")
            .and_then(serde_json::Value::as_u64)
            .and_then(|v| u32::try_from(v).ok());
        match version {
            Some(v) if v > crate::FORMAT_VERSION => {
                return Err(Error::UnsupportedVersion {
                    path: meta_path,
                    found: v,
                    supported: crate::FORMAT_VERSION,
                });
            }
            None => {
                return Err(Error::invalid(
                    &meta_path,
                    "format_version",
                    "missing or not a number",
                ));
            }
            Some(_) => {}
        }
        let meta: SessionMeta = serde_json::from_str(&text).map_err(|source| Error::Json {
            path: meta_path.clone(),
            source,
        })?;
        meta.validate(&meta_path)?;
        let dir = Self {
            path: path.to_owned(),
            meta,
        };
        for kind in TableKind::ALL {
            let file = dir.table_path(kind);
            if file.exists() {
                let found = ipc::read_schema(&file)?;
                if let Some(detail) = schema_difference(&dir.expected_schema(kind), &found) {
                    // The IMU table's columns follow the sensors session.json lists: either
                    // file may be the one that is wrong.
                    let detail = if kind == TableKind::Imu {
                        format!("{detail} (for the sensors {SESSION_FILE} lists)")
                    } else {
                        detail
                    };
                    return Err(Error::Schema { path: file, detail });
                }
            }
        }
        Ok(dir)
    }

    /// The folder.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The session's metadata.
    #[must_use]
    pub fn meta(&self) -> &SessionMeta {
        &self.meta
    }

    /// Replaces the metadata (validated, written atomically).
    pub fn set_meta(&mut self, meta: SessionMeta) -> Result<()> {
        meta.validate(&self.path.join(SESSION_FILE))?;
        self.meta = meta;
        self.write_meta()
    }

    fn write_meta(&self) -> Result<()> {
        let path = self.path.join(SESSION_FILE);
        let mut json = serde_json::to_vec_pretty(&self.meta).map_err(|source| Error::Json {
            path: path.clone(),
            source,
        })?;
        json.push(b'\n');
        write_atomic(&path, &json)
    }

    /// Full path of a table file.
    #[must_use]
    pub fn table_path(&self, kind: TableKind) -> PathBuf {
        self.path.join(kind.file_name())
    }

    /// Whether a table is present.
    #[must_use]
    pub fn has(&self, kind: TableKind) -> bool {
        self.table_path(kind).is_file()
    }

    fn expected_schema(&self, kind: TableKind) -> Schema {
        match kind {
            TableKind::Imu => {
                crate::schema::imu_schema(&self.meta.sensors, self.meta.sample_rate_hz)
            }
            TableKind::Intervals => intervals_schema(None),
            TableKind::Transcript => transcript_schema(),
            TableKind::WeakLabels => weak_labels_schema(),
            TableKind::Predictions => predictions_schema(),
        }
    }

    fn read(&self, kind: TableKind) -> Result<(PathBuf, arrow_array::RecordBatch)> {
        let path = self.table_path(kind);
        let batch = ipc::read_batch(&path, &self.expected_schema(kind))?;
        Ok((path, batch))
    }

    /// Writes the synchronized IMU; its sensors must be the session's.
    pub fn write_imu(&self, imu: &ImuTable) -> Result<()> {
        let path = self.table_path(TableKind::Imu);
        let mut ours = self.meta.sensors.clone();
        let mut theirs = imu.sensors();
        ours.sort_by_key(|s| s.position);
        theirs.sort_by_key(|s| s.position);
        if ours != theirs {
            return Err(Error::invalid(
                &path,
                "sensors",
                "the IMU table's sensors differ from session.json",
            ));
        }
        ipc::write_batch(&path, &imu.to_batch(&path)?)
    }

    /// Reads the synchronized IMU.
    pub fn read_imu(&self) -> Result<ImuTable> {
        let (path, batch) = self.read(TableKind::Imu)?;
        ImuTable::from_batch(&batch, &self.meta.sensors, self.meta.sample_rate_hz, &path)
    }

    /// Writes the annotated intervals (snapshot), recording the taxonomy version.
    pub fn write_intervals(
        &self,
        rows: &[AnnotatedInterval],
        taxonomy_version: Option<&str>,
    ) -> Result<()> {
        let path = self.table_path(TableKind::Intervals);
        fs_err::create_dir_all(self.path.join("annotations"))?;
        ipc::write_batch(&path, &intervals::to_batch(rows, taxonomy_version, &path)?)
    }

    /// Reads the annotated intervals (empty when none were written yet).
    pub fn read_intervals(&self) -> Result<Vec<AnnotatedInterval>> {
        if !self.has(TableKind::Intervals) {
            return Ok(Vec::new());
        }
        let (path, batch) = self.read(TableKind::Intervals)?;
        intervals::from_batch(&batch, &path)
    }

    /// Writes the transcript.
    pub fn write_transcript(&self, rows: &[TranscriptEntry]) -> Result<()> {
        let path = self.table_path(TableKind::Transcript);
        ipc::write_batch(&path, &transcript::to_batch(rows, &path)?)
    }

    /// Reads the transcript (empty when none was written).
    pub fn read_transcript(&self) -> Result<Vec<TranscriptEntry>> {
        if !self.has(TableKind::Transcript) {
            return Ok(Vec::new());
        }
        let (path, batch) = self.read(TableKind::Transcript)?;
        transcript::from_batch(&batch, &path)
    }

    /// Writes the weak labels.
    pub fn write_weak_labels(&self, rows: &[WeakLabel]) -> Result<()> {
        let path = self.table_path(TableKind::WeakLabels);
        ipc::write_batch(&path, &weak_labels::to_batch(rows, &path)?)
    }

    /// Reads the weak labels (empty when none were written).
    pub fn read_weak_labels(&self) -> Result<Vec<WeakLabel>> {
        if !self.has(TableKind::WeakLabels) {
            return Ok(Vec::new());
        }
        let (path, batch) = self.read(TableKind::WeakLabels)?;
        weak_labels::from_batch(&batch, &path)
    }

    /// Replaces the model's predictions (a generated table, written whole).
    pub fn write_predictions(&self, predictions: &Predictions) -> Result<()> {
        let path = self.table_path(TableKind::Predictions);
        ipc::write_batch(&path, &predictions::to_batch(predictions, &path)?)
    }

    /// Reads the model's predictions (`None` when no model has written any).
    pub fn read_predictions(&self) -> Result<Option<Predictions>> {
        if !self.has(TableKind::Predictions) {
            return Ok(None);
        }
        let (path, batch) = self.read(TableKind::Predictions)?;
        predictions::from_batch(&batch, &path).map(Some)
    }
}

#[cfg(test)]
mod tests;
