//! Export: session directories → size-bounded Arrow IPC shards with an `index.json`, the
//! contract between the dataset and everything that learns from it (our trainer, pyarrow,
//! polars; DuckDB and Hugging Face `datasets` read the release's Parquet instead).
//!
//! ```text
//! SHARDS/index.json                      shards, sessions, row counts, sha256 of every file
//! SHARDS/taxonomy.toml                   the taxonomy the class ids refer to
//! SHARDS/shard-00000/sessions.arrow      one row per session
//!                    imu.arrow           the synchronized grids, all sessions of the shard
//!                    intervals.arrow     annotated intervals with class ids
//!                    transcript.arrow    transcript segments and words
//!                    weak_labels.arrow   weak labels
//! ```
//! The IMU table is wide with a fixed schema over all 15 positions × `acc, free_acc, gyr,
//! quat` plus a validity mask per position (nulls where a session lacks a sensor or a
//! channel): a 20 s training window of one session is one contiguous row slice — no join,
//! no pivot — and shards concatenate without schema reconciliation. Shards hold whole
//! sessions in id order; output is byte-identical for the same stores.

mod tables;

use crate::{Error, Result};
use narrated_dataset::{SessionDir, Taxonomy, write_atomic};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Format tag of `index.json`.
pub const INDEX_FORMAT: &str = "narrated.shards/1";

/// The taxonomy's file name in a shards folder.
pub const TAXONOMY_FILE: &str = "taxonomy.toml";

/// One file of a shard.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardFile {
    /// Path relative to the shards folder.
    pub file: String,
    /// Rows.
    pub rows: usize,
    /// Bytes.
    pub bytes: u64,
    /// Lower-case hex sha256.
    pub sha256: String,
}

/// One shard.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Shard {
    /// Folder name, `shard-00000`.
    pub name: String,
    /// Session ids, in order.
    pub sessions: Vec<String>,
    /// Its tables by name.
    pub tables: std::collections::BTreeMap<String, ShardFile>,
}

/// `index.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardIndex {
    /// Always [`INDEX_FORMAT`].
    pub format: String,
    /// Schema version of the tables.
    pub schema_version: String,
    /// Taxonomy version the class ids refer to.
    pub taxonomy_version: String,
    /// The taxonomy itself (`taxonomy.toml`; absent in exports older than it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub taxonomy_file: Option<ShardFile>,
    /// Sessions whose validation errors were allowed (`--allow-invalid`), with the count.
    pub invalid_sessions_allowed: Vec<(String, usize)>,
    /// The shards.
    pub shards: Vec<Shard>,
}

/// What to export.
#[derive(Clone, Debug)]
pub struct ExportOptions {
    /// Largest shard, bytes (a single session larger than this gets a shard of its own).
    pub max_shard_bytes: u64,
}

impl Default for ExportOptions {
    fn default() -> Self {
        Self {
            max_shard_bytes: 128 << 20,
        }
    }
}

/// Exports `sessions` (sorted by id) into `out`; `invalid` lists sessions exported despite
/// validation errors, with their error counts, to be recorded in the index.
pub fn export(
    sessions: &[SessionDir],
    taxonomy: &Taxonomy,
    invalid: &[(String, usize)],
    out: &Path,
    opts: &ExportOptions,
) -> Result<ShardIndex> {
    let mut sessions: Vec<&SessionDir> = sessions.iter().collect();
    sessions.sort_by(|a, b| a.meta().session_id.cmp(&b.meta().session_id));
    if let Some(w) = sessions
        .windows(2)
        .find(|w| w[0].meta().session_id == w[1].meta().session_id)
    {
        return Err(Error::invalid(w[1].path(), "session_id", "exported twice"));
    }
    // Pack whole sessions greedily by the size of their IMU tables.
    let mut groups: Vec<Vec<&SessionDir>> = Vec::new();
    let mut size = 0u64;
    for s in sessions {
        let bytes =
            fs_err::metadata(s.table_path(narrated_dataset::TableKind::Imu)).map_or(0, |m| m.len());
        if groups.is_empty() || (size + bytes > opts.max_shard_bytes && size > 0) {
            groups.push(Vec::new());
            size = 0;
        }
        size += bytes;
        if let Some(g) = groups.last_mut() {
            g.push(s);
        }
    }
    // Built beside `out` and renamed into place: no half-written export, no stale shards.
    let staged = narrated_dataset::StagedDir::new(out)?;
    let index = write_shards(&groups, taxonomy, invalid, staged.path())?;
    staged.commit()?;
    Ok(index)
}

fn write_shards(
    groups: &[Vec<&SessionDir>],
    taxonomy: &Taxonomy,
    invalid: &[(String, usize)],
    out: &Path,
) -> Result<ShardIndex> {
    let mut shards = Vec::new();
    for (i, group) in groups.iter().enumerate() {
        let name = format!("shard-{i:05}");
        let dir = out.join(&name);
        fs_err::create_dir_all(&dir)?;
        let mut tables = std::collections::BTreeMap::new();
        for (table, batch) in tables::build(group, taxonomy)? {
            let rel = format!("{name}/{table}.arrow");
            let path = out.join(&rel);
            narrated_dataset::write_ipc(&path, &batch)?;
            let bytes = fs_err::metadata(&path)?.len();
            tables.insert(
                table.to_owned(),
                ShardFile {
                    file: rel,
                    rows: batch.num_rows(),
                    bytes,
                    sha256: sha256_hex(&fs_err::read(&path)?),
                },
            );
        }
        shards.push(Shard {
            name,
            sessions: group
                .iter()
                .map(|s| s.meta().session_id.to_string())
                .collect(),
            tables,
        });
    }
    let toml = taxonomy.to_toml_string();
    write_atomic(out.join(TAXONOMY_FILE), toml.as_bytes())?;
    let index = ShardIndex {
        format: INDEX_FORMAT.to_owned(),
        schema_version: narrated_dataset::schema::SCHEMA_VERSION.to_owned(),
        taxonomy_version: taxonomy.version().to_owned(),
        taxonomy_file: Some(ShardFile {
            file: TAXONOMY_FILE.to_owned(),
            rows: taxonomy.len(),
            bytes: toml.len() as u64,
            sha256: sha256_hex(toml.as_bytes()),
        }),
        invalid_sessions_allowed: invalid.to_vec(),
        shards,
    };
    let mut json = serde_json::to_vec_pretty(&index).map_err(|source| Error::Json {
        path: out.join("index.json"),
        source,
    })?;
    json.push(b'\n');
    write_atomic(out.join("index.json"), &json)?;
    Ok(index)
}

/// Opens every session under `paths` (a session directory, or a store of them).
pub fn collect_sessions(paths: &[PathBuf]) -> Result<Vec<SessionDir>> {
    let mut out = Vec::new();
    for p in paths {
        if p.join(narrated_dataset::SESSION_FILE).is_file() {
            out.push(SessionDir::open(p)?);
            continue;
        }
        let mut entries: Vec<PathBuf> = fs_err::read_dir(p)?
            .filter_map(std::result::Result::ok)
            .map(|e| e.path())
            .filter(|d| d.join(narrated_dataset::SESSION_FILE).is_file())
            .collect();
        entries.sort();
        if entries.is_empty() {
            return Err(Error::NotASession { path: p.clone() });
        }
        for e in entries {
            out.push(SessionDir::open(&e)?);
        }
    }
    Ok(out)
}

/// Lower-case hex sha256 of bytes.
#[must_use]
pub fn sha256_hex(data: &[u8]) -> String {
    use sha2::Digest as _;
    sha2::Sha256::digest(data)
        .iter()
        .fold(String::with_capacity(64), |mut s, b| {
            use std::fmt::Write as _;
            let _ = write!(s, "{b:02x}");
            s
        })
}
