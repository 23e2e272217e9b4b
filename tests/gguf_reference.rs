//! The GGUF reader's block formats against gguf-py (`gguf.quants.dequantize`, ggml's own
//! Python package, in the reference venv): random blocks of every quantized type the
//! reader knows — the legacy 32-value formats and the K-quants Gemma 3's `Q4_K_M` file
//! mixes — must dequantize to the same f32 values, bit for bit.
//!
//! Needs the reference venv, set up by `make test`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use narrated_model::lm::blocks::{block_layout, dequantize_block};
use serde_json::json;
use std::fmt::Write as _;

/// `count` blocks of type `ty`: random bytes, with the f16 scales (at `scale_at` within
/// each block) set to finite normal values between 2⁻¹⁰ and 2⁻², either sign, as real
/// files hold them (random bits would be infinities and NaNs at times).
fn random_blocks(ty: u32, count: usize, scale_at: &[usize], seed: u64) -> Vec<u8> {
    let (_, _, size) = block_layout(ty).unwrap();
    let mut s = seed;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut out = Vec::with_capacity(count * size);
    for _ in 0..count {
        let mut b: Vec<u8> = (0..size).map(|_| next() as u8).collect();
        for &at in scale_at {
            // f16 bits: sign, a 5-bit exponent of 5..=13 (bias 15), a random mantissa.
            let bits = ((next() % 2) << 15) | ((5 + next() % 9) << 10) | (next() % 1024);
            b[at..at + 2].copy_from_slice(&(bits as u16).to_le_bytes());
        }
        out.extend(b);
    }
    out
}

#[test]
fn every_block_format_dequantizes_as_gguf_py_does() {
    // (ggml type, where its f16 scales sit in a block)
    let types: [(u32, &[usize]); 9] = [
        (2, &[0]),       // Q4_0
        (3, &[0, 2]),    // Q4_1
        (6, &[0]),       // Q5_0
        (7, &[0, 2]),    // Q5_1
        (8, &[0]),       // Q8_0
        (10, &[80, 82]), // Q2_K
        (12, &[0, 2]),   // Q4_K
        (13, &[0, 2]),   // Q5_K
        (14, &[208]),    // Q6_K
    ];
    let cases: Vec<(u32, Vec<u8>)> = types
        .iter()
        .enumerate()
        .map(|(i, (ty, at))| (*ty, random_blocks(*ty, 6, at, 0x9e37 + i as u64)))
        .collect();
    let hex = |b: &[u8]| {
        b.iter().fold(String::new(), |mut s, x| {
            let _ = write!(s, "{x:02x}");
            s
        })
    };
    let request: Vec<_> = cases
        .iter()
        .map(|(ty, b)| json!({"type": ty, "hex": hex(b)}))
        .collect();
    let reference = common::run_reference("gguf_dequantize.py", &json!({"blocks": request}));
    for (i, (ty, bytes)) in cases.iter().enumerate() {
        let (name, per, size) = block_layout(*ty).unwrap();
        let mut ours = vec![0f32; bytes.len() / size * per];
        for (b, dst) in bytes.chunks_exact(size).zip(ours.chunks_exact_mut(per)) {
            dequantize_block(*ty, b, dst);
        }
        let theirs: Vec<f64> = serde_json::from_value(reference["values"][i].clone()).unwrap();
        assert_eq!(ours.len(), theirs.len(), "{name}: value count");
        for (j, (a, b)) in ours.iter().zip(&theirs).enumerate() {
            assert_eq!(
                a.to_bits(),
                (*b as f32).to_bits(),
                "{name}, value {j}: ours {a}, gguf-py {b}"
            );
        }
    }
}
