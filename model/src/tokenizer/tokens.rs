//! `narrated tokenize`: a trained tokenizer applied to every chunk of a data source,
//! written as one Arrow table for stage 2 (`TOKENS/tokens.arrow`) with a `tokens.json`
//! that names the run and counts.
//!
//! One row per chunk slot of every position a session has, in (session, position,
//! chunk) order: `session, participant, position, chunk, start_ns, end_ns, token, label`.
//! `token` is null where the chunk overlaps masked samples (a sensor gap), so the
//! sequence keeps its time grid and the gap stays visible.

use super::Trained;
use super::data::{ChunkMeta, Source};
use super::diagnostics;
use crate::{Error, Result};
use arrow_array::{
    Array, ArrayRef, Int64Array, RecordBatch, StringArray, UInt16Array, UInt32Array,
};
use arrow_schema::{DataType, Field, Schema};
use narrated_dataset::{Progress, StagedDir};
use narrated_eval::metrics::representation::{perplexity, token_histogram};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tch::Device;

/// `TOKENS/tokens.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TokensMeta {
    /// The run folder the tokens come from.
    pub run: PathBuf,
    /// Codebook size.
    pub codebook: usize,
    /// Chunk duration, s.
    pub chunk_s: f64,
    /// Rows with a token.
    pub tokens: usize,
    /// Rows without (masked chunks).
    pub masked: usize,
    /// Codes used.
    pub active_codes: usize,
    /// exp(entropy) of code use.
    pub perplexity: f64,
}

/// The rows of a token table, in table order.
#[derive(Clone, Debug, Default)]
pub struct TokenRows {
    /// Chunk origins.
    pub meta: Vec<ChunkMeta>,
    /// Token per row (`None`: masked chunk).
    pub token: Vec<Option<u16>>,
}

/// Tokenizes every chunk of `source` with the run at `run_dir`.
pub fn tokenize(
    run_dir: &Path,
    source: &Source,
    device: Device,
) -> Result<(TokenRows, TokensMeta)> {
    let trained = Trained::load(run_dir, device)?;
    let cfg = &trained.run.tokenizer;
    let chunks = source.load(cfg.chunk_s)?;
    if chunks.len != trained.run.chunk_len {
        return Err(Error::Invalid(format!(
            "the data has {} samples per {} s chunk, the tokenizer was trained on {} ({} Hz)",
            chunks.len, cfg.chunk_s, trained.run.chunk_len, trained.run.rate_hz
        )));
    }
    let enc = diagnostics::encode(&trained.model, &trained.run.normalization, &chunks, device)?;
    let mut rows: Vec<(ChunkMeta, Option<u16>)> = chunks
        .meta
        .iter()
        .cloned()
        .zip(enc.codes.iter().map(|&c| Some(c as u16)))
        .chain(chunks.masked.iter().cloned().map(|m| (m, None)))
        .collect();
    rows.sort_by(|a, b| a.0.cmp(&b.0));
    let h = token_histogram(&enc.codes, cfg.codebook)?;
    let meta = TokensMeta {
        run: run_dir.to_owned(),
        codebook: cfg.codebook,
        chunk_s: cfg.chunk_s,
        tokens: enc.codes.len(),
        masked: chunks.masked.len(),
        active_codes: h.iter().filter(|c| **c > 0.0).count(),
        perplexity: perplexity(&h),
    };
    let (meta_rows, token) = rows.into_iter().unzip();
    Ok((
        TokenRows {
            meta: meta_rows,
            token,
        },
        meta,
    ))
}

/// The Arrow table of `rows` (chunk duration `chunk_s` for the end times).
pub fn to_batch(rows: &TokenRows, chunk_s: f64) -> Result<RecordBatch> {
    let dur = (chunk_s * 1e9).round() as i64;
    let schema = Arc::new(Schema::new(vec![
        Field::new("session", DataType::Utf8, false),
        Field::new("participant", DataType::Utf8, false),
        Field::new("position", DataType::Utf8, false),
        Field::new("chunk", DataType::UInt32, false),
        Field::new("start_ns", DataType::Int64, false),
        Field::new("end_ns", DataType::Int64, false),
        Field::new("token", DataType::UInt16, true),
        Field::new("label", DataType::Utf8, true),
    ]));
    let m = &rows.meta;
    let columns: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from_iter_values(
            m.iter().map(|r| r.session.as_str()),
        )),
        Arc::new(StringArray::from_iter_values(
            m.iter().map(|r| r.participant.as_str()),
        )),
        Arc::new(StringArray::from_iter_values(
            m.iter().map(|r| r.position.as_str()),
        )),
        Arc::new(UInt32Array::from_iter_values(m.iter().map(|r| r.index))),
        Arc::new(Int64Array::from_iter_values(m.iter().map(|r| r.start_ns))),
        Arc::new(Int64Array::from_iter_values(
            m.iter().map(|r| r.start_ns + dur),
        )),
        Arc::new(UInt16Array::from(rows.token.clone())),
        Arc::new(StringArray::from(
            m.iter().map(|r| r.label.as_deref()).collect::<Vec<_>>(),
        )),
    ];
    RecordBatch::try_new(schema, columns).map_err(|e| Error::Invalid(format!("tokens table: {e}")))
}

/// `narrated tokenize`: writes `out/tokens.arrow` and `out/tokens.json` (the folder
/// appears whole or not at all).
pub fn write(
    run_dir: &Path,
    source: &Source,
    out: &Path,
    device: Device,
    progress: &dyn Progress,
) -> Result<TokensMeta> {
    progress.start("tokenizing", None);
    let (rows, meta) = tokenize(run_dir, source, device)?;
    let staged = StagedDir::new(out)?;
    narrated_dataset::write_ipc(
        &staged.path().join("tokens.arrow"),
        &to_batch(&rows, meta.chunk_s)?,
    )?;
    crate::nn::checkpoint::save_json(&staged.path().join("tokens.json"), &meta)?;
    staged.commit()?;
    progress.finish();
    Ok(meta)
}

/// Reads a `narrated tokenize` folder: `DIR/tokens.json` and the rows of
/// `DIR/tokens.arrow`, in table order. A missing or mistyped column is an error naming
/// the file and the column.
pub fn read(dir: &Path) -> Result<(TokenRows, TokensMeta)> {
    let meta: TokensMeta = crate::nn::checkpoint::load_json(&dir.join("tokens.json"))?;
    let path = dir.join("tokens.arrow");
    let b = narrated_dataset::read_ipc(&path)?;
    let column = |name: &str| {
        b.column_by_name(name).ok_or_else(|| Error::Model {
            path: path.clone(),
            message: format!("no column `{name}`"),
        })
    };
    let typed = |name: &str, what: &str| Error::Model {
        path: path.clone(),
        message: format!("column `{name}` is not {what}"),
    };
    let string = |name: &str| {
        column(name)?
            .as_any()
            .downcast_ref::<StringArray>()
            .ok_or_else(|| typed(name, "utf8"))
    };
    let (session, participant, position) = (
        string("session")?,
        string("participant")?,
        string("position")?,
    );
    let chunk = column("chunk")?
        .as_any()
        .downcast_ref::<UInt32Array>()
        .ok_or_else(|| typed("chunk", "uint32"))?;
    let start = column("start_ns")?
        .as_any()
        .downcast_ref::<Int64Array>()
        .ok_or_else(|| typed("start_ns", "int64"))?;
    let token = column("token")?
        .as_any()
        .downcast_ref::<UInt16Array>()
        .ok_or_else(|| typed("token", "uint16"))?;
    let label = b
        .column_by_name("label")
        .and_then(|c| c.as_any().downcast_ref::<StringArray>());
    let n = b.num_rows();
    let mut rows = TokenRows {
        meta: Vec::with_capacity(n),
        token: Vec::with_capacity(n),
    };
    for i in 0..n {
        let t = token.is_valid(i).then(|| token.value(i));
        if let Some(t) = t
            && usize::from(t) >= meta.codebook
        {
            return Err(Error::Model {
                path: path.clone(),
                message: format!(
                    "row {i}: token {t} outside the codebook of {} (tokens.json)",
                    meta.codebook
                ),
            });
        }
        rows.meta.push(ChunkMeta {
            session: session.value(i).to_owned(),
            participant: participant.value(i).to_owned(),
            position: position.value(i).to_owned(),
            index: chunk.value(i),
            start_ns: start.value(i),
            label: label.and_then(|l| l.is_valid(i).then(|| l.value(i).to_owned())),
        });
        rows.token.push(t);
    }
    Ok((rows, meta))
}
