//! A minimal reader for the safetensors format: an 8-byte little-endian header length, a
//! JSON header (`name → {dtype, shape, data_offsets}`), then the raw tensor bytes.
//! Tensors are converted to f32 on load (F32, F16 and BF16 supported).

use crate::{Error, Result};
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

#[derive(serde::Deserialize)]
struct Entry {
    dtype: String,
    shape: Vec<usize>,
    data_offsets: [usize; 2],
}

/// Loads every floating-point tensor of a safetensors file (integer tensors, such as
/// `position_ids` buffers, are skipped).
pub fn load(path: &Path) -> Result<HashMap<String, Tensor>> {
    let bytes = fs_err::read(path)?;
    let bad = |message: String| Error::Model {
        path: path.to_owned(),
        message,
    };
    let header_len = bytes
        .get(..8)
        .map(|b| u64::from_le_bytes(b.try_into().unwrap_or_default()) as usize)
        .ok_or_else(|| bad("shorter than the 8-byte header length".into()))?;
    let header = bytes
        .get(8..8 + header_len)
        .ok_or_else(|| bad(format!("header of {header_len} bytes is truncated")))?;
    let mut entries: HashMap<String, serde_json::Value> =
        serde_json::from_slice(header).map_err(|e| bad(format!("header is not JSON: {e}")))?;
    entries.remove("__metadata__");
    let data = &bytes[8 + header_len..];
    let mut out = HashMap::with_capacity(entries.len());
    for (name, value) in entries {
        let entry: Entry =
            serde_json::from_value(value).map_err(|e| bad(format!("tensor `{name}`: {e}")))?;
        let [start, end] = entry.data_offsets;
        let raw = data.get(start..end).ok_or_else(|| {
            bad(format!(
                "tensor `{name}`: data {start}..{end} outside the file"
            ))
        })?;
        let n: usize = entry.shape.iter().product();
        let values: Vec<f32> = match entry.dtype.as_str() {
            "F32" => raw
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
            "F16" => raw
                .chunks_exact(2)
                .map(|c| f16_to_f32(u16::from_le_bytes([c[0], c[1]])))
                .collect(),
            "BF16" => raw
                .chunks_exact(2)
                .map(|c| f32::from_bits(u32::from(u16::from_le_bytes([c[0], c[1]])) << 16))
                .collect(),
            _ => continue,
        };
        if values.len() != n {
            return Err(bad(format!(
                "tensor `{name}`: {} values for shape {:?}",
                values.len(),
                entry.shape
            )));
        }
        out.insert(
            name,
            Tensor {
                shape: entry.shape,
                data: values,
            },
        );
    }
    Ok(out)
}

/// IEEE 754 half → single precision.
#[must_use]
pub fn f16_to_f32(h: u16) -> f32 {
    let sign = u32::from(h >> 15) << 31;
    let exp = u32::from((h >> 10) & 0x1f);
    let frac = u32::from(h & 0x3ff);
    let bits = match (exp, frac) {
        (0, 0) => sign,
        (0, _) => {
            // Subnormal: normalize.
            let mut e = 127 - 15 + 1;
            let mut f = frac;
            while f & 0x400 == 0 {
                f <<= 1;
                e -= 1;
            }
            sign | (e << 23) | ((f & 0x3ff) << 13)
        }
        (0x1f, _) => sign | 0x7f80_0000 | (frac << 13),
        _ => sign | ((exp + 127 - 15) << 23) | (frac << 13),
    };
    f32::from_bits(bits)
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
            err.contains("t.safetensors") && err.contains("outside the file"),
            "{err}"
        );
        assert_eq!(f16_to_f32(0xc000), -2.0);
        assert_eq!(f16_to_f32(0x0001), 2f32.powi(-24));
    }
}
