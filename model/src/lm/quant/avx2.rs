//! The kernel's AVX2 + FMA form: one output column's dot products with up to eight rows
//! at a time, each block dequantized into four registers and multiplied into the rows
//! straight away — the same arithmetic as the scalar `dequantize_lanes` followed by
//! `dots_lanes`, value for value and lane for lane (lane `l` of a row's accumulator takes
//! the products at `i ≡ l (mod 8)` in increasing `i`).
//!
//! Eight rows give eight independent chains of fused multiply-adds, enough to hide the
//! instruction's latency; the block's weights never leave the registers.
//!
//! `unsafe` is allowed here and nowhere else in the crate, for two things: calling the
//! `#[target_feature]` function, which [`available`] guards, and reinterpreting
//! fixed-size arrays as vector registers (`[f32; 8]` ↔ `__m256`, `[u8; 16]` ↔
//! `__m128i`: same size, every bit pattern valid). Memory is reached only through
//! slices — no raw pointers, so the bounds are the slices' own, and none of the pointer
//! intrinsics' debug checks sit in the inner loop of the test profile.
#![allow(unsafe_code)]

use super::{BlockFormat, lane_sum};
use std::arch::x86_64::{
    __m128i, __m256, _mm_and_si128, _mm_set1_epi8, _mm_srli_epi16, _mm_srli_si128, _mm256_add_ps,
    _mm256_cvtepi8_epi32, _mm256_cvtepi32_ps, _mm256_cvtepu8_epi32, _mm256_fmadd_ps, _mm256_mul_ps,
    _mm256_set1_ps, _mm256_setzero_ps, _mm256_sub_ps,
};
use std::sync::OnceLock;

/// Rows multiplied together against each dequantized block.
const TILE: usize = 8;

/// Whether this CPU has AVX2 and FMA (checked once).
pub(super) fn available() -> bool {
    static HAS: OnceLock<bool> = OnceLock::new();
    *HAS.get_or_init(|| {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    })
}

/// Eight f32 as a register.
#[inline]
fn reg(a: [f32; 8]) -> __m256 {
    // SAFETY: both are 32 bytes and every bit pattern is valid for either.
    unsafe { std::mem::transmute::<[f32; 8], __m256>(a) }
}

/// A register as eight f32.
#[inline]
fn arr(v: __m256) -> [f32; 8] {
    // SAFETY: as in `reg`.
    unsafe { std::mem::transmute::<__m256, [f32; 8]>(v) }
}

/// Sixteen bytes as a register.
#[inline]
fn reg16(a: [u8; 16]) -> __m128i {
    // SAFETY: both are 16 bytes and every bit pattern is valid for either.
    unsafe { std::mem::transmute::<[u8; 16], __m128i>(a) }
}

/// One weight row's blocks, as [`super::QuantMatrix::row`] gives them.
pub(super) struct Row<'a> {
    pub format: BlockFormat,
    pub scale: &'a [f32],
    pub offset: &'a [f32],
    pub quants: &'a [u8],
}

/// `out[r] = Σ_i w[i]·xs[r·k + i]` for the weight row `w` in `row`'s blocks.
///
/// # Panics
/// When the CPU lacks AVX2 or FMA, or the slices disagree on the sizes.
pub(super) fn column(row: &Row<'_>, xs: &[f32], out: &mut [f32]) {
    let blocks = row.scale.len();
    let k = blocks * 32;
    assert!(
        available()
            && row.quants.len() == blocks * row.format.quant_bytes()
            && (row.format != BlockFormat::Q4_1 || row.offset.len() == blocks)
            && xs.len() == out.len() * k,
        "column: sizes"
    );
    // SAFETY: the CPU has AVX2 + FMA (asserted).
    unsafe { column_avx2(row, xs, out) }
}

#[target_feature(enable = "avx2,fma")]
fn column_avx2(row: &Row<'_>, xs: &[f32], out: &mut [f32]) {
    let k = row.scale.len() * 32;
    let mut x_tiles = xs.chunks_exact(TILE * k);
    let mut o_tiles = out.chunks_exact_mut(TILE);
    for (xt, ot) in (&mut x_tiles).zip(&mut o_tiles) {
        tile::<TILE>(row, xt, ot);
    }
    let (xt, ot) = (x_tiles.remainder(), o_tiles.into_remainder());
    match ot.len() {
        0 => {}
        1 => tile::<1>(row, xt, ot),
        2 => tile::<2>(row, xt, ot),
        3 => tile::<3>(row, xt, ot),
        4 => tile::<4>(row, xt, ot),
        5 => tile::<5>(row, xt, ot),
        6 => tile::<6>(row, xt, ot),
        _ => tile::<7>(row, xt, ot),
    }
}

/// `R` rows (`xt`, `R·k` values) against the weight row.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn tile<const R: usize>(row: &Row<'_>, xt: &[f32], out: &mut [f32]) {
    let k = row.scale.len() * 32;
    let (x8, _) = xt.as_chunks::<8>();
    // Row r's eight-value groups are x8[r·k/8 ..][..k/8]; block b covers groups 4b..4b+4.
    let groups = k / 8;
    assert!(x8.len() == R * groups && out.len() == R);
    let mut acc = [_mm256_setzero_ps(); R];
    let nibble = _mm_set1_epi8(0x0f);
    let eight = _mm256_set1_ps(8.0);
    for b in 0..row.scale.len() {
        let d = _mm256_set1_ps(row.scale[b]);
        let w: [__m256; 4] = match row.format {
            BlockFormat::Q4_0 | BlockFormat::Q4_1 => {
                let (q, _) = row.quants.as_chunks::<16>();
                let bytes = reg16(q[b]);
                let lo = _mm_and_si128(bytes, nibble);
                let hi = _mm_and_si128(_mm_srli_epi16(bytes, 4), nibble);
                let halves = [lo, _mm_srli_si128(lo, 8), hi, _mm_srli_si128(hi, 8)];
                let m = row.offset.get(b).map(|&m| _mm256_set1_ps(m));
                halves.map(|v| {
                    let v = _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(v));
                    match m {
                        Some(m) => _mm256_add_ps(_mm256_mul_ps(v, d), m),
                        None => _mm256_mul_ps(_mm256_sub_ps(v, eight), d),
                    }
                })
            }
            BlockFormat::Q8_0 => {
                let (q, _) = row.quants.as_chunks::<16>();
                let (a, c) = (reg16(q[2 * b]), reg16(q[2 * b + 1]));
                [a, _mm_srli_si128(a, 8), c, _mm_srli_si128(c, 8)]
                    .map(|v| _mm256_mul_ps(_mm256_cvtepi32_ps(_mm256_cvtepi8_epi32(v)), d))
            }
        };
        for (r, a) in acc.iter_mut().enumerate() {
            let x = &x8[r * groups + 4 * b..r * groups + 4 * b + 4];
            for c in 0..4 {
                *a = _mm256_fmadd_ps(reg(x[c]), w[c], *a);
            }
        }
    }
    for (o, a) in out.iter_mut().zip(acc) {
        *o = lane_sum(&arr(a));
    }
}
