//! ggml's block formats, dequantized to f32: the legacy 32-value blocks (`Q4_0`, `Q4_1`,
//! `Q5_0`, `Q5_1`, `Q8_0`), the K-quants' 256-value super-blocks (`Q2_K`, `Q4_K`, `Q5_K`,
//! `Q6_K`: Gemma 3's `Q4_K_M` file mixes `Q4_K`, `Q6_K` and `Q5_0`), and plain F32, F16 and
//! BF16. `Q3_K` and the `IQ*` codebook formats are refused by [`block_layout`] (no file this
//! project reads uses them).
//!
//! Each format's arithmetic follows ggml's reference `dequantize_row_*` in the order
//! gguf-py's numpy code evaluates it (a multiply, then an add or subtract, never fused),
//! so `tests/gguf_reference.rs` can hold every value to gguf-py's bit for bit.

use half::{bf16, f16};

/// The types [`block_layout`] knows, for error messages.
pub const KNOWN: &str = "F32, F16, BF16, Q4_0, Q4_1, Q5_0, Q5_1, Q8_0, Q2_K, Q4_K, Q5_K, Q6_K";

/// Values in a K-quant super-block.
const QK_K: usize = 256;

/// ggml type ids this reader knows: (name, values per block, bytes per block).
#[must_use]
pub fn block_layout(ty: u32) -> Option<(&'static str, usize, usize)> {
    Some(match ty {
        0 => ("F32", 1, 4),
        1 => ("F16", 1, 2),
        2 => ("Q4_0", 32, 18),
        3 => ("Q4_1", 32, 20),
        6 => ("Q5_0", 32, 22),
        7 => ("Q5_1", 32, 24),
        8 => ("Q8_0", 32, 34),
        10 => ("Q2_K", QK_K, 84),
        12 => ("Q4_K", QK_K, 144),
        13 => ("Q5_K", QK_K, 176),
        14 => ("Q6_K", QK_K, 210),
        30 => ("BF16", 1, 2),
        _ => return None,
    })
}

fn f16_at(b: &[u8], i: usize) -> f32 {
    f16::from_le_bytes([b[i], b[i + 1]]).to_f32()
}

/// Dequantizes one block of type `ty` into `out` (its values per block: 1 for plain
/// floats, 32 for the legacy formats, 256 for K-quants).
pub fn dequantize_block(ty: u32, b: &[u8], out: &mut [f32]) {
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
        10 => dequantize_q2_k(b, out),
        12 => dequantize_q4_k(b, out, false),
        13 => dequantize_q4_k(b, out, true),
        14 => dequantize_q6_k(b, out),
        _ => unreachable!("checked by block_layout"),
    }
}

/// A K-quant's 6-bit scale and minimum of sub-block `j` (of 8), packed in 12 bytes
/// (ggml's `get_scale_min_k4`).
fn scale_min_k4(j: usize, q: &[u8]) -> (f32, f32) {
    let (d, m) = if j < 4 {
        (q[j] & 63, q[j + 4] & 63)
    } else {
        (
            (q[j + 4] & 0x0f) | ((q[j - 4] >> 6) << 4),
            (q[j + 4] >> 4) | ((q[j] >> 6) << 4),
        )
    };
    (f32::from(d), f32::from(m))
}

/// `Q4_K` (144 bytes: d, dmin, 12 bytes of scales, 128 of nibbles) or, with `five`,
/// `Q5_K` (176: the same and 32 bytes of fifth bits before the nibbles): eight sub-blocks
/// of 32, `v = (d·sc)·q − dmin·m`.
fn dequantize_q4_k(b: &[u8], out: &mut [f32], five: bool) {
    let (d, dmin) = (f16_at(b, 0), f16_at(b, 2));
    let scales = &b[4..16];
    let (qh, qs) = if five {
        (&b[16..48], &b[48..176])
    } else {
        (&b[0..0], &b[16..144])
    };
    for (j, dst) in out.chunks_exact_mut(32).enumerate() {
        let (sc, m) = scale_min_k4(j, scales);
        let (dl, ml) = (d * sc, dmin * m);
        // Sub-blocks 2i and 2i + 1 share 32 bytes: low nibbles, then high.
        let bytes = &qs[32 * (j / 2)..32 * (j / 2) + 32];
        for (l, v) in dst.iter_mut().enumerate() {
            let mut q = if j % 2 == 0 {
                bytes[l] & 0x0f
            } else {
                bytes[l] >> 4
            };
            if five {
                q |= ((qh[l] >> j) & 1) << 4;
            }
            *v = dl * f32::from(q) - ml;
        }
    }
}

/// `Q6_K` (210 bytes: 128 bytes of low nibbles, 64 of high bit pairs, 16 signed 8-bit
/// scales, d): two halves of 128, `v = (d·sc)·(q − 32)` with one scale per 16 values.
fn dequantize_q6_k(b: &[u8], out: &mut [f32]) {
    let d = f16_at(b, 208);
    for (h, dst) in out.chunks_exact_mut(128).enumerate() {
        let (ql, qh) = (&b[64 * h..64 * h + 64], &b[128 + 32 * h..128 + 32 * h + 32]);
        let sc = &b[192 + 8 * h..192 + 8 * h + 8];
        for (i, v) in dst.iter_mut().enumerate() {
            // Quarter `s` of the half: low nibbles of ql[0..32], of ql[32..64], then
            // their high nibbles; the high bits are qh's bit pair `s`.
            let (s, l) = (i / 32, i % 32);
            let low = ql[l + 32 * (s % 2)];
            let low = if s < 2 { low & 0x0f } else { low >> 4 };
            let q = i32::from(low | (((qh[l] >> (2 * s)) & 3) << 4)) - 32;
            let dl = d * f32::from(sc[i / 16] as i8);
            *v = dl * q as f32;
        }
    }
}

/// `Q2_K` (84 bytes: 16 bytes of 4-bit scale and minimum pairs, 64 of 2-bit quants, d,
/// dmin): sixteen groups of 16, `v = (d·sc)·q − dmin·m`.
fn dequantize_q2_k(b: &[u8], out: &mut [f32]) {
    let (d, dmin) = (f16_at(b, 80), f16_at(b, 82));
    for (i, v) in out.iter_mut().enumerate() {
        // Half h of 128 values reads 32 bytes; quarter s of it is their bit pair s.
        let (h, s, l) = (i / 128, (i % 128) / 32, i % 32);
        let q = (b[16 + 32 * h + l] >> (2 * s)) & 3;
        let sc = b[i / 16];
        let (dl, ml) = (d * f32::from(sc & 0x0f), dmin * f32::from(sc >> 4));
        *v = dl * f32::from(q) - ml;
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
    fn every_type_has_a_layout_and_the_k_quants_fill_their_super_block() {
        for ty in [10, 12, 13, 14] {
            let (_, per, size) = block_layout(ty).unwrap_or(("?", 0, 0));
            assert_eq!(per, QK_K);
            let mut b = vec![0x5au8; size];
            // Finite f16 scales wherever the format keeps them.
            for at in [0, 2, 80, 82, 208] {
                if at + 2 <= size {
                    b[at..at + 2].copy_from_slice(&f16::from_f32(0.125).to_le_bytes());
                }
            }
            let mut out = vec![f32::NAN; per];
            dequantize_block(ty, &b, &mut out);
            assert!(out.iter().all(|v| v.is_finite()), "type {ty}");
        }
        assert!(block_layout(11).is_none(), "Q3_K is refused");
    }
}
