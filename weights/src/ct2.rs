//! CTranslate2 model folders: reading `model.bin`, checking a Whisper folder before an
//! engine loads it, and the pieces every Whisper engine shares (GPT-2's byte-level
//! vocabulary, librosa's Slaney mel bank).
//!
//! `model.bin`: u32 version (6), u16-length-prefixed strings, the spec name (`WhisperSpec`),
//! u32 revision, u32 variable count, then per variable: name, u8 rank, u32 dims, u8 dtype
//! (0 f32, 1 i8, 2 i16, 3 i32, 4 f16, 5 bf16), u32 byte count, data; then aliases.
//!
//! Why check a folder ourselves: CTranslate2 loads a truncated `model.bin` or a vocabulary
//! of the wrong size with an error that names neither the file nor what is wrong (or, for
//! the vocabulary, not at all: the decoder then emits ids that map to the wrong words).
//! [`WhisperFolder::check`] walks the header without reading the weights, so the check
//! costs milliseconds even for large-v3.

use crate::{Error, Result};
use std::collections::BTreeMap;
use std::io::{BufReader, Read as _, Seek as _, SeekFrom};
use std::path::{Path, PathBuf};

/// The `model.bin` format version this reader understands.
const FORMAT_VERSION: u32 = 6;

/// A variable's header: shape, dtype and where its data lies.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VarHeader {
    /// Dimensions, outermost first.
    pub dims: Vec<usize>,
    /// CT2 dtype code (0 f32, 1 i8, 2 i16, 3 i32, 4 f16, 5 bf16).
    pub dtype: u8,
    /// Byte offset of the data in the file.
    pub offset: u64,
    /// Byte count of the data.
    pub bytes: usize,
}

/// Reads a `model.bin` front to back, naming the file and the offset of any fault.
pub(crate) struct Reader {
    inner: BufReader<fs_err::File>,
    at: u64,
    len: u64,
    path: PathBuf,
}

impl Reader {
    pub(crate) fn open(path: &Path) -> Result<Self> {
        let file = fs_err::File::open(path)?;
        let len = file.metadata()?.len();
        Ok(Self {
            inner: BufReader::new(file),
            at: 0,
            len,
            path: path.to_owned(),
        })
    }

    pub(crate) fn err(&self, what: &str) -> Error {
        Error::Model {
            path: self.path.clone(),
            message: format!("offset {}: {what}", self.at),
        }
    }

    fn room(&self, n: usize) -> Result<()> {
        if self.at + n as u64 > self.len {
            return Err(self.err(&format!(
                "truncated: {n} bytes wanted, the file ends at {}",
                self.len
            )));
        }
        Ok(())
    }

    pub(crate) fn bytes(&mut self, n: usize) -> Result<Vec<u8>> {
        self.room(n)?;
        let mut buf = vec![0; n];
        self.inner.read_exact(&mut buf)?;
        self.at += n as u64;
        Ok(buf)
    }

    fn skip(&mut self, n: usize) -> Result<()> {
        self.room(n)?;
        self.inner.seek(SeekFrom::Current(n as i64))?;
        self.at += n as u64;
        Ok(())
    }

    fn u8(&mut self) -> Result<u8> {
        Ok(self.bytes(1)?[0])
    }

    fn u16(&mut self) -> Result<u16> {
        let s = self.bytes(2)?;
        Ok(u16::from_le_bytes([s[0], s[1]]))
    }

    pub(crate) fn u32(&mut self) -> Result<u32> {
        let s = self.bytes(4)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }

    fn string(&mut self) -> Result<String> {
        let n = usize::from(self.u16()?);
        let s = self.bytes(n)?;
        Ok(String::from_utf8_lossy(&s)
            .trim_end_matches('\0')
            .to_owned())
    }

    /// Version and spec; the spec must be `spec`.
    pub(crate) fn preamble(&mut self, spec: &str) -> Result<()> {
        let version = self.u32()?;
        if version != FORMAT_VERSION {
            return Err(self.err(&format!(
                "CTranslate2 format version {version}, expected {FORMAT_VERSION}"
            )));
        }
        let found = self.string()?;
        if found != spec {
            return Err(self.err(&format!("spec `{found}` is not {spec}")));
        }
        let _revision = self.u32()?;
        Ok(())
    }

    /// One variable's name and header; its data is next (read it or [`Self::skip`] it).
    pub(crate) fn variable(&mut self) -> Result<(String, VarHeader)> {
        let name = self.string()?;
        let rank = self.u8()?;
        let dims = (0..rank)
            .map(|_| self.u32().map(|d| d as usize))
            .collect::<Result<Vec<_>>>()?;
        let dtype = self.u8()?;
        let bytes = self.u32()? as usize;
        let head = VarHeader {
            dims,
            dtype,
            offset: self.at,
            bytes,
        };
        Ok((name, head))
    }
}

/// Every variable header of a `model.bin` of spec `spec`, the data skipped (and checked to
/// lie inside the file).
///
/// # Errors
/// A file that is not a CT2 model of that spec, or one that ends before its last variable.
pub fn inventory(path: &Path, spec: &str) -> Result<BTreeMap<String, VarHeader>> {
    let mut r = Reader::open(path)?;
    r.preamble(spec)?;
    let n = r.u32()?;
    let mut out = BTreeMap::new();
    for _ in 0..n {
        let (name, head) = r.variable()?;
        r.skip(head.bytes)?;
        out.insert(name, head);
    }
    Ok(out)
}

/// A CTranslate2 Whisper folder that has passed [`WhisperFolder::check`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WhisperFolder {
    /// The folder.
    pub dir: PathBuf,
    /// Its vocabulary, one GPT-2 byte-level string per token id.
    pub vocabulary: Vec<String>,
    /// Mel bins the encoder takes (80; 128 for large-v3).
    pub n_mels: usize,
    /// Encoder positions (1500 = 30 s).
    pub n_audio_ctx: usize,
    /// Encoder and decoder layers.
    pub layers: (usize, usize),
}

impl WhisperFolder {
    /// Checks that `dir` holds a complete Whisper model whose vocabulary matches it.
    ///
    /// # Errors
    /// A missing file, a truncated or foreign `model.bin`, or a vocabulary whose size is
    /// not the model's output size — each naming the file.
    pub fn check(dir: &Path) -> Result<Self> {
        let bin = dir.join("model.bin");
        if !bin.is_file() {
            return Err(Error::Model {
                path: bin,
                message: "missing: a CTranslate2 Whisper folder holds model.bin, config.json and vocabulary.txt (or vocabulary.json)".into(),
            });
        }
        let vars = inventory(&bin, "WhisperSpec")?;
        let dims = |name: &str| {
            vars.get(name)
                .map(|v| v.dims.clone())
                .ok_or_else(|| Error::Model {
                    path: bin.clone(),
                    message: format!("no variable `{name}`: not a complete Whisper model"),
                })
        };
        let emb = dims("decoder/embeddings/weight")?;
        let conv1 = dims("encoder/conv1/weight")?;
        let pos = dims("encoder/position_encodings/encodings")?;
        let layers = |prefix: &str| {
            (0..1024)
                .take_while(|i| {
                    vars.contains_key(&format!("{prefix}/layer_{i}/ffn/linear_0/weight"))
                })
                .count()
        };
        let (vocab_path, vocabulary) = read_vocabulary(dir)?;
        if vocabulary.len() != emb[0] {
            return Err(Error::Model {
                path: vocab_path,
                message: format!(
                    "{} tokens, but {} has {} output rows: the vocabulary belongs to another model",
                    vocabulary.len(),
                    bin.display(),
                    emb[0]
                ),
            });
        }
        Ok(Self {
            dir: dir.to_owned(),
            vocabulary,
            n_mels: conv1.get(1).copied().unwrap_or(0),
            n_audio_ctx: pos[0],
            layers: (layers("encoder"), layers("decoder")),
        })
    }
}

/// The folder's vocabulary: `vocabulary.txt` (one token a line) or `vocabulary.json` (a
/// list), as CTranslate2's converters write it.
fn read_vocabulary(dir: &Path) -> Result<(PathBuf, Vec<String>)> {
    let txt = dir.join("vocabulary.txt");
    if txt.is_file() {
        let text = fs_err::read_to_string(&txt)?;
        return Ok((txt, text.lines().map(str::to_owned).collect()));
    }
    let json = dir.join("vocabulary.json");
    if json.is_file() {
        let list: Vec<String> =
            serde_json::from_slice(&fs_err::read(&json)?).map_err(|e| Error::Model {
                path: json.clone(),
                message: format!("not a JSON list of tokens: {e}"),
            })?;
        return Ok((json, list));
    }
    Err(Error::Model {
        path: txt,
        message: "missing (and no vocabulary.json beside it)".into(),
    })
}

/// GPT-2's byte ↔ printable-character table, inverted: char → byte.
#[must_use]
pub fn byte_decoder() -> BTreeMap<char, u8> {
    let mut printable: Vec<u32> = (u32::from('!')..=u32::from('~')).collect();
    printable.extend(u32::from('¡')..=u32::from('¬'));
    printable.extend(u32::from('®')..=u32::from('ÿ'));
    let mut map = BTreeMap::new();
    let mut extra = 0;
    for b in 0..=255u32 {
        let c = if printable.contains(&b) {
            b
        } else {
            extra += 1;
            255 + extra
        };
        if let (Some(ch), Ok(byte)) = (char::from_u32(c), u8::try_from(b)) {
            map.insert(ch, byte);
        }
    }
    map
}

/// librosa's `filters.mel(sr=16000, n_fft=400, n_mels=n_mels)` (Slaney scale and norm),
/// row-major `[n_mels, 201]`: the bank Whisper's feature extractor uses.
#[must_use]
pub fn slaney_mel_filters(n_mels: usize) -> Vec<f32> {
    let (sr, n_fft) = (16_000.0_f64, 400usize);
    let hz_to_mel = |f: f64| {
        if f < 1000.0 {
            f * 3.0 / 200.0
        } else {
            15.0 + (f / 1000.0).ln() / (6.4_f64.ln() / 27.0)
        }
    };
    let mel_to_hz = |m: f64| {
        if m < 15.0 {
            m * 200.0 / 3.0
        } else {
            1000.0 * ((m - 15.0) * (6.4_f64.ln() / 27.0)).exp()
        }
    };
    let n_freq = n_fft / 2 + 1;
    let fft: Vec<f64> = (0..n_freq).map(|i| i as f64 * sr / n_fft as f64).collect();
    let (lo, hi) = (hz_to_mel(0.0), hz_to_mel(sr / 2.0));
    let pts: Vec<f64> = (0..n_mels + 2)
        .map(|i| mel_to_hz(lo + (hi - lo) * i as f64 / (n_mels + 1) as f64))
        .collect();
    let mut out = Vec::with_capacity(n_mels * n_freq);
    for m in 0..n_mels {
        let enorm = 2.0 / (pts[m + 2] - pts[m]);
        for &f in &fft {
            let lower = (f - pts[m]) / (pts[m + 1] - pts[m]);
            let upper = (pts[m + 2] - f) / (pts[m + 2] - pts[m + 1]);
            out.push((lower.min(upper).max(0.0) * enorm) as f32);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A minimal `WhisperSpec` file with the variables the check reads.
    fn tiny_model(vocab: usize) -> Vec<u8> {
        let mut b = Vec::new();
        let s = |b: &mut Vec<u8>, t: &str| {
            b.extend_from_slice(&(t.len() as u16 + 1).to_le_bytes());
            b.extend_from_slice(t.as_bytes());
            b.push(0);
        };
        b.extend_from_slice(&6u32.to_le_bytes());
        s(&mut b, "WhisperSpec");
        b.extend_from_slice(&3u32.to_le_bytes());
        let vars: [(&str, Vec<u32>); 4] = [
            ("decoder/embeddings/weight", vec![vocab as u32, 2]),
            ("encoder/conv1/weight", vec![2, 80, 3]),
            ("encoder/position_encodings/encodings", vec![1500, 2]),
            ("encoder/layer_0/ffn/linear_0/weight", vec![2, 2]),
        ];
        b.extend_from_slice(&(vars.len() as u32).to_le_bytes());
        for (name, dims) in vars {
            s(&mut b, name);
            b.push(dims.len() as u8);
            for d in &dims {
                b.extend_from_slice(&d.to_le_bytes());
            }
            b.push(0);
            let n = dims.iter().product::<u32>() as usize * 4;
            b.extend_from_slice(&(n as u32).to_le_bytes());
            b.extend(std::iter::repeat_n(0u8, n));
        }
        b
    }

    fn folder(bin: &[u8], vocab: usize) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        fs_err::write(dir.path().join("model.bin"), bin).unwrap();
        let lines: Vec<String> = (0..vocab).map(|i| format!("t{i}")).collect();
        fs_err::write(dir.path().join("vocabulary.txt"), lines.join("\n")).unwrap();
        dir
    }

    #[test]
    fn a_whole_folder_passes_and_reports_its_shape() {
        let dir = folder(&tiny_model(10), 10);
        let f = WhisperFolder::check(dir.path()).unwrap();
        assert_eq!(
            (f.vocabulary.len(), f.n_mels, f.n_audio_ctx),
            (10, 80, 1500)
        );
        assert_eq!(f.layers, (1, 0));
    }

    #[test]
    fn a_truncated_model_names_the_file_and_offset() {
        let bin = tiny_model(10);
        let dir = folder(&bin[..bin.len() - 7], 10);
        let e = WhisperFolder::check(dir.path()).unwrap_err().to_string();
        assert!(e.contains("model.bin") && e.contains("truncated"), "{e}");
        assert!(e.contains("offset"), "{e}");
    }

    #[test]
    fn a_vocabulary_of_another_size_names_the_vocabulary() {
        let dir = folder(&tiny_model(10), 9);
        let e = WhisperFolder::check(dir.path()).unwrap_err().to_string();
        assert!(
            e.contains("vocabulary.txt") && e.contains("9 tokens"),
            "{e}"
        );
        assert!(e.contains("10 output rows"), "{e}");
    }

    #[test]
    fn a_foreign_file_is_refused() {
        let mut bin = tiny_model(10);
        bin[0] = 5;
        let dir = folder(&bin, 10);
        let e = WhisperFolder::check(dir.path()).unwrap_err().to_string();
        assert!(e.contains("format version 5"), "{e}");
    }

    #[test]
    fn the_mel_bank_is_librosas() {
        // faster-whisper's bank (librosa's, n_mels 80), row 1, columns 1 and 2
        let m = slaney_mel_filters(80);
        assert_eq!(m.len(), 80 * 201);
        assert!((m[201 + 1] - 0.001_990_82).abs() < 1e-6, "{}", m[201 + 1]);
        assert!((m[201 + 2] - 0.022_871_77).abs() < 1e-6, "{}", m[201 + 2]);
        assert_eq!(slaney_mel_filters(128).len(), 128 * 201);
    }
}
