//! `release verify`: everything a consumer could trip over, from the bytes up.
//!
//! 1. The manifest: every listed file has its sha256, no file is unlisted — any changed
//!    byte anywhere is caught here.
//! 2. Schemas: every Parquet file opens, says which table it is (the directory's name) and
//!    which schema version (the one this tool writes), and has its table's key columns.
//! 3. Splits: no participant in two parts of a fold, every session in its participant's
//!    part, XS testing everyone once — and each file equal to the splits recomputed from
//!    the released tables, so candidate pools match their test folds.

use super::manifest;
use super::splits::{DEFAULT_HELD_OUT, SplitData, SplitFile, check};
use crate::Result;
use arrow_array::RecordBatch;
use narrated_dataset::schema::{META_SCHEMA_VERSION, META_TABLE, SCHEMA_VERSION};
use std::collections::BTreeMap;
use std::path::Path;

/// Columns each released table must have.
fn key_columns(table: &str) -> &'static [&'static str] {
    match table {
        "sessions" => &["session", "participant", "duration_ns", "positions"],
        "imu" => &["session", "t_ns"],
        "intervals" => &[
            "session",
            "start_ns",
            "end_ns",
            "narrations",
            "class_key",
            "class_id",
        ],
        "transcript" | "weak_labels" => &["session", "start_ns", "end_ns"],
        "taxonomy" => &["id", "key", "description", "instances"],
        "synonyms" => &["lemma", "class_key"],
        _ => &[],
    }
}

fn check_schema(file: &str, b: &RecordBatch, problems: &mut Vec<String>) {
    let table = file.split('/').nth(1).unwrap_or_default();
    let meta = b.schema_ref().metadata();
    if meta.get(META_TABLE).map(String::as_str) != Some(table) {
        problems.push(format!(
            "{file}: schema metadata does not name table `{table}`"
        ));
    }
    if meta.get(META_SCHEMA_VERSION).map(String::as_str) != Some(SCHEMA_VERSION) {
        problems.push(format!(
            "{file}: schema version {:?}, expected {SCHEMA_VERSION}",
            meta.get(META_SCHEMA_VERSION)
        ));
    }
    for c in key_columns(table) {
        if b.column_by_name(c).is_none() {
            problems.push(format!("{file}: no column `{c}`"));
        }
    }
}

/// Checks a release; returns the problems found (empty when sound).
///
/// # Errors
/// Only when the release folder or its manifest cannot be read at all.
pub fn verify(release: &Path) -> Result<Vec<String>> {
    let (mut problems, sound) = manifest::check(release)?;
    let mut tables: BTreeMap<String, RecordBatch> = BTreeMap::new();
    let mut split_files: Vec<(String, SplitFile)> = Vec::new();
    for (file, bytes) in sound {
        if file.starts_with("data/") && file.ends_with(".parquet") {
            match super::parquet::read(bytes, Path::new(&file)) {
                Ok(b) => {
                    check_schema(&file, &b, &mut problems);
                    let table = file.split('/').nth(1).unwrap_or_default().to_owned();
                    tables.insert(table, b);
                }
                Err(e) => problems.push(format!("{file}: unreadable Parquet: {e}")),
            }
        } else if file.starts_with("splits/") {
            match serde_json::from_slice::<SplitFile>(&bytes) {
                Ok(s) => split_files.push((file, s)),
                Err(e) => problems.push(format!("{file}: not a split file: {e}")),
            }
        }
    }
    if !problems.is_empty() {
        return Ok(problems);
    }
    let Some(sessions) = tables.get("sessions") else {
        problems.push("data/sessions: missing".into());
        return Ok(problems);
    };
    let data = match SplitData::from_tables(sessions, tables.get("intervals")) {
        Ok(d) => d,
        Err(e) => {
            problems.push(e.to_string());
            return Ok(problems);
        }
    };
    let held_out: Vec<String> = split_files
        .iter()
        .find_map(|(_, s)| s.held_out_classes.clone())
        .unwrap_or_else(|| DEFAULT_HELD_OUT.map(str::to_owned).to_vec());
    let expected: BTreeMap<String, SplitFile> = data
        .build(&held_out)
        .into_iter()
        .map(|s| (format!("splits/{}.json", s.protocol), s))
        .collect();
    for name in expected.keys() {
        if !split_files.iter().any(|(f, _)| f == name) {
            problems.push(format!("{name}: missing"));
        }
    }
    for (file, s) in &split_files {
        problems.extend(check(s, &data).into_iter().map(|p| format!("{file}: {p}")));
        match expected.get(file) {
            None => problems.push(format!("{file}: not a protocol of this release")),
            Some(e) if e != s => {
                let fold = e
                    .folds
                    .iter()
                    .zip(&s.folds)
                    .find(|(a, b)| a != b)
                    .map_or_else(|| "fold list".to_owned(), |(a, _)| a.name.clone());
                problems.push(format!(
                    "{file}: differs from the splits of the released tables (first at {fold})"
                ));
            }
            Some(_) => {}
        }
    }
    Ok(problems)
}
