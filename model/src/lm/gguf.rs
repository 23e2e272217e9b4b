//! A small GGUF reader (llama.cpp's model format, version 2 and 3): header, metadata,
//! tensor infos, alignment, and tensor data dequantized to f32.
//!
//! ```text
//! "GGUF" u32 version · u64 tensor count · u64 metadata count
//! metadata: string key · u32 type · value   (strings: u64 length + UTF-8; arrays: u32 type, u64 n, items)
//! tensor infos: string name · u32 n_dims · u64 dims[n] (fastest first) · u32 ggml type · u64 offset
//! padding to `general.alignment` (default 32) · tensor data (offsets relative to here)
//! ```
//! The block formats it dequantizes are [`super::blocks`]'s; any other ggml type is
//! refused with an error naming the tensor and the types it knows.

use super::blocks::{block_layout, dequantize_block};
use crate::{Error, Result};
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
                "tensor `{name}`: ggml type {} is not supported ({} are)",
                t.ggml_type,
                super::blocks::KNOWN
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
