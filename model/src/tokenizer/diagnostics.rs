//! Representation diagnostics of a trained tokenizer on a chunk set (paper Table 3,
//! Appendix A.4): Time ℓ1 in normalized space, Spectral ℓ1 (mean of the STFT- and
//! CWT-magnitude ℓ1, computed with the rustfft reference views, not the training
//! code's), codebook use, and Jensen–Shannon divergences between token histograms
//! (natural log, ε = 1e-8 added to every count; bounded by ln 2 ≈ 0.693).

use super::data::{CHANNELS, Chunks, Normalization};
use super::model::SpectralVqVae;
use super::views::{cwt_magnitude, stft_magnitude};
use crate::Result;
use crate::metrics::representation::{js_divergence, spectral_l1, time_l1};
use crate::nn::tensor::{from_f32, to_f32, to_i64};
use serde::{Deserialize, Serialize};
use tch::Device;

/// Chunks per inference batch.
const BATCH: usize = 512;

/// Codes and reconstructions of a chunk set.
pub struct Encoded {
    /// Code per chunk.
    pub codes: Vec<u32>,
    /// Normalized input, `n × C × L`.
    pub x: Vec<f32>,
    /// Reconstruction from the codes, `n × C × L`.
    pub x_hat: Vec<f32>,
}

/// Encodes every chunk and decodes its code.
pub fn encode(
    model: &SpectralVqVae,
    norm: &Normalization,
    chunks: &Chunks,
    device: Device,
) -> Result<Encoded> {
    let x = norm.apply(chunks);
    let len = chunks.len;
    let per = CHANNELS * len;
    let mut codes = Vec::with_capacity(chunks.len());
    let mut x_hat = Vec::with_capacity(x.len());
    let _guard = tch::no_grad_guard();
    for start in (0..chunks.len()).step_by(BATCH) {
        let end = (start + BATCH).min(chunks.len());
        let b = (end - start) as i64;
        let xt = from_f32(
            &x[start * per..end * per],
            &[b, CHANNELS as i64, len as i64],
            device,
        );
        let groups: Vec<f32> = chunks.groups[start..end]
            .iter()
            .flat_map(|g| g.map(f32::from))
            .collect();
        let gt = from_f32(&groups, &[b, 3], device);
        let c = model.nearest(&model.encode(&xt, &gt));
        x_hat.extend(to_f32(&model.decode_codes(&c))?);
        codes.extend(to_i64(&c)?.into_iter().map(|v| v as u32));
    }
    Ok(Encoded { codes, x, x_hat })
}

/// Diagnostics of one chunk set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Chunks evaluated.
    pub chunks: usize,
    /// Time ℓ1 (normalized units), over present channels.
    pub time_l1: f64,
    /// Spectral ℓ1 = ½ (STFT ℓ1 + CWT ℓ1).
    pub spectral_l1: f64,
    /// |STFT| ℓ1.
    pub stft_l1: f64,
    /// |CWT| ℓ1.
    pub cwt_l1: f64,
    /// Codes used at least once.
    pub active_codes: usize,
    /// exp(entropy) of code use.
    pub perplexity: f64,
}

/// Counts per code.
#[must_use]
pub fn histogram(codes: &[u32], k: usize) -> Vec<f64> {
    let mut h = vec![0f64; k];
    for &c in codes {
        if let Some(v) = h.get_mut(c as usize) {
            *v += 1.0;
        }
    }
    h
}

/// exp(entropy) of a histogram.
#[must_use]
pub fn perplexity(h: &[f64]) -> f64 {
    let n: f64 = h.iter().sum();
    if n == 0.0 {
        return 0.0;
    }
    let ent: f64 = h
        .iter()
        .filter(|c| **c > 0.0)
        .map(|c| {
            let p = c / n;
            -p * p.ln()
        })
        .sum();
    ent.exp()
}

/// Diagnostics of `enc` (from [`encode`] of `chunks`).
pub fn diagnose(model: &SpectralVqVae, chunks: &Chunks, enc: &Encoded) -> Result<Diagnostics> {
    let len = chunks.len;
    let views = model.config().views;
    let (mut xs, mut hs) = (Vec::new(), Vec::new());
    let (mut s, mut s_hat, mut w, mut w_hat) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for i in 0..chunks.len() {
        for c in 0..CHANNELS {
            if !chunks.groups[i][c / 3] {
                continue;
            }
            let at = (i * CHANNELS + c) * len;
            let (a, b) = (&enc.x[at..at + len], &enc.x_hat[at..at + len]);
            xs.extend_from_slice(a);
            hs.extend_from_slice(b);
            s.extend(stft_magnitude(a, &views));
            s_hat.extend(stft_magnitude(b, &views));
            w.extend(cwt_magnitude(a, &views));
            w_hat.extend(cwt_magnitude(b, &views));
        }
    }
    let h = histogram(&enc.codes, model.config().codebook);
    let stft_l1 = spectral_l1(&s, &s_hat, &s, &s)? * 2.0;
    let cwt_l1 = spectral_l1(&w, &w, &w, &w_hat)? * 2.0;
    Ok(Diagnostics {
        chunks: chunks.len(),
        time_l1: time_l1(&xs, &hs)?,
        spectral_l1: spectral_l1(&s, &s_hat, &w, &w_hat)?,
        stft_l1,
        cwt_l1,
        active_codes: h.iter().filter(|c| **c > 0.0).count(),
        perplexity: perplexity(&h),
    })
}

/// JS divergence between the token histograms of two code lists.
pub fn js(a: &[u32], b: &[u32], k: usize) -> Result<f64> {
    js_divergence(&histogram(a, k), &histogram(b, k))
}
