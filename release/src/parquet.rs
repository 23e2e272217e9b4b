//! zstd Parquet, written atomically, and read back for verification.

use crate::{Error, Result};
use arrow_array::RecordBatch;
use std::path::Path;

fn err(path: &Path) -> impl Fn(parquet::errors::ParquetError) -> Error + '_ {
    move |e| Error::invalid(path, "parquet", e.to_string())
}

/// Writes one table as a single zstd (level 3) Parquet file; the Arrow schema, with its
/// metadata (units, schema and taxonomy versions), travels inside.
pub(crate) fn write(path: &Path, batch: &RecordBatch) -> Result<()> {
    let props = parquet::file::properties::WriterProperties::builder()
        .set_compression(parquet::basic::Compression::ZSTD(
            parquet::basic::ZstdLevel::try_new(3).map_err(err(path))?,
        ))
        .build();
    let mut file = narrated_dataset::AtomicFile::create(path)?;
    {
        let mut w = parquet::arrow::ArrowWriter::try_new(&mut file, batch.schema(), Some(props))
            .map_err(err(path))?;
        w.write(batch).map_err(err(path))?;
        w.close().map_err(err(path))?;
    }
    file.commit()
}

/// Reads a whole Parquet file (already in memory) as one batch.
pub(crate) fn read(bytes: Vec<u8>, path: &Path) -> Result<RecordBatch> {
    let builder = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(
        bytes::Bytes::from(bytes),
    )
    .map_err(err(path))?;
    let schema = builder.schema().clone();
    let reader = builder.build().map_err(err(path))?;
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
