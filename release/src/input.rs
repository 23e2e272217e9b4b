//! What a release is built from: an export's index, its tables (all shards concatenated)
//! and the taxonomy its class ids refer to.

use crate::export::{INDEX_FORMAT, ShardIndex};
use crate::{Error, Result};
use arrow_array::{RecordBatch, StringArray};
use narrated_dataset::Taxonomy;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// An export, read whole: what releases are built from and what the trainer reads.
pub struct Input {
    /// `index.json`.
    pub index: ShardIndex,
    /// Where `index.json` is (for error messages).
    pub index_path: PathBuf,
    /// Table name → every shard's rows, concatenated in shard order.
    pub tables: BTreeMap<String, RecordBatch>,
    /// The taxonomy the class ids refer to.
    pub taxonomy: Taxonomy,
}

pub(crate) fn arrow_err(path: &Path) -> impl Fn(arrow_schema::ArrowError) -> Error + '_ {
    move |source| Error::Arrow {
        path: path.to_owned(),
        source,
    }
}

fn read_ipc(path: &Path) -> Result<RecordBatch> {
    let file = fs_err::File::open(path)?;
    let reader = arrow_ipc::reader::FileReader::try_new(std::io::BufReader::new(file), None)
        .map_err(arrow_err(path))?;
    let schema = reader.schema();
    let batches = reader
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(arrow_err(path))?;
    arrow_select::concat::concat_batches(&schema, &batches).map_err(arrow_err(path))
}

/// A string column by name, or an error naming the table file.
pub(crate) fn strings<'a>(b: &'a RecordBatch, name: &str, path: &Path) -> Result<&'a StringArray> {
    b.column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<StringArray>())
        .ok_or_else(|| Error::Schema {
            path: path.to_owned(),
            detail: format!("no string column `{name}`"),
        })
}

impl Input {
    /// Reads `SHARDS/index.json`, the taxonomy and every table of every shard.
    pub fn read(shards: &Path) -> Result<Self> {
        Self::read_selected(shards, |_| true)
    }

    /// Reads only the `sessions` table and `tables` (a consumer that needs two of the
    /// export's tables, such as the tokenizer's `imu`, does not decode the others).
    pub fn read_tables(shards: &Path, tables: &[&str]) -> Result<Self> {
        Self::read_selected(shards, |name| name == "sessions" || tables.contains(&name))
    }

    fn read_selected(shards: &Path, keep: impl Fn(&str) -> bool) -> Result<Self> {
        let index_path = shards.join("index.json");
        let index: ShardIndex = serde_json::from_str(&fs_err::read_to_string(&index_path)?)
            .map_err(|source| Error::Json {
                path: index_path.clone(),
                source,
            })?;
        if index.format != INDEX_FORMAT {
            return Err(Error::invalid(
                &index_path,
                "format",
                format!("`{}` is not {INDEX_FORMAT}", index.format),
            ));
        }
        let Some(tax) = &index.taxonomy_file else {
            return Err(Error::invalid(
                &index_path,
                "taxonomy_file",
                "missing: this export predates taxonomy.toml; export the stores again",
            ));
        };
        let taxonomy = Taxonomy::load(&shards.join(&tax.file))?;
        if taxonomy.version() != index.taxonomy_version {
            return Err(Error::invalid(
                shards.join(&tax.file),
                "version",
                format!(
                    "`{}` but index.json says `{}`",
                    taxonomy.version(),
                    index.taxonomy_version
                ),
            ));
        }
        let mut parts: BTreeMap<String, Vec<RecordBatch>> = BTreeMap::new();
        for shard in &index.shards {
            for (name, f) in shard.tables.iter().filter(|(name, _)| keep(name)) {
                parts
                    .entry(name.clone())
                    .or_default()
                    .push(read_ipc(&shards.join(&f.file))?);
            }
        }
        let mut tables = BTreeMap::new();
        for (name, batches) in parts {
            let schema = batches[0].schema();
            let whole = arrow_select::concat::concat_batches(&schema, &batches)
                .map_err(arrow_err(Path::new(&name)))?;
            tables.insert(name, whole);
        }
        if !tables.contains_key("sessions") {
            return Err(Error::invalid(&index_path, "shards", "no sessions table"));
        }
        Ok(Self {
            index,
            index_path,
            tables,
            taxonomy,
        })
    }
}
