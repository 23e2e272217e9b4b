//! Safetensors weights as f32 tensors: the `safetensors` crate parses and checks the file
//! (header, offsets, sizes), `half` widens F16 and BF16. Integer tensors (`position_ids`
//! buffers) are skipped.

use crate::{Error, Result};
use safetensors::{Dtype, SafeTensors};
use std::collections::HashMap;
use std::path::Path;

/// A dense f32 tensor, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    /// Dimensions, outermost first.
    pub shape: Vec<usize>,
    /// Values, row-major.
    pub data: Vec<f32>,
}

/// Loads every floating-point tensor of a safetensors file.
pub fn load(path: &Path) -> Result<HashMap<String, Tensor>> {
    let bytes = fs_err::read(path)?;
    let bad = |message: String| Error::Model {
        path: path.to_owned(),
        message,
    };
    let file =
        SafeTensors::deserialize(&bytes).map_err(|e| bad(format!("not safetensors: {e}")))?;
    let mut out = HashMap::new();
    for (name, view) in file.tensors() {
        let raw = view.data();
        let values: Vec<f32> = match view.dtype() {
            Dtype::F32 => raw
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
            Dtype::F16 => raw
                .chunks_exact(2)
                .map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32())
                .collect(),
            Dtype::BF16 => raw
                .chunks_exact(2)
                .map(|c| half::bf16::from_le_bytes([c[0], c[1]]).to_f32())
                .collect(),
            _ => continue,
        };
        out.insert(
            name,
            Tensor {
                shape: view.shape().to_vec(),
                data: values,
            },
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_a_handmade_file_and_rejects_truncation() {
        let header = br#"{"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"b":{"dtype":"F16","shape":[1],"data_offsets":[8,10]},"__metadata__":{"format":"pt"}}"#;
        let mut bytes = (header.len() as u64).to_le_bytes().to_vec();
        bytes.extend_from_slice(header);
        bytes.extend_from_slice(&1.5f32.to_le_bytes());
        bytes.extend_from_slice(&(-2.0f32).to_le_bytes());
        bytes.extend_from_slice(&0x3c00u16.to_le_bytes()); // 1.0 in f16
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.safetensors");
        fs_err::write(&path, &bytes).unwrap();
        let t = load(&path).unwrap();
        assert_eq!(t["a"].data, vec![1.5, -2.0]);
        assert_eq!(t["b"].data, vec![1.0]);
        fs_err::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        let err = load(&path).unwrap_err().to_string();
        assert!(
            err.contains("t.safetensors") && err.contains("not safetensors"),
            "{err}"
        );
    }
}
