//! Decoding on the file's own quantized weights: `x · Wᵀ` straight from the GGUF's
//! `Q4_0` / `Q4_1` / `Q8_0` blocks, for the few rows of a decode step.
//!
//! **Why.** A decode step multiplies a handful of rows (one per caption of the batch) by
//! every weight of the model, so it is bound by reading the weights: SmolLM2-135M's
//! linear layers are ≈ 590 MB as the f32 tensors libtorch multiplies, ≈ 85 MB as the
//! file's 4.5-bit blocks. On this project's 2-core AVX2 machine libtorch's f32 GEMM runs
//! such a step at ≈ 13 GFLOP/s; the ops that would read int8 weights (`tch` reaches
//! only `_weight_int8pack_mm`) fall back to scalar code there (see
//! `docs/notes/experiments.md`, "Weight-quantized decoding").
//!
//! **Exact weights.** Each output column dequantizes its row of blocks into an L1-sized
//! scratch row with the reader's own formula (`Q4_1`: `q·d + m`, a multiply then an add,
//! as [`super::gguf`] computes it), so the weights are bit for bit the f32 tensors'; the
//! activations stay f32. Only the summation order differs from libtorch's GEMM: the
//! products are accumulated with fused multiply-adds in eight lanes (summed in a fixed
//! order at the end), the same code on every CPU — compiled with AVX2 + FMA where the CPU
//! has them, and otherwise the identical arithmetic in scalar form — so a result does not
//! depend on the machine's vector width.
//!
//! **When.** Only where nothing needs a gradient (training backpropagates through the
//! f32 tensors) and for at most [`QUANT_ROWS`] rows: beyond that libtorch's blocked GEMM,
//! which reuses each weight across many rows, is faster (`make bench-lm-decode` measures
//! both side by side).

#[cfg(target_arch = "x86_64")]
mod avx2;

use super::gguf::Gguf;
use crate::Result;
use rayon::prelude::{IndexedParallelIterator, ParallelIterator, ParallelSliceMut};
use tch::{Device, Kind, Tensor};

/// The most rows (batch × new positions) a call takes the quantized path for.
pub const QUANT_ROWS: i64 = 16;

/// Output columns a parallel task computes.
const COLUMNS_PER_TASK: usize = 32;

/// The block formats this kernel reads (32 weights a block).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BlockFormat {
    /// `d` (f16), 16 bytes of nibbles: `(q − 8)·d`.
    Q4_0,
    /// `d`, `m` (f16), 16 bytes of nibbles: `q·d + m`.
    Q4_1,
    /// `d` (f16), 32 signed bytes: `q·d`.
    Q8_0,
}

impl BlockFormat {
    /// The format of ggml type id `ty`, if this kernel reads it.
    #[must_use]
    pub fn of_ggml(ty: u32) -> Option<Self> {
        match ty {
            2 => Some(Self::Q4_0),
            3 => Some(Self::Q4_1),
            8 => Some(Self::Q8_0),
            _ => None,
        }
    }

    /// Bytes a block of 32 weights takes in the file.
    #[must_use]
    pub fn block_bytes(self) -> usize {
        match self {
            Self::Q4_0 => 18,
            Self::Q4_1 => 20,
            Self::Q8_0 => 34,
        }
    }

    /// Bytes of a block's quants (the block less its f16 scale and offset).
    #[must_use]
    pub fn quant_bytes(self) -> usize {
        match self {
            Self::Q4_0 | Self::Q4_1 => 16,
            Self::Q8_0 => 32,
        }
    }
}

/// A weight matrix `[n, k]` (out × in features) from the file's blocks, row-major,
/// `k / 32` blocks a row: each block's scale (and `Q4_1`'s offset) converted from f16 to
/// f32 once, at load, and its quants as the file packs them (16 bytes of nibbles, or 32
/// signed bytes).
#[derive(Clone, Debug)]
pub struct QuantMatrix {
    format: BlockFormat,
    n: usize,
    k: usize,
    scale: Vec<f32>,
    offset: Vec<f32>,
    quants: Vec<u8>,
}

fn f16_at(b: &[u8], i: usize) -> f32 {
    half::f16::from_le_bytes([b[i], b[i + 1]]).to_f32()
}

impl QuantMatrix {
    /// The blocks of `format` for an `[n, k]` matrix; `None` when `k` is not a whole
    /// number of blocks or `blocks` has the wrong length.
    #[must_use]
    pub fn new(format: BlockFormat, n: usize, k: usize, blocks: &[u8]) -> Option<Self> {
        let size = format.block_bytes();
        if !k.is_multiple_of(32) || blocks.len() != n * k / 32 * size {
            return None;
        }
        let count = n * k / 32;
        let (mut scale, mut offset) = (Vec::with_capacity(count), Vec::new());
        let mut quants = Vec::with_capacity(count * format.quant_bytes());
        for b in blocks.chunks_exact(size) {
            scale.push(f16_at(b, 0));
            let body = if format == BlockFormat::Q4_1 {
                offset.push(f16_at(b, 2));
                &b[4..]
            } else {
                &b[2..]
            };
            quants.extend_from_slice(body);
        }
        Some(Self {
            format,
            n,
            k,
            scale,
            offset,
            quants,
        })
    }

    /// Tensor `name` of `g` kept quantized, when it is a 2-D matrix of a format this
    /// kernel reads (`None` otherwise: the caller keeps the f32 path alone).
    pub fn from_gguf(g: &Gguf, name: &str) -> Result<Option<Self>> {
        let (ty, shape, bytes) = g.raw(name)?;
        let (Some(format), [n, k]) = (BlockFormat::of_ggml(ty), shape.as_slice()) else {
            return Ok(None);
        };
        Ok(Self::new(format, *n as usize, *k as usize, bytes))
    }

    /// Output features.
    #[must_use]
    pub fn rows(&self) -> usize {
        self.n
    }

    /// Input features.
    #[must_use]
    pub fn cols(&self) -> usize {
        self.k
    }

    /// Row `j`'s blocks: (scales, offsets — empty but for `Q4_1` —, quants).
    fn row(&self, j: usize) -> (&[f32], &[f32], &[u8]) {
        let blocks = self.k / 32;
        let bytes = blocks * self.format.quant_bytes();
        let offset = if self.offset.is_empty() {
            &self.offset[..]
        } else {
            &self.offset[j * blocks..(j + 1) * blocks]
        };
        (
            &self.scale[j * blocks..(j + 1) * blocks],
            offset,
            &self.quants[j * bytes..(j + 1) * bytes],
        )
    }

    /// Row `j` dequantized into `out` (`k` values), the reader's formula.
    fn dequantize_row(&self, j: usize, out: &mut [f32]) {
        let (scale, offset, quants) = self.row(j);
        dequantize_lanes(self.format, scale, offset, quants, out);
    }

    /// Column `j` of the product: `out[r] = Σ_i W[j, i]·xs[r·k + i]`, `scratch` a
    /// `k`-value buffer the scalar form dequantizes into.
    fn column(&self, j: usize, xs: &[f32], scratch: &mut [f32], out: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if avx2::available() {
            let (scale, offset, quants) = self.row(j);
            let row = avx2::Row {
                format: self.format,
                scale,
                offset,
                quants,
            };
            avx2::column(&row, xs, out);
            return;
        }
        self.dequantize_row(j, scratch);
        dots_lanes(scratch, xs, out);
    }

    /// `x · Wᵀ` for `x: [.., k]` (f32, on the CPU): `[.., n]`.
    ///
    /// # Panics
    /// When `x` is not a CPU f32 tensor whose last dimension is `k`.
    pub fn matmul_t(&self, x: &Tensor) -> Tensor {
        let shape = x.size();
        assert_eq!(
            x.device(),
            Device::Cpu,
            "the quantized kernel runs on the CPU"
        );
        assert_eq!(shape.last().copied(), Some(self.k as i64), "input width");
        let flat = x
            .to_kind(Kind::Float)
            .reshape([-1, self.k as i64])
            .contiguous();
        let m = flat.size()[0] as usize;
        let mut xs = vec![0f32; m * self.k];
        flat.copy_data(&mut xs, m * self.k);
        let out_t = self.columns(&xs, m);
        let mut out_shape = shape;
        *out_shape.last_mut().unwrap_or(&mut 0) = self.n as i64;
        Tensor::from_slice(&out_t)
            .view([self.n as i64, m as i64])
            .tr()
            .contiguous()
            .view(out_shape.as_slice())
    }

    /// `[n, m]`: every output column's dot products with the `m` rows of `xs`.
    fn columns(&self, xs: &[f32], m: usize) -> Vec<f32> {
        let mut out_t = vec![0f32; self.n * m];
        let task = |(t, chunk): (usize, &mut [f32])| {
            let mut scratch = vec![0f32; self.k];
            for (c, dst) in chunk.chunks_exact_mut(m).enumerate() {
                self.column(t * COLUMNS_PER_TASK + c, xs, &mut scratch, dst);
            }
        };
        if tch::get_num_threads() > 1 {
            out_t
                .par_chunks_mut(COLUMNS_PER_TASK * m)
                .enumerate()
                .for_each(task);
        } else {
            out_t
                .chunks_mut(COLUMNS_PER_TASK * m)
                .enumerate()
                .for_each(task);
        }
        out_t
    }
}

/// The scalar form of the dequantization: the reader's formula per value.
fn dequantize_lanes(
    format: BlockFormat,
    scale: &[f32],
    offset: &[f32],
    quants: &[u8],
    out: &mut [f32],
) {
    let per = format.quant_bytes();
    for (b, (q, dst)) in quants
        .chunks_exact(per)
        .zip(out.chunks_exact_mut(32))
        .enumerate()
    {
        let d = scale[b];
        match format {
            BlockFormat::Q4_0 => {
                for i in 0..16 {
                    dst[i] = (f32::from(q[i] & 0x0f) - 8.0) * d;
                    dst[i + 16] = (f32::from(q[i] >> 4) - 8.0) * d;
                }
            }
            BlockFormat::Q4_1 => {
                let m = offset[b];
                for i in 0..16 {
                    dst[i] = f32::from(q[i] & 0x0f) * d + m;
                    dst[i + 16] = f32::from(q[i] >> 4) * d + m;
                }
            }
            BlockFormat::Q8_0 => {
                for i in 0..32 {
                    dst[i] = f32::from(q[i] as i8) * d;
                }
            }
        }
    }
}

/// The scalar form of the dot products, lane for lane what `avx2::column` computes:
/// lane `l` accumulates the products at `i ≡ l (mod 8)` with fused multiply-adds, and
/// the lanes are summed by [`lane_sum`].
fn dots_lanes(w: &[f32], xs: &[f32], out: &mut [f32]) {
    let k = w.len();
    for (x, o) in xs.chunks_exact(k).zip(out.iter_mut()) {
        let mut a = [0f32; 8];
        for (w8, x8) in w.chunks_exact(8).zip(x.chunks_exact(8)) {
            for l in 0..8 {
                a[l] = x8[l].mul_add(w8[l], a[l]);
            }
        }
        *o = lane_sum(&a);
    }
}

/// The eight lanes summed pairwise, always in this order (the vector code's horizontal
/// sum: the two halves, then the halves of that, then the last pair).
fn lane_sum(a: &[f32; 8]) -> f32 {
    ((a[0] + a[4]) + (a[2] + a[6])) + ((a[1] + a[5]) + (a[3] + a[7]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random blocks of `format` for an `[n, k]` matrix (f16 scales of a few units).
    fn random_blocks(format: BlockFormat, n: usize, k: usize, seed: u64) -> Vec<u8> {
        let mut s = seed;
        let mut next = || {
            s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            (s >> 33) as u32
        };
        let blocks = n * k / 32;
        let mut out = Vec::with_capacity(blocks * format.block_bytes());
        for _ in 0..blocks {
            let scale = half::f16::from_f32(0.01 + (next() % 100) as f32 * 1e-3);
            out.extend(scale.to_le_bytes());
            if format == BlockFormat::Q4_1 {
                out.extend(half::f16::from_f32(-0.05 * (next() % 7) as f32).to_le_bytes());
            }
            let body = format.block_bytes() - out.len() % format.block_bytes();
            out.extend((0..body).map(|_| next() as u8));
        }
        out
    }

    /// The same matrix dequantized to f32 by the GGUF reader's own code path.
    fn dequantized(q: &QuantMatrix) -> Tensor {
        let mut w = vec![0f32; q.n * q.k];
        for (j, row) in w.chunks_exact_mut(q.k).enumerate() {
            q.dequantize_row(j, row);
        }
        Tensor::from_slice(&w).view([q.n as i64, q.k as i64])
    }

    #[test]
    fn every_format_multiplies_like_libtorch_on_the_dequantized_weights() {
        tch::manual_seed(5);
        for format in [BlockFormat::Q4_0, BlockFormat::Q4_1, BlockFormat::Q8_0] {
            let (n, k) = (70, 96);
            let q = QuantMatrix::new(format, n, k, &random_blocks(format, n, k, 9)).unwrap();
            let w = dequantized(&q);
            // 1 to 9 rows: every remainder of the row tile; a [2, 3, k] input keeps its shape.
            for m in 1..=9 {
                let x = Tensor::randn([m, k as i64], (Kind::Float, Device::Cpu));
                let ours = q.matmul_t(&x);
                let reference = x.matmul(&w.tr());
                let d = (&ours - &reference).abs().max().double_value(&[]);
                let scale = reference.abs().max().double_value(&[]);
                assert!(
                    d <= 1e-5 * scale,
                    "{format:?}, {m} rows: differs by {d} (of {scale})"
                );
            }
            let x = Tensor::randn([2, 3, k as i64], (Kind::Float, Device::Cpu));
            assert_eq!(q.matmul_t(&x).size(), [2, 3, n as i64]);
        }
    }

    #[test]
    fn the_q4_1_formula_is_the_readers() {
        // One block: d = 0.5, m = −1, nibbles 0x21 → values 1 (low) and 2 (high).
        let mut b = Vec::new();
        b.extend(half::f16::from_f32(0.5).to_le_bytes());
        b.extend(half::f16::from_f32(-1.0).to_le_bytes());
        b.extend([0x21u8; 16]);
        let q = QuantMatrix::new(BlockFormat::Q4_1, 1, 32, &b).unwrap();
        let mut w = [0f32; 32];
        q.dequantize_row(0, &mut w);
        assert_eq!(w[..16], [-0.5; 16]);
        assert_eq!(w[16..], [0.0; 16]);
    }

    #[test]
    fn the_result_does_not_depend_on_the_threads() {
        let format = BlockFormat::Q4_1;
        let (n, k) = (100, 64);
        let q = QuantMatrix::new(format, n, k, &random_blocks(format, n, k, 2)).unwrap();
        tch::manual_seed(1);
        let x = Tensor::randn([5, k as i64], (Kind::Float, Device::Cpu));
        let threads = tch::get_num_threads();
        tch::set_num_threads(1);
        let one = q.matmul_t(&x);
        tch::set_num_threads(2);
        let two = q.matmul_t(&x);
        tch::set_num_threads(threads);
        assert!(one.equal(&two));
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_vector_code_computes_what_the_scalar_code_does_bit_for_bit() {
        if !avx2::available() {
            return; // nothing to compare on this CPU: the scalar code is all it runs
        }
        tch::manual_seed(8);
        for format in [BlockFormat::Q4_0, BlockFormat::Q4_1, BlockFormat::Q8_0] {
            let (n, k) = (3, 128);
            let q = QuantMatrix::new(format, n, k, &random_blocks(format, n, k, 4)).unwrap();
            let (scale, offset, quants) = q.row(2);
            let row = avx2::Row {
                format,
                scale,
                offset,
                quants,
            };
            let mut w = vec![0f32; k];
            q.dequantize_row(2, &mut w);
            // Full tiles of eight and every remainder.
            for m in [1, 5, 8, 13, 16, 17] {
                let x = Tensor::randn([m as i64, k as i64], (Kind::Float, Device::Cpu));
                let mut xs = vec![0f32; m * k];
                x.copy_data(&mut xs, m * k);
                let (mut scalar, mut vector) = (vec![0f32; m], vec![0f32; m]);
                dots_lanes(&w, &xs, &mut scalar);
                avx2::column(&row, &xs, &mut vector);
                assert_eq!(scalar, vector, "{format:?}, {m} rows");
            }
        }
    }

    #[test]
    fn a_matrix_of_the_wrong_size_is_refused() {
        assert!(QuantMatrix::new(BlockFormat::Q8_0, 2, 32, &[0; 67]).is_none());
        assert!(QuantMatrix::new(BlockFormat::Q8_0, 2, 30, &[0; 68]).is_none());
    }
}
