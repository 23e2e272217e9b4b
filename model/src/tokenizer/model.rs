//! The Spectral VQ-VAE (paper Section 3.1, Appendix B.1): up to three view encoders
//! fused into one latent per chunk, a shared codebook, one decoder back to the signal.
//!
//! ```text
//! x [B,9,L] ─┬─ time:  Conv1d 5 → Conv1d 4/2 → Conv1d 4/2 → Linear ─┐
//!            ├─ |STFT| → log1p → Conv2d 3/2 → Conv2d 3/2 → Conv2d 3/2 → Linear ─┤ concat
//!            └─ |CWT|  → log1p → Conv2d 3/2 → Conv2d 3/2 → Conv2d 3/2 → Linear ─┤ + group mask [B,3]
//!                                                                  Linear → r [B,d]
//! r → nearest code e_z (K × d, straight-through) → Linear → ConvT 4/2 → ConvT 4/2 → Conv1d 5 → x̂ [B,9,L]
//! ```
//! Losses, masked to the channels a sensor has:
//! `ℓ1(x, x̂) + λ_stft·ℓ1(|STFT x|, |STFT x̂|) + λ_cwt·ℓ1(|CWT x|, |CWT x̂|) + ‖sg[r] − q‖² + β‖r − sg[q]‖²`,
//! the squared terms as means over the latent's elements (so β and the λs do not scale
//! with d).

use super::config::TokenizerConfig;
use super::data::CHANNELS;
use super::views::TensorViews;
use narrated_dataset::rng::SplitMix64;
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

const C: i64 = CHANNELS as i64;

fn half_floor(n: i64) -> i64 {
    n / 2
}

fn half_ceil(n: i64) -> i64 {
    (n + 1) / 2
}

struct Conv1dEncoder {
    c1: nn::Conv1D,
    c2: nn::Conv1D,
    c3: nn::Conv1D,
    out: nn::Linear,
}

impl Conv1dEncoder {
    fn new(p: &nn::Path, len: i64, width: i64, embed: i64) -> Self {
        let pad = |padding, stride| nn::ConvConfig {
            padding,
            stride,
            ..Default::default()
        };
        let l = half_floor(half_floor(len));
        Self {
            c1: nn::conv1d(p / "c1", C, width, 5, pad(2, 1)),
            c2: nn::conv1d(p / "c2", width, 2 * width, 4, pad(1, 2)),
            c3: nn::conv1d(p / "c3", 2 * width, 2 * width, 4, pad(1, 2)),
            out: nn::linear(p / "out", 2 * width * l, embed, nn::LinearConfig::default()),
        }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        let h = self.c1.forward(x).gelu("none");
        let h = self.c2.forward(&h).gelu("none");
        let h = self.c3.forward(&h).gelu("none");
        self.out.forward(&h.flatten(1, -1))
    }
}

struct Conv2dEncoder {
    c1: nn::Conv2D,
    c2: nn::Conv2D,
    c3: nn::Conv2D,
    out: nn::Linear,
}

impl Conv2dEncoder {
    fn new(p: &nn::Path, (f, t): (i64, i64), width: i64, embed: i64) -> Self {
        let cfg = |stride| nn::ConvConfig {
            padding: 1,
            stride,
            ..Default::default()
        };
        let third = |n| half_ceil(half_ceil(half_ceil(n)));
        let (f2, t2) = (third(f), third(t));
        Self {
            c1: nn::conv2d(p / "c1", C, width, 3, cfg(2)),
            c2: nn::conv2d(p / "c2", width, 2 * width, 3, cfg(2)),
            c3: nn::conv2d(p / "c3", 2 * width, 2 * width, 3, cfg(2)),
            out: nn::linear(
                p / "out",
                2 * width * f2 * t2,
                embed,
                nn::LinearConfig::default(),
            ),
        }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        let h = self.c1.forward(x).gelu("none");
        let h = self.c2.forward(&h).gelu("none");
        let h = self.c3.forward(&h).gelu("none");
        self.out.forward(&h.flatten(1, -1))
    }
}

struct Decoder {
    l4: i64,
    width: i64,
    input: nn::Linear,
    up1: nn::ConvTranspose1D,
    up2: nn::ConvTranspose1D,
    out: nn::Conv1D,
}

impl Decoder {
    fn new(p: &nn::Path, len: i64, width: i64, latent: i64) -> Self {
        let l4 = (len + 3) / 4;
        let up = nn::ConvTransposeConfig {
            stride: 2,
            padding: 1,
            ..Default::default()
        };
        Self {
            l4,
            width,
            input: nn::linear(
                p / "input",
                latent,
                2 * width * l4,
                nn::LinearConfig::default(),
            ),
            up1: nn::conv_transpose1d(p / "up1", 2 * width, 2 * width, 4, up),
            up2: nn::conv_transpose1d(p / "up2", 2 * width, width, 4, up),
            out: nn::conv1d(
                p / "out",
                width,
                C,
                5,
                nn::ConvConfig {
                    padding: 2,
                    ..Default::default()
                },
            ),
        }
    }

    fn forward(&self, q: &Tensor, len: i64) -> Tensor {
        let b = q.size()[0];
        let h = self
            .input
            .forward(q)
            .gelu("none")
            .reshape([b, 2 * self.width, self.l4]);
        let h = self.up1.forward(&h).gelu("none");
        let h = self.up2.forward(&h).gelu("none");
        self.out.forward(&h).narrow(2, 0, len)
    }
}

/// Loss terms of one batch (scalar tensors; `total` carries the gradient).
pub struct Losses {
    /// The weighted sum trained on.
    pub total: Tensor,
    /// ℓ1 of the time signal (normalized units).
    pub time: Tensor,
    /// ℓ1 of |STFT| (computed for every variant; weighted 0 where not trained on).
    pub stft: Tensor,
    /// ℓ1 of |CWT|.
    pub cwt: Tensor,
    /// Codebook term.
    pub codebook: Tensor,
    /// Commitment term (β applied).
    pub commit: Tensor,
}

/// What one forward pass produced.
pub struct Pass {
    /// Loss terms.
    pub losses: Losses,
    /// Code per chunk `[B]`.
    pub codes: Tensor,
    /// Encoder latents `[B,d]`, detached (for code restarts).
    pub latents: Tensor,
}

/// The tokenizer network. Its variables live in the `VarStore` it was built on.
pub struct SpectralVqVae {
    config: TokenizerConfig,
    len: i64,
    views: TensorViews,
    time: Option<Conv1dEncoder>,
    stft: Option<Conv2dEncoder>,
    cwt: Option<Conv2dEncoder>,
    fuse: nn::Linear,
    codebook: Tensor,
    decoder: Decoder,
}

/// Per-channel mask `[B, C]` from per-chunk group flags `[B, 3]`.
pub fn channel_mask(groups: &Tensor) -> Tensor {
    groups.repeat_interleave_self_int(3, 1, None)
}

fn l2_normalize(t: &Tensor) -> Tensor {
    t / t
        .square()
        .sum_dim_intlist(-1, true, Kind::Float)
        .sqrt()
        .clamp_min(1e-6)
}

fn masked_l1(a: &Tensor, b: &Tensor, mask: &Tensor) -> Tensor {
    // mask: [B, C] broadcast over the trailing dims of a and b.
    let mut m = mask.shallow_clone();
    while m.dim() < a.dim() {
        m = m.unsqueeze(-1);
    }
    let per_channel: i64 = a.size()[2..].iter().product();
    ((a - b).abs() * &m).sum(Kind::Float) / (m.sum(Kind::Float) * per_channel as f64).clamp_min(1.0)
}

impl SpectralVqVae {
    /// Builds the network for chunks of `len` samples under `root`.
    #[must_use]
    pub fn new(root: &nn::Path, config: &TokenizerConfig, len: usize, device: Device) -> Self {
        let [use_time, use_stft, use_cwt] = config.variant.views();
        let (w, e, d) = (
            config.width as i64,
            config.embed as i64,
            config.latent as i64,
        );
        let l = len as i64;
        let (bins, frames) = config.views.stft_shape(len);
        let stft_shape = (bins as i64, frames as i64);
        let cwt_shape = (config.views.scales as i64, l);
        let n_views = [use_time, use_stft, use_cwt].iter().filter(|v| **v).count() as i64;
        Self {
            config: config.clone(),
            len: l,
            views: TensorViews::new(config.views, len, device),
            time: use_time.then(|| Conv1dEncoder::new(&(root / "time"), l, w, e)),
            stft: use_stft.then(|| Conv2dEncoder::new(&(root / "stft"), stft_shape, w, e)),
            cwt: use_cwt.then(|| Conv2dEncoder::new(&(root / "cwt"), cwt_shape, w, e)),
            fuse: nn::linear(
                root / "fuse",
                n_views * e + 3,
                d,
                nn::LinearConfig::default(),
            ),
            codebook: root.var(
                "codebook",
                &[config.codebook as i64, d],
                nn::Init::Uniform {
                    lo: -1.0 / config.codebook as f64,
                    up: 1.0 / config.codebook as f64,
                },
            ),
            decoder: Decoder::new(&(root / "decoder"), l, w, d),
        }
    }

    /// Its configuration.
    #[must_use]
    pub fn config(&self) -> &TokenizerConfig {
        &self.config
    }

    /// Chunk length, samples.
    #[must_use]
    pub fn chunk_len(&self) -> usize {
        self.len as usize
    }

    /// The spectral views it is trained with.
    #[must_use]
    pub fn views(&self) -> &TensorViews {
        &self.views
    }

    /// Encoder latents `r [B, d]` of normalized chunks `x [B, C, L]`.
    pub fn encode(&self, x: &Tensor, groups: &Tensor) -> Tensor {
        let mut parts = Vec::with_capacity(4);
        if let Some(enc) = &self.time {
            parts.push(enc.forward(x));
        }
        if let Some(enc) = &self.stft {
            parts.push(enc.forward(&self.views.stft(x).log1p()));
        }
        if let Some(enc) = &self.cwt {
            parts.push(enc.forward(&self.views.cwt(x).log1p()));
        }
        parts.push(groups.to_kind(Kind::Float));
        l2_normalize(&self.fuse.forward(&Tensor::cat(&parts, 1)))
    }

    /// The codebook with unit-norm rows (what latents are matched against).
    fn codes(&self) -> Tensor {
        l2_normalize(&self.codebook)
    }

    /// Nearest code per latent `[B]`: the unit-norm code of largest cosine, which for
    /// unit-norm latents is the nearest in Euclidean distance. Matching must use the
    /// same normalized rows the decoder receives: the raw rows' norms drift (weight
    /// decay shrinks them, nothing restores them), and distances to raw rows would
    /// send a latent to a code other than the one nearest to what gets decoded.
    pub fn nearest(&self, r: &Tensor) -> Tensor {
        r.matmul(&self.codes().tr()).argmax(1, false)
    }

    /// The signal `x̂ [B, C, L]` decoded from code indices.
    pub fn decode_codes(&self, codes: &Tensor) -> Tensor {
        self.decoder
            .forward(&self.codes().index_select(0, codes), self.len)
    }

    /// One training (or validation) pass over a batch.
    #[must_use]
    pub fn pass(&self, x: &Tensor, groups: &Tensor) -> Pass {
        let mask = channel_mask(groups).to_kind(Kind::Float);
        let r = self.encode(x, groups);
        let codes = self.nearest(&r.detach());
        let q = self.codes().index_select(0, &codes);
        let codebook = (r.detach() - &q).square().mean(Kind::Float);
        let commit = (&r - q.detach()).square().mean(Kind::Float) * self.config.beta;
        // Straight-through: the decoder's gradient reaches the encoder as if q were r.
        let q_st = &r + (&q - &r).detach();
        let x_hat = self.decoder.forward(&q_st, self.len);
        let time = masked_l1(x, &x_hat, &mask);
        let (w_stft, w_cwt) = self.config.spectral_weights();
        // A spectral term the variant does not train on is still reported, without a graph.
        let spectral = |view: &dyn Fn(&Tensor) -> Tensor, trained: bool| {
            let target = tch::no_grad(|| view(x));
            if trained {
                masked_l1(&target, &view(&x_hat), &mask)
            } else {
                tch::no_grad(|| masked_l1(&target, &view(&x_hat), &mask))
            }
        };
        let stft = spectral(&|t| self.views.stft(t), w_stft > 0.0);
        let cwt = spectral(&|t| self.views.cwt(t), w_cwt > 0.0);
        let total = &time + &stft * w_stft + &cwt * w_cwt + &codebook + &commit;
        Pass {
            losses: Losses {
                total,
                time,
                stft,
                cwt,
                codebook,
                commit,
            },
            codes,
            latents: r.detach(),
        }
    }

    /// Codebook initialisation by k-means (k-means++ seeding, then Lloyd) on latents of
    /// training chunks: every code starts where data is, so none starts dead.
    pub fn init_codebook(&mut self, latents: &Tensor, iters: usize, seed: u64) {
        let k = self.config.codebook as i64;
        let n = latents.size()[0];
        let mut rng = SplitMix64::new(seed ^ 0x6b6d_6561_6e73);
        tch::no_grad(|| {
            let mut centers = Vec::with_capacity(k as usize);
            centers.push(latents.get(rng.below(n as usize) as i64));
            let mut best = (latents - &centers[0])
                .square()
                .sum_dim_intlist(1, false, Kind::Float);
            for _ in 1..k {
                // D² sampling with our own generator (deterministic across libtorch builds).
                let w = crate::nn::tensor::to_f32(&best).unwrap_or_default();
                let total: f64 = w.iter().map(|v| f64::from(*v)).sum();
                let mut u = rng.unit() * total;
                let mut pick = w.len().saturating_sub(1);
                for (i, v) in w.iter().enumerate() {
                    u -= f64::from(*v);
                    if u <= 0.0 {
                        pick = i;
                        break;
                    }
                }
                let c = latents.get(pick as i64);
                best = best.minimum(&(latents - &c).square().sum_dim_intlist(
                    1,
                    false,
                    Kind::Float,
                ));
                centers.push(c);
            }
            let mut cb = Tensor::stack(&centers, 0);
            for _ in 0..iters {
                let d = latents.square().sum_dim_intlist(1, true, Kind::Float)
                    - latents.matmul(&cb.tr()) * 2.0
                    + cb.square()
                        .sum_dim_intlist(1, false, Kind::Float)
                        .unsqueeze(0);
                let assign = d.argmin(1, false);
                let one_hot = assign.one_hot(k).to_kind(Kind::Float); // [N, K]
                let counts = one_hot.sum_dim_intlist(0, false, Kind::Float); // [K]
                let sums = one_hot.tr().matmul(latents); // [K, d]
                let fresh = &sums / counts.clamp_min(1.0).unsqueeze(1);
                let keep = counts.eq(0.0).unsqueeze(1);
                cb = fresh.where_self(&keep.logical_not(), &cb);
            }
            self.codebook.copy_(&cb);
        });
    }

    /// Dead-code restart: every code no chunk chose this epoch is moved onto a random
    /// recent latent (plus a little noise), so the codebook keeps all K entries in use.
    /// Returns how many were restarted.
    pub fn restart_dead(&mut self, usage: &[u64], pool: &Tensor, rng: &mut SplitMix64) -> usize {
        let m = pool.size()[0];
        if m == 0 {
            return 0;
        }
        let dead: Vec<usize> = usage
            .iter()
            .enumerate()
            .filter(|(_, u)| **u == 0)
            .map(|(i, _)| i)
            .collect();
        tch::no_grad(|| {
            let scale = pool.std(false).double_value(&[]) * 0.01;
            for &i in &dead {
                let j = rng.below(m as usize) as i64;
                let noise = Tensor::randn_like(&pool.get(j)) * scale;
                self.codebook.get(i as i64).copy_(&(pool.get(j) + noise));
            }
        });
        dead.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tokenizer::config::Variant;

    #[test]
    fn latents_match_the_code_nearest_to_what_is_decoded() {
        let vs = nn::VarStore::new(Device::Cpu);
        let config = TokenizerConfig {
            variant: Variant::Raw,
            codebook: 3,
            latent: 4,
            ..TokenizerConfig::default()
        };
        let mut model = SpectralVqVae::new(&vs.root(), &config, 60, Device::Cpu);
        // Code 0 points exactly at the latent but is short; code 1 is unit length at
        // cosine 0.8. Raw-row distances would pick code 1 (0.64 against 0.40).
        let rows = Tensor::from_slice(&[
            0.2f32, 0.0, 0.0, 0.0, //
            0.8, 0.6, 0.0, 0.0, //
            -1.0, 0.0, 0.0, 0.0,
        ])
        .reshape([3, 4]);
        tch::no_grad(|| model.codebook.copy_(&rows));
        let r = Tensor::from_slice(&[1.0f32, 0.0, 0.0, 0.0, 0.6, 0.8, 0.0, 0.0]).reshape([2, 4]);
        let got: Vec<i64> = Vec::try_from(model.nearest(&r)).unwrap();
        assert_eq!(got, vec![0, 1]);
    }
}
