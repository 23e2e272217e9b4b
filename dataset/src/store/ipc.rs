//! Arrow IPC file I/O with atomic writes and schema checks.

use crate::schema::{META_TABLE, schema_difference};
use crate::{AtomicFile, Error, Result};
use arrow_array::RecordBatch;
use arrow_ipc::reader::FileReader;
use arrow_ipc::writer::FileWriter;
use arrow_schema::Schema;
use std::path::Path;

/// Atomically writes `batch` as an Arrow IPC file (the random-access "Feather v2" format
/// that pyarrow, polars and DuckDB read directly).
pub fn write_batch(path: &Path, batch: &RecordBatch) -> Result<()> {
    let arrow_err = |source| Error::Arrow {
        path: path.to_owned(),
        source,
    };
    let mut file = AtomicFile::create(path)?;
    {
        let mut writer = FileWriter::try_new(&mut file, batch.schema_ref()).map_err(arrow_err)?;
        writer.write(batch).map_err(arrow_err)?;
        writer.finish().map_err(arrow_err)?;
    }
    file.commit()
}

/// Checks the blocks the footer lists (record batches, dictionaries) lie inside the file:
/// arrow-ipc 60 unwraps a negative block length and panics (found by the mutation fuzzing
/// of `tests/fuzz_readers.rs`). A footer that does not parse is left to arrow to report.
fn check_blocks(path: &Path, file: &mut fs_err::File) -> Result<()> {
    use std::io::{Read as _, Seek as _, SeekFrom};
    let len = file.metadata()?.len();
    let mut tail = [0u8; 10];
    if len < 16 || file.seek(SeekFrom::End(-10)).is_err() || file.read_exact(&mut tail).is_err() {
        file.rewind()?;
        return Ok(());
    }
    let footer_len = u64::from(u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]));
    let mut footer = Vec::new();
    if footer_len + 10 <= len {
        file.seek(SeekFrom::End(-10 - footer_len as i64))?;
        footer.resize(footer_len as usize, 0);
        file.read_exact(&mut footer)?;
    }
    file.rewind()?;
    let Ok(f) = arrow_ipc::root_as_footer(&footer) else {
        return Ok(());
    };
    let blocks = f.recordBatches().into_iter().flatten();
    let dictionaries = f.dictionaries().into_iter().flatten();
    for (k, b) in blocks.chain(dictionaries).enumerate() {
        let end = b
            .offset()
            .checked_add(i64::from(b.metaDataLength()))
            .and_then(|e| e.checked_add(b.bodyLength()));
        let inside = b.offset() >= 0
            && b.metaDataLength() >= 0
            && b.bodyLength() >= 0
            && end.is_some_and(|e| e <= len as i64);
        if !inside {
            return Err(Error::Schema {
                path: path.to_owned(),
                detail: format!("footer block {k} lies outside the file (corrupt footer)"),
            });
        }
    }
    Ok(())
}

/// Reads an Arrow IPC file into one batch, checking its schema against `expected`.
pub(crate) fn read_batch(path: &Path, expected: &Schema) -> Result<RecordBatch> {
    let batch = read_any(path)?;
    if let Some(detail) = schema_difference(expected, &batch.schema()) {
        return Err(Error::Schema {
            path: path.to_owned(),
            detail,
        });
    }
    Ok(batch)
}

/// Reads any Arrow IPC file into one batch (tables this crate does not define: a
/// consumer checks the columns it needs, naming the file).
pub fn read_any(path: &Path) -> Result<RecordBatch> {
    let arrow_err = |source| Error::Arrow {
        path: path.to_owned(),
        source,
    };
    let mut file = fs_err::File::open(path)?;
    check_blocks(path, &mut file)?;
    let reader = FileReader::try_new(std::io::BufReader::new(file), None).map_err(arrow_err)?;
    let schema = reader.schema();
    let batches = reader.collect::<Result<Vec<_>, _>>().map_err(arrow_err)?;
    arrow_select_concat(&schema, &batches).map_err(arrow_err)
}

/// Reads only the schema (cheap: the footer), for validation on open.
pub(crate) fn read_schema(path: &Path) -> Result<Schema> {
    let mut file = fs_err::File::open(path)?;
    // The reader only looks at the footer; check the leading magic too, so a file whose
    // head was overwritten is caught at open rather than at first read.
    let mut magic = [0u8; 6];
    let head_ok = std::io::Read::read_exact(&mut file, &mut magic).is_ok() && &magic == b"ARROW1";
    if !head_ok {
        return Err(Error::Schema {
            path: path.to_owned(),
            detail: "does not start with the Arrow IPC magic `ARROW1` (corrupted or not Arrow)"
                .to_owned(),
        });
    }
    std::io::Seek::rewind(&mut file)?;
    check_blocks(path, &mut file)?;
    let reader = FileReader::try_new(std::io::BufReader::new(file), None).map_err(|source| {
        Error::Arrow {
            path: path.to_owned(),
            source,
        }
    })?;
    let schema = reader.schema().as_ref().clone();
    if !schema.metadata.contains_key(META_TABLE) {
        return Err(Error::Schema {
            path: path.to_owned(),
            detail: format!("no `{META_TABLE}` metadata: not written by narrated"),
        });
    }
    Ok(schema)
}

/// One batch from many: the store writes single-batch files, but accepts multi-batch
/// files written by other tools.
fn arrow_select_concat(
    schema: &std::sync::Arc<Schema>,
    batches: &[RecordBatch],
) -> Result<RecordBatch, arrow_schema::ArrowError> {
    match batches {
        [one] => Ok(one.clone()),
        [] => Ok(RecordBatch::new_empty(schema.clone())),
        _ => Err(arrow_schema::ArrowError::InvalidArgumentError(format!(
            "expected one record batch, found {}",
            batches.len()
        ))),
    }
}
