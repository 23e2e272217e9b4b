//! Release builds: shards → a versioned, checksummed, privacy-filtered dataset in the
//! Hugging Face layout, described in Croissant, with the paper's protocols.
//!
//! ```text
//! RELEASE/data/<table>/train-00000-of-00001.parquet zstd Parquet, one config per table:
//!                                                   sessions imu intervals transcript
//!                                                   weak_labels taxonomy synonyms
//! RELEASE/splits/{xs,xsp,missing_sensor,held_out_classes}.json   protocols and pools
//! RELEASE/README.md                                 dataset card (YAML configs)
//! RELEASE/croissant.json                            Croissant 1.0 + RAI fields
//! RELEASE/release_report.json                       what was excluded and why (no ids)
//! RELEASE/media/<session>/...                       private builds only
//! RELEASE/manifest-sha256.txt                       sha256 of every other file
//! ```
//! Privacy ([`privacy`]): withdrawn participants appear in no file, transcripts only with
//! consent, keyed pseudonyms for ids, no provenance. Raw audio and video enter only a
//! build that asks for them by name ([`ReleaseOptions::media_from`]), and that build is
//! marked private in its card, its Croissant description and its report.
//! Everything is a function of the shards and the options: same input, same bytes.
//!
//! [`export`] writes the shards this crate releases: the two stages share the only
//! Parquet/Arrow-writing code of the workspace and nothing else needs it. Their failures
//! are the vocabulary's own (a file, a schema, a field), so the crate reports them in the
//! vocabulary's [`Error`] rather than wrapping each in a second enum.

mod card;
mod croissant;
pub mod export;
mod input;
pub use input::Input as Shards;
pub mod manifest;
mod media;
mod parquet;
mod privacy;
pub mod splits;
mod taxonomy_table;
mod verify;

pub use verify::verify;

pub use export::sha256_hex;
pub use narrated_dataset::{Error, Result};

use arrow_array::RecordBatch;
use narrated_dataset::write_atomic;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The one Hugging Face split every config has. The protocols' folds are in `splits/`
/// (they select sessions, positions and classes, which a split name cannot express);
/// `train` is the hub's name for the whole of a single-split dataset, and `all` is
/// reserved by `datasets` (the union of splits) and refused as a split name.
pub const SPLIT: &str = "train";

/// What to build.
#[derive(Clone, Debug)]
pub struct ReleaseOptions {
    /// Semantic version, `X.Y.Z`.
    pub version: String,
    /// Publication date, `YYYY-MM-DD` (an input, so that builds stay reproducible).
    pub date: String,
    /// Secret key of the pseudonyms (kept out of the release).
    pub pseudonym_key: Vec<u8>,
    /// Class keys held out by the held-out-classes protocol.
    pub held_out_classes: Vec<String>,
    /// Folders holding `<session id>/` media to include: non-empty makes a private build.
    pub media_from: Vec<PathBuf>,
}

/// What the build did, without naming anyone.
#[derive(Clone, Debug, Serialize)]
pub struct ReleaseReport {
    /// Release version.
    pub version: String,
    /// Publication date.
    pub date: String,
    /// A private build (with raw media)?
    pub private: bool,
    /// Sessions released.
    pub sessions: usize,
    /// Sessions excluded, with the reason (counts only).
    pub excluded: BTreeMap<String, usize>,
    /// Transcript rows dropped for lack of consent.
    pub transcript_rows_dropped: usize,
    /// Rows per released table.
    pub rows: BTreeMap<String, usize>,
    /// Folds per protocol.
    pub splits: BTreeMap<String, usize>,
    /// Media files included (private builds).
    pub media_files: usize,
    /// Sessions exported despite annotation validation errors (`export --allow-invalid`).
    pub invalid_sessions_allowed: usize,
}

fn json_bytes(value: &impl Serialize, path: &Path) -> Result<Vec<u8>> {
    let mut json = serde_json::to_vec_pretty(value).map_err(|source| Error::Json {
        path: path.to_owned(),
        source,
    })?;
    json.push(b'\n');
    Ok(json)
}

fn check_options(
    out: &Path,
    opts: &ReleaseOptions,
    taxonomy: &narrated_dataset::Taxonomy,
) -> Result<()> {
    let version_ok = opts.version.split('.').count() == 3
        && opts.version.split('.').all(|p| p.parse::<u32>().is_ok());
    if !version_ok {
        return Err(Error::invalid(
            out,
            "version",
            format!("`{}` is not X.Y.Z", opts.version),
        ));
    }
    narrated_dataset::clock::check_date(&opts.date)
        .map_err(|e| Error::invalid(out, "date", e.to_string()))?;
    if opts.pseudonym_key.len() < 16 {
        return Err(Error::invalid(
            out,
            "pseudonym_key",
            "must be at least 16 bytes",
        ));
    }
    for c in &opts.held_out_classes {
        if taxonomy.id_of(c).is_none() || c == &taxonomy.fallback().key {
            return Err(Error::invalid(
                out,
                "held_out_classes",
                format!(
                    "`{c}` is not a class of taxonomy {} (other than the fallback)",
                    taxonomy.version()
                ),
            ));
        }
    }
    Ok(())
}

/// Everything a release holds, computed before anything is written.
struct Plan {
    report: ReleaseReport,
    tables: BTreeMap<String, RecordBatch>,
    splits: Vec<splits::SplitFile>,
    /// (source file, path in the release).
    media: Vec<(PathBuf, String)>,
}

/// Filters, pseudonymizes, adds the taxonomy tables, computes the splits, finds the media.
fn plan(input: &input::Input, opts: &ReleaseOptions) -> Result<Plan> {
    let consent = privacy::Consent::of(input)?;
    let mut report = ReleaseReport {
        version: opts.version.clone(),
        date: opts.date.clone(),
        private: !opts.media_from.is_empty(),
        sessions: consent.participants.len() - consent.excluded.len(),
        excluded: BTreeMap::new(),
        transcript_rows_dropped: 0,
        rows: BTreeMap::new(),
        splits: BTreeMap::new(),
        media_files: 0,
        invalid_sessions_allowed: input.index.invalid_sessions_allowed.len(),
    };
    if !consent.excluded.is_empty() {
        report.excluded.insert(
            "participant withdrew consent".into(),
            consent.excluded.len(),
        );
    }
    let mut tables: BTreeMap<String, RecordBatch> = BTreeMap::new();
    for (name, batch) in &input.tables {
        let (kept, held_back) = consent.filter(name, batch)?;
        report.transcript_rows_dropped += held_back;
        tables.insert(
            name.clone(),
            privacy::pseudonymize(&kept, name, &opts.pseudonym_key)?,
        );
    }
    for (name, batch) in taxonomy_table::tables(&input.taxonomy, tables.get("intervals"))? {
        tables.insert(name.to_owned(), batch);
    }
    for (name, b) in &tables {
        report.rows.insert(name.clone(), b.num_rows());
    }
    let data = splits::SplitData::from_tables(&tables["sessions"], tables.get("intervals"))?;
    let split_files = data.build(&opts.held_out_classes);
    for f in &split_files {
        report.splits.insert(f.protocol.clone(), f.folds.len());
    }
    let kept_sessions: Vec<(String, String)> = consent
        .participants
        .keys()
        .filter(|s| !consent.excluded.contains(*s))
        .map(|s| {
            (
                s.clone(),
                privacy::pseudonym(&opts.pseudonym_key, "session", s),
            )
        })
        .collect();
    let media = media::collect(&opts.media_from, &kept_sessions)?;
    report.media_files = media.len();
    Ok(Plan {
        report,
        tables,
        splits: split_files,
        media,
    })
}

/// Writes a plan into `root` (the staging folder).
fn write(plan: &Plan, taxonomy: &narrated_dataset::Taxonomy, root: &Path) -> Result<()> {
    // (path, sha256, MIME) of every described file, for Croissant.
    let mut described: Vec<(String, String, &'static str)> = Vec::new();
    let mut table_files = Vec::new();
    for (name, batch) in &plan.tables {
        let rel = format!("data/{name}/{SPLIT}-00000-of-00001.parquet");
        let path = root.join(&rel);
        fs_err::create_dir_all(path.parent().unwrap_or(root))?;
        parquet::write(&path, batch)?;
        described.push((
            rel.clone(),
            sha256_hex(&fs_err::read(&path)?),
            "application/x-parquet",
        ));
        table_files.push((name.as_str(), rel, batch.schema()));
    }
    fs_err::create_dir_all(root.join("splits"))?;
    for f in &plan.splits {
        let rel = format!("splits/{}.json", f.protocol);
        let bytes = json_bytes(f, &root.join(&rel))?;
        write_atomic(root.join(&rel), &bytes)?;
        described.push((rel, sha256_hex(&bytes), "application/json"));
    }
    for (src, rel) in &plan.media {
        let dest = root.join(rel);
        fs_err::create_dir_all(dest.parent().unwrap_or(root))?;
        let bytes = fs_err::read(src)?;
        write_atomic(&dest, &bytes)?;
        described.push((rel.clone(), sha256_hex(&bytes), media::mime(src)));
    }
    let tables: Vec<croissant::TableDoc<'_>> = table_files
        .iter()
        .map(|(name, file, schema)| croissant::TableDoc { name, file, schema })
        .collect();
    let files: Vec<croissant::Described<'_>> = described
        .iter()
        .map(|(path, sha256, format)| croissant::Described {
            path,
            sha256,
            format,
        })
        .collect();
    let doc = croissant::document(&plan.report, &tables, &files, taxonomy.version());
    write_atomic(
        root.join("croissant.json"),
        &json_bytes(&doc, &root.join("croissant.json"))?,
    )?;
    let instances = taxonomy_instances(&plan.tables["taxonomy"]);
    write_atomic(
        root.join("README.md"),
        card::render(&plan.report, taxonomy, &instances, &plan.splits).as_bytes(),
    )?;
    write_atomic(
        root.join("release_report.json"),
        &json_bytes(&plan.report, &root.join("release_report.json"))?,
    )?;
    write_atomic(
        root.join(manifest::MANIFEST),
        manifest::build(root)?.as_bytes(),
    )
}

/// Builds a release from an export; the folder appears complete or not at all.
///
/// # Errors
/// Unreadable or inconsistent shards, bad options, media offered twice, I/O.
pub fn build(shards: &Path, out: &Path, opts: &ReleaseOptions) -> Result<ReleaseReport> {
    let input = input::Input::read(shards)?;
    check_options(out, opts, &input.taxonomy)?;
    let plan = plan(&input, opts)?;
    let staged = narrated_dataset::StagedDir::new(out)?;
    write(&plan, &input.taxonomy, staged.path())?;
    staged.commit()?;
    Ok(plan.report)
}

fn taxonomy_instances(b: &RecordBatch) -> Vec<(String, u64)> {
    use arrow_array::{Array, StringArray, UInt64Array};
    let keys = b
        .column_by_name("key")
        .and_then(|c| c.as_any().downcast_ref::<StringArray>());
    let n = b
        .column_by_name("instances")
        .and_then(|c| c.as_any().downcast_ref::<UInt64Array>());
    match (keys, n) {
        (Some(k), Some(n)) => (0..k.len())
            .map(|i| (k.value(i).to_owned(), n.value(i)))
            .collect(),
        _ => Vec::new(),
    }
}
