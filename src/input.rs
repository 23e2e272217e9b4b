//! Reading JSON-lines inputs with errors that name the file and line.

use anyhow::Context as _;
use serde::de::DeserializeOwned;
use std::io::BufRead as _;
use std::path::Path;

/// Reads one `T` per non-empty line of `path` (`-` is stdin).
pub fn read_jsonl<T: DeserializeOwned>(path: &Path) -> anyhow::Result<Vec<T>> {
    read_jsonl_checked(path, |_: &T| Ok(()))
}

/// [`read_jsonl`], refusing any line that `check` rejects (its message names what is wrong)
/// with the file and line.
pub fn read_jsonl_checked<T: DeserializeOwned>(
    path: &Path,
    check: impl Fn(&T) -> Result<(), String>,
) -> anyhow::Result<Vec<T>> {
    let reader: Box<dyn std::io::BufRead> = if path.as_os_str() == "-" {
        Box::new(std::io::BufReader::new(std::io::stdin()))
    } else {
        Box::new(std::io::BufReader::new(fs_err::File::open(path)?))
    };
    let mut out = Vec::new();
    for (i, line) in reader.lines().enumerate() {
        let line = line.with_context(|| format!("reading {}", path.display()))?;
        if line.trim().is_empty() {
            continue;
        }
        let value = serde_json::from_str(&line).map_err(|e| narrated_eval::Error::Input {
            path: path.to_owned(),
            line: i + 1,
            message: e.to_string(),
        })?;
        check(&value).map_err(|message| narrated_eval::Error::Input {
            path: path.to_owned(),
            line: i + 1,
            message,
        })?;
        out.push(value);
    }
    Ok(out)
}

/// Reads a whole JSON file.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text = fs_err::read_to_string(path)?;
    serde_json::from_str(&text).map_err(|e| {
        anyhow::Error::new(narrated_eval::Error::Input {
            path: path.to_owned(),
            line: e.line(),
            message: e.to_string(),
        })
    })
}
