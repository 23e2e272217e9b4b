//! A small GGUF reader (llama.cpp's model format, version 2 and 3): header, metadata,
//! tensor infos, alignment, and tensor data dequantized to f32.
//!
//! ```text
//! "GGUF" u32 version · u64 tensor count · u64 metadata count
//! metadata: string key · u32 type · value   (strings: u64 length + UTF-8; arrays: u32 type, u64 n, items)
//! tensor infos: string name · u32 n_dims · u64 dims[n] (fastest first) · u32 ggml type · u64 offset
//! padding to `general.alignment` (default 32) · tensor data (offsets relative to here)
//! ```
//! Dequantized block formats (32 values per block): `Q4_0`, `Q4_1`, `Q5_0`, `Q5_1`,
//! `Q8_0`, plus F32, F16 and BF16. K-quants (`Q2_K`…`Q6_K`) are refused with a clear
//! error naming the tensor: the bundled `SmolLM2` file is `Q4_1` with a `Q8_0` embedding.

use crate::{Error, Result};
use half::{bf16, f16};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A metadata value.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// Any unsigned integer type.
    U64(u64),
    /// Any signed integer type.
    I64(i64),
    /// f32 or f64.
    F64(f64),
    /// bool.
    Bool(bool),
    /// UTF-8 string.
    Str(String),
    /// An array.
    Array(Vec<Value>),
}

impl Value {
    /// As an unsigned integer.
    #[must_use]
    pub fn as_u64(&self) -> Option<u64> {
        match self {
            Self::U64(v) => Some(*v),
            Self::I64(v) => u64::try_from(*v).ok(),
            _ => None,
        }
    }

    /// As a float.
    #[must_use]
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Self::F64(v) => Some(*v),
            Self::U64(v) => Some(*v as f64),
            Self::I64(v) => Some(*v as f64),
            _ => None,
        }
    }

    /// As a string.
    #[must_use]
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Self::Str(s) => Some(s),
            _ => None,
        }
    }

    /// As an array.
    #[must_use]
    pub fn as_array(&self) -> Option<&[Value]> {
        match self {
            Self::Array(a) => Some(a),
            _ => None,
        }
    }
}

/// A tensor's description.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TensorInfo {
    /// Name (`blk.0.attn_q.weight`).
    pub name: String,
    /// Dimensions, fastest-varying first (GGUF order).
    pub dims: Vec<u64>,
    /// ggml type id.
    pub ggml_type: u32,
    /// Offset from the start of the data section.
    pub offset: u64,
}

impl TensorInfo {
    /// Number of values.
    #[must_use]
    pub fn elements(&self) -> u64 {
        self.dims.iter().product()
    }

    /// Row-major shape (slowest first), as tensor libraries use it.
    #[must_use]
    pub fn shape(&self) -> Vec<i64> {
        self.dims.iter().rev().map(|&d| d as i64).collect()
    }
}

/// A GGUF file, memory-resident.
pub struct Gguf {
    path: PathBuf,
    bytes: Vec<u8>,
    /// Format version.
    pub version: u32,
    /// Metadata by key.
    pub metadata: BTreeMap<String, Value>,
    /// Tensors by name.
    pub tensors: BTreeMap<String, TensorInfo>,
    data_start: usize,
}

struct Cursor<'a> {
    path: &'a Path,
    bytes: &'a [u8],
    at: usize,
}

impl Cursor<'_> {
    fn err(&self, what: &str) -> Error {
        Error::Model {
            path: self.path.to_owned(),
            message: format!("byte {}: {what}", self.at),
        }
    }

    fn take(&mut self, n: usize) -> Result<&[u8]> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.bytes.len())
            .ok_or_else(|| self.err(&format!("file ends inside a {n}-byte field")))?;
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }

    fn u32(&mut self) -> Result<u32> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn u64(&mut self) -> Result<u64> {
        let b = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }

    fn string(&mut self) -> Result<String> {
        let n = self.u64()?;
        let n = usize::try_from(n).map_err(|_| self.err("string length overflows"))?;
        let at = self.at;
        let b = self.take(n)?;
        String::from_utf8(b.to_vec()).map_err(|_| Error::Model {
            path: self.path.to_owned(),
            message: format!("byte {at}: string is not UTF-8"),
        })
    }

    fn value(&mut self, ty: u32, depth: usize) -> Result<Value> {
        let v = match ty {
            0 => Value::U64(u64::from(self.take(1)?[0])),
            1 => Value::I64(i64::from(self.take(1)?[0] as i8)),
            2 => {
                let b = self.take(2)?;
                Value::U64(u64::from(u16::from_le_bytes([b[0], b[1]])))
            }
            3 => {
                let b = self.take(2)?;
                Value::I64(i64::from(i16::from_le_bytes([b[0], b[1]])))
            }
            4 => Value::U64(u64::from(self.u32()?)),
            5 => Value::I64(i64::from(self.u32()? as i32)),
            6 => Value::F64(f64::from(f32::from_bits(self.u32()?))),
            7 => Value::Bool(self.take(1)?[0] != 0),
            8 => Value::Str(self.string()?),
            9 => {
                if depth > 4 {
                    return Err(self.err("arrays nested too deeply"));
                }
                let et = self.u32()?;
                let n = self.u64()?;
                if n > self.bytes.len() as u64 {
                    return Err(self.err(&format!("array of {n} items exceeds the file")));
                }
                let mut items = Vec::with_capacity(n as usize);
                for _ in 0..n {
                    items.push(self.value(et, depth + 1)?);
                }
                Value::Array(items)
            }
            10 => Value::U64(self.u64()?),
            11 => Value::I64(self.u64()? as i64),
            12 => Value::F64(f64::from_bits(self.u64()?)),
            _ => return Err(self.err(&format!("unknown metadata type {ty}"))),
        };
        Ok(v)
    }
}

/// ggml type ids this reader knows: (name, values per block, bytes per block).
fn block_layout(ty: u32) -> Option<(&'static str, usize, usize)> {
    Some(match ty {
        0 => ("F32", 1, 4),
        1 => ("F16", 1, 2),
        2 => ("Q4_0", 32, 18),
        3 => ("Q4_1", 32, 20),
        6 => ("Q5_0", 32, 22),
        7 => ("Q5_1", 32, 24),
        8 => ("Q8_0", 32, 34),
        30 => ("BF16", 1, 2),
        _ => return None,
    })
}

fn f16_at(b: &[u8], i: usize) -> f32 {
    f16::from_le_bytes([b[i], b[i + 1]]).to_f32()
}

/// Dequantizes one block of type `ty` into `out` (32 values, or 1 for plain floats).
fn dequantize_block(ty: u32, b: &[u8], out: &mut [f32]) {
    match ty {
        0 => out[0] = f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        1 => out[0] = f16_at(b, 0),
        30 => out[0] = bf16::from_le_bytes([b[0], b[1]]).to_f32(),
        // Q4_0: d, 16 bytes of nibbles; low nibbles are values 0..16, high 16..32.
        2 => {
            let d = f16_at(b, 0);
            for j in 0..16 {
                out[j] = (f32::from(b[2 + j] & 0x0f) - 8.0) * d;
                out[j + 16] = (f32::from(b[2 + j] >> 4) - 8.0) * d;
            }
        }
        // Q4_1: d, m, nibbles: v = d·q + m.
        3 => {
            let (d, m) = (f16_at(b, 0), f16_at(b, 2));
            for j in 0..16 {
                out[j] = f32::from(b[4 + j] & 0x0f) * d + m;
                out[j + 16] = f32::from(b[4 + j] >> 4) * d + m;
            }
        }
        // Q5_0: d, 32 high bits, nibbles: q = nibble | bit<<4, v = (q − 16)·d.
        6 => {
            let d = f16_at(b, 0);
            let qh = u32::from_le_bytes([b[2], b[3], b[4], b[5]]);
            for j in 0..16 {
                let h0 = ((qh >> j) & 1) << 4;
                let h1 = ((qh >> (j + 16)) & 1) << 4;
                out[j] = ((u32::from(b[6 + j] & 0x0f) | h0) as f32 - 16.0) * d;
                out[j + 16] = ((u32::from(b[6 + j] >> 4) | h1) as f32 - 16.0) * d;
            }
        }
        // Q5_1: d, m, 32 high bits, nibbles: v = d·q + m.
        7 => {
            let (d, m) = (f16_at(b, 0), f16_at(b, 2));
            let qh = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
            for j in 0..16 {
                let h0 = ((qh >> j) & 1) << 4;
                let h1 = ((qh >> (j + 16)) & 1) << 4;
                out[j] = (u32::from(b[8 + j] & 0x0f) | h0) as f32 * d + m;
                out[j + 16] = (u32::from(b[8 + j] >> 4) | h1) as f32 * d + m;
            }
        }
        // Q8_0: d, 32 signed bytes.
        8 => {
            let d = f16_at(b, 0);
            for j in 0..32 {
                out[j] = f32::from(b[2 + j] as i8) * d;
            }
        }
        _ => unreachable!("checked by block_layout"),
    }
}

impl Gguf {
    /// Reads and validates `path` (header, metadata, tensor infos, data bounds).
    pub fn open(path: &Path) -> Result<Self> {
        let bytes = fs_err::read(path)?;
        let mut c = Cursor {
            path,
            bytes: &bytes,
            at: 0,
        };
        if c.take(4)? != b"GGUF" {
            return Err(c.err("not a GGUF file (magic is not `GGUF`)"));
        }
        let version = c.u32()?;
        if !(2..=3).contains(&version) {
            return Err(c.err(&format!(
                "GGUF version {version}; this reader knows 2 and 3"
            )));
        }
        let n_tensors = c.u64()?;
        let n_kv = c.u64()?;
        let mut metadata = BTreeMap::new();
        for _ in 0..n_kv {
            let key = c.string()?;
            let ty = c.u32()?;
            let v = c.value(ty, 0)?;
            metadata.insert(key, v);
        }
        let mut tensors = BTreeMap::new();
        for _ in 0..n_tensors {
            let name = c.string()?;
            let n_dims = c.u32()?;
            if n_dims > 4 {
                return Err(c.err(&format!("tensor `{name}` has {n_dims} dimensions")));
            }
            let dims = (0..n_dims).map(|_| c.u64()).collect::<Result<Vec<_>>>()?;
            let ggml_type = c.u32()?;
            let offset = c.u64()?;
            tensors.insert(
                name.clone(),
                TensorInfo {
                    name,
                    dims,
                    ggml_type,
                    offset,
                },
            );
        }
        let align = metadata
            .get("general.alignment")
            .and_then(Value::as_u64)
            .unwrap_or(32) as usize;
        let data_start = c.at.div_ceil(align.max(1)) * align.max(1);
        let g = Self {
            path: path.to_owned(),
            bytes,
            version,
            metadata,
            tensors,
            data_start,
        };
        for t in g.tensors.values() {
            if let Some((_, per, size)) = block_layout(t.ggml_type) {
                let n = t.elements() as usize;
                let end = g.data_start + t.offset as usize + n.div_ceil(per) * size;
                if !n.is_multiple_of(per) || end > g.bytes.len() {
                    return Err(Error::Model {
                        path: g.path.clone(),
                        message: format!(
                            "tensor `{}`: {n} values at offset {} do not fit the file",
                            t.name, t.offset
                        ),
                    });
                }
            }
        }
        Ok(g)
    }

    /// A metadata value by key, or an error naming the key.
    pub fn get(&self, key: &str) -> Result<&Value> {
        self.metadata.get(key).ok_or_else(|| Error::Model {
            path: self.path.clone(),
            message: format!("metadata `{key}` missing"),
        })
    }

    /// An unsigned metadata value.
    pub fn get_u64(&self, key: &str) -> Result<u64> {
        self.get(key)?.as_u64().ok_or_else(|| Error::Model {
            path: self.path.clone(),
            message: format!("metadata `{key}` is not an integer"),
        })
    }

    /// A float metadata value.
    pub fn get_f64(&self, key: &str) -> Result<f64> {
        self.get(key)?.as_f64().ok_or_else(|| Error::Model {
            path: self.path.clone(),
            message: format!("metadata `{key}` is not a number"),
        })
    }

    /// The file.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A tensor dequantized to f32, row-major with [`TensorInfo::shape`].
    pub fn dequantize(&self, name: &str) -> Result<(Vec<f32>, Vec<i64>)> {
        let t = self.tensors.get(name).ok_or_else(|| Error::Model {
            path: self.path.clone(),
            message: format!("tensor `{name}` missing"),
        })?;
        let (_, per, size) = block_layout(t.ggml_type).ok_or_else(|| Error::Model {
            path: self.path.clone(),
            message: format!(
                "tensor `{name}`: ggml type {} is not supported (F32, F16, BF16, Q4_0, Q4_1, Q5_0, Q5_1, Q8_0 are)",
                t.ggml_type
            ),
        })?;
        let n = t.elements() as usize;
        let start = self.data_start + t.offset as usize;
        let data = &self.bytes[start..start + n.div_ceil(per) * size];
        let mut out = vec![0f32; n];
        for (block, dst) in data.chunks_exact(size).zip(out.chunks_mut(per)) {
            dequantize_block(t.ggml_type, block, dst);
        }
        Ok((out, t.shape()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn q4_1_and_q8_0_blocks_dequantize_by_the_formula() {
        let mut b = vec![0u8; 20];
        b[0..2].copy_from_slice(&f16::from_f32(0.5).to_le_bytes());
        b[2..4].copy_from_slice(&f16::from_f32(-1.0).to_le_bytes());
        b[4] = 0x3a; // low 0xa → value 0, high 0x3 → value 16
        let mut out = [0f32; 32];
        dequantize_block(3, &b, &mut out);
        assert_eq!(out[0], 10.0 * 0.5 - 1.0);
        assert_eq!(out[16], 3.0 * 0.5 - 1.0);
        assert_eq!(out[1], -1.0);
        let mut q = vec![0u8; 34];
        q[0..2].copy_from_slice(&f16::from_f32(0.25).to_le_bytes());
        q[2] = (-4i8) as u8;
        q[33] = 7;
        dequantize_block(8, &q, &mut out);
        assert_eq!((out[0], out[31]), (-1.0, 1.75));
    }

    #[test]
    fn truncated_and_foreign_files_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let p = dir.path().join("x.gguf");
        fs_err::write(&p, b"GGUF\x03\x00\x00\x00\x01").unwrap_or_else(|e| panic!("{e}"));
        let e = Gguf::open(&p)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("byte 8") && e.contains("file ends"), "{e}");
        fs_err::write(&p, b"PK\x03\x04rest").unwrap_or_else(|e| panic!("{e}"));
        let e = Gguf::open(&p)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("not a GGUF file"), "{e}");
    }
}
