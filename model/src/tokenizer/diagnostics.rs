//! Representation diagnostics of a trained tokenizer on a chunk set (paper Table 3,
//! Appendix A.4): Time ℓ1 in normalized space, Spectral ℓ1 (mean of the STFT- and
//! CWT-magnitude ℓ1, computed with the rustfft reference views, not the training
//! code's), codebook use, and Jensen–Shannon divergences between token histograms
//! (natural log, ε = 1e-8 added to every count; bounded by ln 2 ≈ 0.693).
//!
//! The measures are `metrics::representation`'s; what this adds is the masking (a channel
//! group a sensor lacks counts in no mean) and one parallel pass over a whole chunk set.

use super::data::{CHANNELS, Chunks, Normalization};
use super::model::SpectralVqVae;
use super::views::ReferenceViews;
use crate::Result;
use crate::nn::tensor::{from_f32, to_f32, to_i64};
use narrated_eval::metrics::representation::{
    js_divergence, perplexity, sum_abs_diff, token_histogram,
};
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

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
    /// Every code's decoding, `K × C × L`.
    pub prototypes: Vec<f32>,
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
    let every = Tensor::arange(model.config().codebook as i64, (Kind::Int64, device));
    let prototypes = to_f32(&model.decode_codes(&every))?;
    Ok(Encoded {
        codes,
        x,
        x_hat,
        prototypes,
    })
}

/// Diagnostics of one chunk set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Chunks evaluated.
    pub chunks: usize,
    /// Time ℓ1 (normalized units), over present channels.
    pub time_l1: f64,
    /// Time ℓ1 had every chunk been given the code whose decoding is nearest to it in
    /// ℓ1: what the codebook's decodings allow, whatever the encoder. `time_l1` minus
    /// this is the encoder's assignment gap; this alone bounds any better encoder.
    #[serde(default)]
    pub best_code_time_l1: f64,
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

/// Sums of absolute differences and counts: time, STFT, CWT.
#[derive(Clone, Copy, Default)]
struct Sums {
    time: (f64, usize),
    best_code: (f64, usize),
    stft: (f64, usize),
    cwt: (f64, usize),
}

fn abs_diff(a: &[f32], b: &[f32]) -> (f64, usize) {
    (sum_abs_diff(a, b), a.len())
}

fn sums_of(
    range: std::ops::Range<usize>,
    chunks: &Chunks,
    enc: &Encoded,
    views: &ReferenceViews,
) -> Sums {
    let len = chunks.len;
    let mut s = Sums::default();
    let add = |acc: &mut (f64, usize), d: (f64, usize)| {
        acc.0 += d.0;
        acc.1 += d.1;
    };
    for i in range {
        for c in 0..CHANNELS {
            if !chunks.groups[i][c / 3] {
                continue;
            }
            let at = (i * CHANNELS + c) * len;
            let (a, b) = (&enc.x[at..at + len], &enc.x_hat[at..at + len]);
            add(&mut s.time, abs_diff(a, b));
            add(&mut s.stft, abs_diff(&views.stft(a), &views.stft(b)));
            add(&mut s.cwt, abs_diff(&views.cwt(a), &views.cwt(b)));
        }
        add(&mut s.best_code, best_code(i, chunks, enc));
    }
    s
}

/// ℓ1 sum (and sample count) of chunk `i` against the code decoding nearest to it.
fn best_code(i: usize, chunks: &Chunks, enc: &Encoded) -> (f64, usize) {
    let per = CHANNELS * chunks.len;
    let x = &enc.x[i * per..(i + 1) * per];
    let present: Vec<usize> = (0..CHANNELS).filter(|c| chunks.groups[i][c / 3]).collect();
    let best = enc
        .prototypes
        .chunks_exact(per)
        .map(|p| {
            present
                .iter()
                .map(|c| {
                    let at = c * chunks.len..(c + 1) * chunks.len;
                    sum_abs_diff(&x[at.clone()], &p[at])
                })
                .sum::<f64>()
        })
        .fold(f64::INFINITY, f64::min);
    (best, present.len() * chunks.len)
}

/// Diagnostics of `enc` (from [`encode`] of `chunks`), the spectral views computed by
/// the rustfft reference on all cores.
pub fn diagnose(model: &SpectralVqVae, chunks: &Chunks, enc: &Encoded) -> Result<Diagnostics> {
    let views = ReferenceViews::new(model.config().views, chunks.len);
    let threads = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let per = chunks.len().div_ceil(threads).max(1);
    let parts: Vec<Sums> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..chunks.len())
            .step_by(per)
            .map(|start| {
                let views = &views;
                scope.spawn(move || {
                    sums_of(start..(start + per).min(chunks.len()), chunks, enc, views)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_default())
            .collect()
    });
    let mut total = Sums::default();
    for p in parts {
        for (acc, d) in [
            (&mut total.time, p.time),
            (&mut total.best_code, p.best_code),
            (&mut total.stft, p.stft),
            (&mut total.cwt, p.cwt),
        ] {
            acc.0 += d.0;
            acc.1 += d.1;
        }
    }
    if total.time.1 == 0 {
        return Err(crate::Error::Invalid("no chunk to diagnose".into()));
    }
    let mean = |(s, n): (f64, usize)| s / n.max(1) as f64;
    let h = token_histogram(&enc.codes, model.config().codebook)?;
    let (stft_l1, cwt_l1) = (mean(total.stft), mean(total.cwt));
    Ok(Diagnostics {
        chunks: chunks.len(),
        time_l1: mean(total.time),
        best_code_time_l1: mean(total.best_code),
        spectral_l1: 0.5 * (stft_l1 + cwt_l1),
        stft_l1,
        cwt_l1,
        active_codes: h.iter().filter(|c| **c > 0.0).count(),
        perplexity: perplexity(&h),
    })
}

/// JS divergence between the token histograms of two code lists.
pub fn js(a: &[u32], b: &[u32], k: usize) -> Result<f64> {
    Ok(js_divergence(
        &token_histogram(a, k)?,
        &token_histogram(b, k)?,
    )?)
}

/// JS divergence between the token histogram of all of `chunks` and that of each of the
/// paper's missing-sensor subsets (`release::splits::MISSING_SENSOR_SUBSETS`), for the
/// subsets with at least one chunk (the full set itself is skipped: its divergence is 0).
pub fn missing_sensor_js(chunks: &Chunks, codes: &[u32], k: usize) -> Result<Vec<(String, f64)>> {
    use narrated_release::splits::MISSING_SENSOR_SUBSETS;
    let mut out = Vec::new();
    for (name, positions) in MISSING_SENSOR_SUBSETS {
        if positions.len() == narrated_dataset::BodyPosition::ALL.len() {
            continue;
        }
        let subset: Vec<u32> = chunks
            .meta
            .iter()
            .zip(codes)
            .filter(|(m, _)| positions.iter().any(|p| p.code() == m.position))
            .map(|(_, c)| *c)
            .collect();
        if !subset.is_empty() {
            out.push((name.to_owned(), js(codes, &subset, k)?));
        }
    }
    Ok(out)
}
