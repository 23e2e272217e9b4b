//! Checkpoint files, each written whole or not at all: a temp file beside the target,
//! fsync'd, renamed over it, the folder fsync'd — a run killed mid-save keeps its
//! previous checkpoint.

use crate::{Error, Result};
use serde::{Serialize, de::DeserializeOwned};
use std::path::{Path, PathBuf};
use tch::Tensor;

fn tmp_path(target: &Path) -> PathBuf {
    let mut name = target.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".{}.tmp", std::process::id()));
    target.with_file_name(name)
}

fn commit(tmp: &Path, target: &Path) -> Result<()> {
    fs_err::File::open(tmp)?.sync_all()?;
    fs_err::rename(tmp, target)?;
    if let Some(dir) = target.parent().filter(|d| !d.as_os_str().is_empty()) {
        fs_err::File::open(dir)?.sync_all()?;
    }
    Ok(())
}

/// Writes named tensors as safetensors, atomically.
pub fn save_tensors(path: &Path, tensors: &[(String, Tensor)]) -> Result<()> {
    let tmp = tmp_path(path);
    let cpu: Vec<(String, Tensor)> = tensors
        .iter()
        .map(|(n, t)| {
            (
                n.clone(),
                t.detach().to_device(tch::Device::Cpu).contiguous(),
            )
        })
        .collect();
    if let Err(e) = Tensor::write_safetensors(&cpu, &tmp) {
        let _ = fs_err::remove_file(&tmp);
        return Err(Error::Model {
            path: path.to_owned(),
            message: e.to_string(),
        });
    }
    commit(&tmp, path)
}

/// Reads named tensors from a safetensors file.
pub fn load_tensors(path: &Path) -> Result<Vec<(String, Tensor)>> {
    Tensor::read_safetensors(path).map_err(|e| Error::Model {
        path: path.to_owned(),
        message: e.to_string(),
    })
}

/// Writes `value` as pretty JSON, atomically.
pub fn save_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut bytes = serde_json::to_vec_pretty(value)
        .map_err(|e| Error::Invalid(format!("{}: {e}", path.display())))?;
    bytes.push(b'\n');
    narrated_dataset::write_atomic(path, &bytes)?;
    Ok(())
}

/// Reads JSON, naming the file and the position on error.
pub fn load_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = fs_err::read_to_string(path)?;
    serde_json::from_str(&text).map_err(|e| Error::Input {
        path: path.to_owned(),
        line: e.line(),
        message: e.to_string(),
    })
}
