//! The two spectral views of a chunk, each implemented twice on purpose:
//!
//! - **on tensors** ([`TensorViews`]): batched and differentiable, for the encoders'
//!   inputs and for the spectral reconstruction losses taken on the decoder's output;
//! - **with rustfft** ([`stft_magnitude`], [`cwt_magnitude`]): the reference the
//!   diagnostics (Spectral ℓ1) are computed with, and that tests check the tensor
//!   versions against.
//!
//! Definitions (paper Appendix B.1), per channel of a chunk of `L` samples:
//!
//! - **STFT**: periodic Hann window of `n_fft` samples (default 16 ≈ 0.53 s at 30 Hz),
//!   hop 4, the signal reflect-padded by `n_fft/2` on both sides (PyTorch's `center=True`),
//!   one-sided: `n_fft/2 + 1` bins × `1 + ⌊L/hop⌋` frames, magnitude.
//! - **CWT**: complex Morlet `ψ(u) = π^(-1/4) e^(iω₀u) e^(-u²/2)`, ω₀ = 6, at `S`
//!   scales (default 16) spaced geometrically from 2 samples (≈ 14 Hz at 30 Hz, below
//!   Nyquist) to `L/2` samples; `CWT(a,b) = a^(-1/2) Σₜ x(t) ψ*((t−b)/a)` for every
//!   sample `b` of the chunk, the signal zero outside it; magnitude.

use rustfft::{Fft, FftPlanner, num_complex::Complex};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::sync::Arc;
use tch::{Device, Kind, Tensor};

/// Parameters of the spectral views.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewConfig {
    /// STFT window (and FFT) length, samples (even).
    pub n_fft: usize,
    /// STFT hop, samples.
    pub hop: usize,
    /// Number of CWT scales.
    pub scales: usize,
    /// Morlet centre frequency ω₀.
    pub omega0: f64,
}

impl Default for ViewConfig {
    fn default() -> Self {
        Self {
            n_fft: 16,
            hop: 4,
            scales: 16,
            omega0: 6.0,
        }
    }
}

impl ViewConfig {
    /// STFT bins × frames for a chunk of `len` samples.
    #[must_use]
    pub fn stft_shape(&self, len: usize) -> (usize, usize) {
        (self.n_fft / 2 + 1, 1 + len / self.hop)
    }

    /// The CWT scales (samples) for a chunk of `len` samples.
    #[must_use]
    pub fn cwt_scales(&self, len: usize) -> Vec<f64> {
        let (lo, hi) = (2.0_f64, (len as f64 / 2.0).max(2.5));
        if self.scales == 1 {
            return vec![lo];
        }
        (0..self.scales)
            .map(|i| lo * (hi / lo).powf(i as f64 / (self.scales - 1) as f64))
            .collect()
    }
}

fn hann(n: usize) -> Vec<f64> {
    (0..n)
        .map(|t| 0.5 - 0.5 * (2.0 * PI * t as f64 / n as f64).cos())
        .collect()
}

fn reflect(i: isize, len: usize) -> usize {
    let last = len as isize - 1;
    let mut j = i;
    // One reflection suffices while the pad is shorter than the signal.
    if j < 0 {
        j = -j;
    }
    if j > last {
        j = 2 * last - j;
    }
    j.clamp(0, last) as usize
}

/// The conjugated, scale-normalized Morlet at lag `d` (samples) and scale `a`.
fn morlet_conj(d: f64, a: f64, omega0: f64) -> Complex<f64> {
    let u = d / a;
    let env = PI.powf(-0.25) * (-0.5 * u * u).exp() / a.sqrt();
    Complex::new(env * (omega0 * u).cos(), -env * (omega0 * u).sin())
}

/// The rustfft reference for one chunk length: FFT plans, the window and the wavelets'
/// spectra computed once, then applied to any number of channels.
pub struct ReferenceViews {
    cfg: ViewConfig,
    len: usize,
    window: Vec<f64>,
    stft_fft: Arc<dyn Fft<f64>>,
    n: usize,
    fwd: Arc<dyn Fft<f64>>,
    inv: Arc<dyn Fft<f64>>,
    /// Per scale, the spectrum of the reversed, conjugated wavelet (length `n`).
    kernels: Vec<Vec<Complex<f64>>>,
}

impl ReferenceViews {
    /// Plans and kernels for chunks of `len` samples.
    #[must_use]
    pub fn new(cfg: ViewConfig, len: usize) -> Self {
        let n = (3 * len).next_power_of_two();
        let mut planner = FftPlanner::<f64>::new();
        let (fwd, inv) = (planner.plan_fft_forward(n), planner.plan_fft_inverse(n));
        let kernels = cfg
            .cwt_scales(len)
            .into_iter()
            .map(|a| {
                // y[b] = Σₜ x[t]·k[t−b] = (x ∗ k̃)[b] with k̃[j] = k[−j], stored circularly.
                let mut k = vec![Complex::new(0.0, 0.0); n];
                for j in -(len as isize - 1)..len as isize {
                    k[j.rem_euclid(n as isize) as usize] = morlet_conj(-j as f64, a, cfg.omega0);
                }
                fwd.process(&mut k);
                k
            })
            .collect();
        Self {
            cfg,
            len,
            window: hann(cfg.n_fft),
            stft_fft: planner.plan_fft_forward(cfg.n_fft),
            n,
            fwd,
            inv,
            kernels,
        }
    }

    /// |STFT| of one channel, `[bins][frames]` row-major.
    #[must_use]
    pub fn stft(&self, x: &[f32]) -> Vec<f32> {
        let (bins, frames) = self.cfg.stft_shape(x.len());
        let n = self.cfg.n_fft;
        let half = (n / 2) as isize;
        let mut out = vec![0f32; bins * frames];
        let mut buf = vec![Complex::new(0.0, 0.0); n];
        for f in 0..frames {
            for (t, b) in buf.iter_mut().enumerate() {
                let i = (f * self.cfg.hop + t) as isize - half;
                *b = Complex::new(f64::from(x[reflect(i, x.len())]) * self.window[t], 0.0);
            }
            self.stft_fft.process(&mut buf);
            for k in 0..bins {
                out[k * frames + f] = buf[k].norm() as f32;
            }
        }
        out
    }

    /// |CWT| of one channel, `[scales][samples]` row-major, by FFT convolution.
    #[must_use]
    pub fn cwt(&self, x: &[f32]) -> Vec<f32> {
        let len = self.len;
        let mut xs: Vec<Complex<f64>> = (0..self.n)
            .map(|i| Complex::new(x.get(i).map_or(0.0, |v| f64::from(*v)), 0.0))
            .collect();
        self.fwd.process(&mut xs);
        let mut out = vec![0f32; self.kernels.len() * len];
        let mut buf = vec![Complex::new(0.0, 0.0); self.n];
        for (s, k) in self.kernels.iter().enumerate() {
            for ((b, kv), xv) in buf.iter_mut().zip(k).zip(&xs) {
                *b = kv * xv;
            }
            self.inv.process(&mut buf);
            for b in 0..len {
                out[s * len + b] = (buf[b].norm() / self.n as f64) as f32;
            }
        }
        out
    }
}

/// |STFT| of one channel, `[bins][frames]` row-major, with rustfft.
#[must_use]
pub fn stft_magnitude(x: &[f32], cfg: &ViewConfig) -> Vec<f32> {
    ReferenceViews::new(*cfg, x.len()).stft(x)
}

/// |CWT| of one channel, `[scales][samples]` row-major, by FFT convolution (rustfft).
#[must_use]
pub fn cwt_magnitude(x: &[f32], cfg: &ViewConfig) -> Vec<f32> {
    ReferenceViews::new(*cfg, x.len()).cwt(x)
}

/// The spectral views on tensors, for one chunk length.
pub struct TensorViews {
    cfg: ViewConfig,
    len: usize,
    window: Tensor,
    /// `[S·L, L]` real and imaginary parts of the CWT as a linear map.
    cwt_re: Tensor,
    cwt_im: Tensor,
}

impl TensorViews {
    /// Precomputes the window and the CWT matrices for chunks of `len` samples.
    #[must_use]
    pub fn new(cfg: ViewConfig, len: usize, device: Device) -> Self {
        let scales = cfg.cwt_scales(len);
        let mut re = Vec::with_capacity(scales.len() * len * len);
        let mut im = Vec::with_capacity(scales.len() * len * len);
        for &a in &scales {
            for b in 0..len {
                for t in 0..len {
                    let k = morlet_conj(t as f64 - b as f64, a, cfg.omega0);
                    re.push(k.re as f32);
                    im.push(k.im as f32);
                }
            }
        }
        let shape = [(scales.len() * len) as i64, len as i64];
        Self {
            cfg,
            len,
            window: Tensor::hann_window_periodic(cfg.n_fft as i64, true, (Kind::Float, device)),
            cwt_re: Tensor::from_slice(&re).reshape(shape).to_device(device),
            cwt_im: Tensor::from_slice(&im).reshape(shape).to_device(device),
        }
    }

    /// `x: [B, C, L]` → |STFT| `[B, C, bins, frames]`.
    pub fn stft(&self, x: &Tensor) -> Tensor {
        let (b, c) = (x.size()[0], x.size()[1]);
        let n = self.cfg.n_fft as i64;
        // PyTorch's `center=True`, spelled out: reflect-pad by n_fft/2, then frame.
        let padded = x
            .reshape([b * c, 1, self.len as i64])
            .reflection_pad1d([n / 2, n / 2])
            .squeeze_dim(1);
        let spec = padded.stft(
            n,
            self.cfg.hop as i64,
            n,
            Some(&self.window),
            false,
            true,
            true,
            false,
        );
        let mag = spec.abs();
        let (f, t) = (mag.size()[1], mag.size()[2]);
        mag.reshape([b, c, f, t])
    }

    /// `x: [B, C, L]` → |CWT| `[B, C, scales, L]`.
    pub fn cwt(&self, x: &Tensor) -> Tensor {
        let (b, c) = (x.size()[0], x.size()[1]);
        let l = self.len as i64;
        let flat = x.reshape([b * c, l]);
        let re = flat.matmul(&self.cwt_re.tr());
        let im = flat.matmul(&self.cwt_im.tr());
        // ε keeps the gradient of the magnitude finite where both parts vanish.
        (re.square() + im.square() + 1e-12)
            .sqrt()
            .reshape([b, c, self.cfg.scales as i64, l])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signal(len: usize) -> Vec<f32> {
        (0..len)
            .map(|t| {
                let t = t as f32 / 30.0;
                (2.0 * std::f32::consts::PI * 2.0 * t).sin() + 0.3 * (t * 17.0).cos() + 0.1 * t
            })
            .collect()
    }

    #[test]
    fn stft_of_a_sinusoid_peaks_at_its_bin() {
        let cfg = ViewConfig::default();
        // 7.5 Hz at 30 Hz with n_fft 16 is bin 4 exactly.
        let x: Vec<f32> = (0..60)
            .map(|t| (2.0 * std::f32::consts::PI * 7.5 * t as f32 / 30.0).sin())
            .collect();
        let (bins, frames) = cfg.stft_shape(60);
        let m = stft_magnitude(&x, &cfg);
        let mid = frames / 2;
        let peak = (0..bins)
            .max_by(|&a, &b| m[a * frames + mid].total_cmp(&m[b * frames + mid]))
            .unwrap_or(0);
        assert_eq!(peak, 4);
        // Hann-windowed unit sinusoid on a bin: |X| = n_fft/4.
        assert!(
            (m[4 * frames + mid] - 4.0).abs() < 1e-4,
            "{}",
            m[4 * frames + mid]
        );
    }

    #[test]
    fn tensor_views_agree_with_rustfft() {
        let cfg = ViewConfig::default();
        for len in [30, 60, 90] {
            let x = signal(len);
            let views = TensorViews::new(cfg, len, Device::Cpu);
            let t = Tensor::from_slice(&x).reshape([1, 1, len as i64]);
            let stft = crate::nn::tensor::to_f32(&views.stft(&t)).unwrap_or_default();
            let cwt = crate::nn::tensor::to_f32(&views.cwt(&t)).unwrap_or_default();
            let (rs, rc) = (stft_magnitude(&x, &cfg), cwt_magnitude(&x, &cfg));
            assert_eq!(stft.len(), rs.len());
            assert_eq!(cwt.len(), rc.len());
            for (a, b) in stft.iter().zip(&rs) {
                assert!((a - b).abs() < 1e-4, "stft {a} vs {b} (L={len})");
            }
            for (a, b) in cwt.iter().zip(&rc) {
                assert!((a - b).abs() < 1e-4, "cwt {a} vs {b} (L={len})");
            }
        }
    }

    #[test]
    fn cwt_of_a_sinusoid_peaks_at_the_matching_scale() {
        let cfg = ViewConfig::default();
        // 3 Hz at 30 Hz: Morlet's Fourier period is 4π a/(ω₀+√(2+ω₀²)) ≈ 1.033 a samples,
        // so the best scale is ≈ 10/1.033 ≈ 9.7 samples.
        let x: Vec<f32> = (0..60)
            .map(|t| (2.0 * std::f32::consts::PI * 3.0 * t as f32 / 30.0).sin())
            .collect();
        let m = cwt_magnitude(&x, &cfg);
        let scales = cfg.cwt_scales(60);
        let best = (0..scales.len())
            .max_by(|&a, &b| m[a * 60 + 30].total_cmp(&m[b * 60 + 30]))
            .unwrap_or(0);
        assert!((scales[best] - 9.7).abs() < 2.0, "{}", scales[best]);
    }
}
