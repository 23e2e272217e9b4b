//! Release builds: shards → a versioned, checksummed, privacy-filtered public dataset in
//! the Hugging Face layout.
//!
//! ```text
//! RELEASE/data/<table>/all-00000-of-00001.parquet   zstd Parquet, one config per table
//! RELEASE/README.md                                 dataset card (YAML configs)
//! RELEASE/release_report.json                       what was excluded and why (no ids)
//! RELEASE/manifest-sha256.txt                       sha256 of every other file
//! ```
//! Privacy, always: sessions of participants who withdrew consent appear in no file;
//! transcripts only where consent allows; participant and session ids are replaced by
//! keyed pseudonyms (`sha256(key ‖ id)`, the key kept out of the release, so the mapping
//! cannot be recomputed without it); provenance (raw paths, command lines) is dropped.
//! Raw audio and video never enter a release: shards carry none.

use crate::export::{INDEX_FORMAT, ShardIndex, sha256_hex};
use crate::{Error, Result, write_atomic};
use arrow_array::{Array, ArrayRef, BooleanArray, RecordBatch, StringArray};
use arrow_schema::Schema;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What to build.
#[derive(Clone, Debug)]
pub struct ReleaseOptions {
    /// Semantic version, `X.Y.Z`.
    pub version: String,
    /// Secret key of the pseudonyms (kept out of the release).
    pub pseudonym_key: Vec<u8>,
}

/// What the build did, without naming anyone.
#[derive(Clone, Debug, Serialize)]
pub struct ReleaseReport {
    /// Release version.
    pub version: String,
    /// Sessions released.
    pub sessions: usize,
    /// Sessions excluded, with the reason (counts only).
    pub excluded: BTreeMap<String, usize>,
    /// Transcript rows dropped for lack of consent.
    pub transcript_rows_dropped: usize,
    /// Rows per released table.
    pub rows: BTreeMap<String, usize>,
}

fn pseudonym(key: &[u8], kind: &str, id: &str) -> String {
    let mut data = key.to_vec();
    data.extend_from_slice(kind.as_bytes());
    data.push(0);
    data.extend_from_slice(id.as_bytes());
    let h = sha256_hex(&data);
    format!(
        "{}{}",
        if kind == "participant" { "p" } else { "s" },
        &h[..10]
    )
}

fn read_table(path: &Path) -> Result<RecordBatch> {
    let file = fs_err::File::open(path)?;
    let reader = arrow_ipc::reader::FileReader::try_new(std::io::BufReader::new(file), None)
        .map_err(|source| Error::Arrow {
            path: path.to_owned(),
            source,
        })?;
    let schema = reader.schema();
    let batches = reader
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|source| Error::Arrow {
            path: path.to_owned(),
            source,
        })?;
    arrow_select::concat::concat_batches(&schema, &batches).map_err(|source| Error::Arrow {
        path: path.to_owned(),
        source,
    })
}

fn strings<'a>(b: &'a RecordBatch, name: &str, path: &Path) -> Result<&'a StringArray> {
    b.column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<StringArray>())
        .ok_or_else(|| Error::Schema {
            path: path.to_owned(),
            detail: format!("no string column `{name}`"),
        })
}

/// Builds a release from an export; the folder appears complete or not at all.
#[allow(clippy::too_many_lines)] // read, filter, pseudonymize, write, describe, checksum
pub fn build(shards: &Path, out: &Path, opts: &ReleaseOptions) -> Result<ReleaseReport> {
    let version_ok = opts.version.split('.').count() == 3
        && opts.version.split('.').all(|p| p.parse::<u32>().is_ok());
    if !version_ok {
        return Err(Error::invalid(
            out,
            "version",
            format!("`{}` is not X.Y.Z", opts.version),
        ));
    }
    if opts.pseudonym_key.len() < 16 {
        return Err(Error::invalid(
            out,
            "pseudonym_key",
            "must be at least 16 bytes",
        ));
    }
    let index_path = shards.join("index.json");
    let index: ShardIndex =
        serde_json::from_str(&fs_err::read_to_string(&index_path)?).map_err(|source| {
            Error::Json {
                path: index_path.clone(),
                source,
            }
        })?;
    if index.format != INDEX_FORMAT {
        return Err(Error::invalid(
            &index_path,
            "format",
            format!("`{}` is not {INDEX_FORMAT}", index.format),
        ));
    }
    // Every table across shards.
    let mut tables: BTreeMap<String, Vec<RecordBatch>> = BTreeMap::new();
    for shard in &index.shards {
        for (name, f) in &shard.tables {
            tables
                .entry(name.clone())
                .or_default()
                .push(read_table(&shards.join(&f.file))?);
        }
    }
    // Consent decides what may leave.
    let mut withdrawn = BTreeSet::new();
    let mut transcript_ok = BTreeSet::new();
    let mut participants: BTreeMap<String, String> = BTreeMap::new();
    for b in tables.get("sessions").into_iter().flatten() {
        let ids = strings(b, "session", &index_path)?;
        let who = strings(b, "participant", &index_path)?;
        let w = b
            .column_by_name("consent_withdrawn")
            .and_then(|c| c.as_any().downcast_ref::<BooleanArray>().cloned());
        let t = b
            .column_by_name("consent_transcript_release")
            .and_then(|c| c.as_any().downcast_ref::<BooleanArray>().cloned());
        for i in 0..b.num_rows() {
            let id = ids.value(i).to_owned();
            participants.insert(id.clone(), who.value(i).to_owned());
            if w.as_ref().is_some_and(|w| w.is_valid(i) && w.value(i)) {
                withdrawn.insert(id.clone());
            }
            if t.as_ref().is_some_and(|t| t.is_valid(i) && t.value(i)) {
                transcript_ok.insert(id);
            }
        }
    }
    // A withdrawn participant's every session goes, even one recorded before withdrawal.
    let gone_people: BTreeSet<&String> = withdrawn
        .iter()
        .filter_map(|s| participants.get(s))
        .collect();
    let excluded: BTreeSet<String> = participants
        .iter()
        .filter(|(_, p)| gone_people.contains(p))
        .map(|(s, _)| s.clone())
        .collect();

    let staged = crate::StagedDir::new(out)?;
    let staging = staged.path().to_owned();
    let mut report = ReleaseReport {
        version: opts.version.clone(),
        sessions: participants.len() - excluded.len(),
        excluded: BTreeMap::new(),
        transcript_rows_dropped: 0,
        rows: BTreeMap::new(),
    };
    if !excluded.is_empty() {
        report
            .excluded
            .insert("participant withdrew consent".into(), excluded.len());
    }
    let result = (|| -> Result<()> {
        for (name, batches) in &tables {
            let schema = batches[0].schema();
            let mut kept = Vec::new();
            for b in batches {
                let sessions = strings(b, "session", &index_path)?;
                let mask: BooleanArray = (0..b.num_rows())
                    .map(|i| {
                        let s = sessions.value(i);
                        let keep = !excluded.contains(s)
                            && (name != "transcript" || transcript_ok.contains(s));
                        if !keep && name == "transcript" && !excluded.contains(s) {
                            report.transcript_rows_dropped += 1;
                        }
                        Some(keep)
                    })
                    .collect();
                kept.push(arrow_select::filter::filter_record_batch(b, &mask).map_err(
                    |source| Error::Arrow {
                        path: name.into(),
                        source,
                    },
                )?);
            }
            let batch = arrow_select::concat::concat_batches(&schema, &kept).map_err(|source| {
                Error::Arrow {
                    path: name.into(),
                    source,
                }
            })?;
            let batch = pseudonymize(&batch, name, &opts.pseudonym_key)?;
            report.rows.insert(name.clone(), batch.num_rows());
            let rel = format!("data/{name}/all-00000-of-00001.parquet");
            let path = staging.join(&rel);
            fs_err::create_dir_all(path.parent().unwrap_or(&staging))?;
            write_parquet(&path, &batch)?;
        }
        write_atomic(
            staging.join("README.md"),
            card(&tables, &report, &index).as_bytes(),
        )?;
        let mut json = serde_json::to_vec_pretty(&report).map_err(|source| Error::Json {
            path: staging.join("release_report.json"),
            source,
        })?;
        json.push(b'\n');
        write_atomic(staging.join("release_report.json"), &json)?;
        write_atomic(
            staging.join("manifest-sha256.txt"),
            manifest(&staging)?.as_bytes(),
        )?;
        Ok(())
    })();
    result?;
    staged.commit()?;
    Ok(report)
}

/// Replaces session and participant ids by keyed pseudonyms and drops columns that could
/// identify (provenance) or that only steer the build (consent).
fn pseudonymize(b: &RecordBatch, table: &str, key: &[u8]) -> Result<RecordBatch> {
    let mut fields = Vec::new();
    let mut columns: Vec<ArrayRef> = Vec::new();
    for (f, c) in b.schema().fields().iter().zip(b.columns()) {
        match f.name().as_str() {
            "provenance" | "consent_withdrawn" | "consent_transcript_release" => continue,
            "session" | "participant" => {
                let kind = f.name().as_str();
                let s = c
                    .as_any()
                    .downcast_ref::<StringArray>()
                    .ok_or_else(|| Error::Schema {
                        path: table.into(),
                        detail: format!("`{kind}` is not a string column"),
                    })?;
                columns.push(Arc::new(
                    s.iter()
                        .map(|v| v.map(|v| pseudonym(key, kind, v)))
                        .collect::<StringArray>(),
                ));
            }
            _ => columns.push(c.clone()),
        }
        fields.push(f.as_ref().clone());
    }
    RecordBatch::try_new(
        Arc::new(Schema::new_with_metadata(
            fields,
            b.schema().metadata().clone(),
        )),
        columns,
    )
    .map_err(|source| Error::Arrow {
        path: table.into(),
        source,
    })
}

fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<()> {
    let err = |e: parquet::errors::ParquetError| Error::invalid(path, "parquet", e.to_string());
    let props = parquet::file::properties::WriterProperties::builder()
        .set_compression(parquet::basic::Compression::ZSTD(
            parquet::basic::ZstdLevel::try_new(3).map_err(err)?,
        ))
        .build();
    let mut file = crate::AtomicFile::create(path)?;
    {
        let mut w = parquet::arrow::ArrowWriter::try_new(&mut file, batch.schema(), Some(props))
            .map_err(err)?;
        w.write(batch).map_err(err)?;
        w.close().map_err(err)?;
    }
    file.commit()
}

fn walk(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    for e in fs_err::read_dir(dir)? {
        let p = e?.path();
        if p.is_dir() {
            walk(root, &p, out)?;
        } else if p.file_name().is_some_and(|n| n != "manifest-sha256.txt") {
            out.push(p.strip_prefix(root).unwrap_or(&p).to_owned());
        }
    }
    Ok(())
}

fn manifest(root: &Path) -> Result<String> {
    let mut files = Vec::new();
    walk(root, root, &mut files)?;
    files.sort();
    let mut out = String::new();
    for f in files {
        let _ = writeln!(
            out,
            "{}  {}",
            sha256_hex(&fs_err::read(root.join(&f))?),
            f.display()
        );
    }
    Ok(out)
}

/// Checks a release: every file in the manifest has its checksum, no file is unlisted, and
/// every Parquet file opens. Returns the problems found (empty when sound).
pub fn verify(release: &Path) -> Result<Vec<String>> {
    let listed = fs_err::read_to_string(release.join("manifest-sha256.txt"))?;
    let mut problems = Vec::new();
    let mut seen = BTreeSet::new();
    for (n, line) in listed.lines().enumerate() {
        let Some((sha, file)) = line.split_once("  ") else {
            problems.push(format!("manifest line {}: not `sha256  path`", n + 1));
            continue;
        };
        seen.insert(PathBuf::from(file));
        let path = release.join(file);
        match fs_err::read(&path) {
            Ok(bytes) if sha256_hex(&bytes) == sha => {
                if file.ends_with(".parquet")
                    && let Err(e) =
                        parquet::file::reader::SerializedFileReader::new(bytes::Bytes::from(bytes))
                {
                    problems.push(format!("{file}: unreadable Parquet: {e}"));
                }
            }
            Ok(_) => problems.push(format!("{file}: checksum mismatch")),
            Err(e) => problems.push(format!("{file}: {e}")),
        }
    }
    let mut files = Vec::new();
    walk(release, release, &mut files)?;
    for f in files {
        if !seen.contains(&f) {
            problems.push(format!("{}: not in the manifest", f.display()));
        }
    }
    Ok(problems)
}

fn card(
    tables: &BTreeMap<String, Vec<RecordBatch>>,
    report: &ReleaseReport,
    index: &ShardIndex,
) -> String {
    let mut s = String::from("---\nlicense: other\npretty_name: ActivityNarrated\nconfigs:\n");
    for name in tables.keys() {
        let _ = write!(
            s,
            "- config_name: {name}\n  data_files:\n  - split: all\n    path: data/{name}/all-*.parquet\n"
        );
    }
    s.push_str("---\n\n");
    let _ = write!(
        s,
        "# ActivityNarrated {}\n\nDense sensor-signal captioning data: synchronized body-worn IMU streams (30 Hz; acceleration, free acceleration, gyroscope, orientation) with time intervals, open-vocabulary narrations and the classes of a movement taxonomy (version {}; the default has 22 action roots plus `other`).\n\n",
        report.version, index.taxonomy_version
    );
    s.push_str("## How it was made\n\nRecorded sessions were ingested with `narrated ingest` (clock synchronization from sync gestures, resampling onto a common 30 Hz grid, gaps masked), annotated, exported with `narrated export` and released with `narrated release`.\n\n");
    s.push_str("## Privacy\n\nParticipant and session identifiers are keyed pseudonyms. Participants who withdrew consent appear in no file; transcripts are included only with consent; raw audio and video are not part of this release; provenance paths are removed.\n\n");
    let _ = write!(
        s,
        "## Contents\n\n| config | rows |\n|---|---|\n{}\n",
        report
            .rows
            .iter()
            .map(|(t, r)| format!("| {t} | {r} |"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    s.push_str("\n## Citation\n\nRay et al., *ActivityNarrated: An Open-Ended Dense Signal Captioning Method for Wearable Sensor-based Human Activity Understanding*.\n");
    s
}
