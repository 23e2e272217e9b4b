//! `narrated narrate RECORDING…`: the sessions named on the command line made into the
//! tokens the models read, the way the narrator's training tokens were made — raw
//! recording folders ingested into the store first, the sessions exported to Arrow shards
//! and tokenized by the narrator's tokenizer run — in a scratch folder removed afterwards.

use crate::output::Output;
use crate::progress::Bars;
use anyhow::Context;
use narrated_dataset::{SESSION_FILE, SessionDir, Taxonomy};
use narrated_model::tokenizer::data::Source;
use narrated_release::export::{ExportOptions, collect_sessions, export};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The tokens of the named recordings, and where each session's folder is.
pub struct Prepared {
    /// Holds the shards and tokens until the command ends.
    _scratch: tempfile::TempDir,
    /// The tokens folder.
    pub tokens: PathBuf,
    /// The export the tokens were made from (what a handedness-gated memory reads).
    pub shards: PathBuf,
    /// Session id → its folder in a store (where `predictions.arrow` goes).
    pub dirs: BTreeMap<String, SessionDir>,
}

/// What a path on the command line is.
enum Recording {
    /// A store session folder, or a store (a folder of them).
    Stored(Vec<SessionDir>),
    /// Neither: a raw recording folder, for `narrated ingest`.
    Raw,
}

fn classify(path: &Path) -> anyhow::Result<Recording> {
    anyhow::ensure!(path.is_dir(), "{}: not a folder", path.display());
    let is_store = path.join(SESSION_FILE).is_file()
        || fs_err::read_dir(path)?
            .filter_map(Result::ok)
            .any(|e| e.path().join(SESSION_FILE).is_file());
    Ok(if is_store {
        Recording::Stored(collect_sessions(&[path.to_owned()])?)
    } else {
        Recording::Raw
    })
}

/// Ingests the raw folders among `paths` into `store` (synchronized and resampled as by
/// `narrated ingest`, without transcription: the narrator reads the IMUs), then exports
/// and tokenizes every session with the tokenizer run `tokenizer`.
pub fn prepare(
    paths: &[PathBuf],
    store: Option<&Path>,
    tokenizer: &Path,
    taxonomy: &Taxonomy,
    device: narrated_model::nn::Device,
    quiet: bool,
    out: &Output,
) -> anyhow::Result<Prepared> {
    // Before anything is ingested: a failure after would leave the store changed for nothing.
    anyhow::ensure!(
        tokenizer.join("config.json").is_file(),
        "{}: the narrator's tokenizer run is not there (pass --tokenizer RUN where it moved)",
        tokenizer.display()
    );
    let mut sessions = Vec::new();
    for path in paths {
        match classify(path)? {
            Recording::Stored(dirs) => sessions.extend(dirs),
            Recording::Raw => {
                let store = store.with_context(|| {
                    format!(
                        "{}: a raw recording (no {SESSION_FILE}): name the store to ingest it into with --store",
                        path.display()
                    )
                })?;
                let (dir, report) = narrated_ingest::ingest(
                    path,
                    store,
                    &narrated_ingest::IngestOptions::default(),
                )
                .with_context(|| format!("{}: ingesting", path.display()))?;
                out.line(&report.summary())?;
                for w in &report.warnings {
                    tracing::info!("{}: {}", w.file, w.message);
                }
                sessions.push(SessionDir::open(&dir)?);
            }
        }
    }
    let mut dirs = BTreeMap::new();
    for s in &sessions {
        let id = s.meta().session_id.to_string();
        if let Some(other) = dirs.insert(id.clone(), s.clone()) {
            anyhow::bail!(
                "session {id} is named twice: {} and {}",
                other.path().display(),
                s.path().display()
            );
        }
    }
    let scratch = tempfile::Builder::new().prefix("narrate-").tempdir()?;
    let shards = scratch.path().join("shards");
    export(&sessions, taxonomy, &[], &shards, &ExportOptions::default())?;
    let tokens = scratch.path().join("tokens");
    narrated_model::tokenizer::tokens::write(
        tokenizer,
        &Source::Shards {
            path: shards.clone(),
        },
        &tokens,
        device,
        &Bars::new(quiet),
    )?;
    Ok(Prepared {
        _scratch: scratch,
        tokens,
        shards,
        dirs,
    })
}
