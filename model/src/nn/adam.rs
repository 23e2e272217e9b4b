//! Adam, exactly as `torch.optim.Adam` computes it, with state that checkpoints hold.
//!
//! `tch`'s optimizer wraps libtorch's, whose moment buffers cannot be read back, so a
//! resumed run would restart Adam from zero. This one keeps the moments as named tensors:
//!
//! ```text
//! g ← ∇θ + λ·θ                (L2 weight decay, PyTorch's `weight_decay`)
//! m ← β₁m + (1−β₁)g,  v ← β₂v + (1−β₂)g²
//! θ ← θ − lr/(1−β₁ᵗ) · m / (√v/√(1−β₂ᵗ) + ε)
//! ```

use crate::Result;
use std::collections::BTreeMap;
use tch::{Tensor, nn::VarStore};

/// Adam hyper-parameters (PyTorch's defaults but for the learning rate).
#[derive(Clone, Copy, Debug)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay.
    pub beta1: f64,
    /// Second-moment decay.
    pub beta2: f64,
    /// Added to the denominator.
    pub eps: f64,
    /// L2 penalty folded into the gradient.
    pub weight_decay: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        }
    }
}

/// The optimizer: trainable variables by name, their moments, the step count.
pub struct Adam {
    /// Hyper-parameters.
    pub config: AdamConfig,
    params: Vec<(String, Tensor)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    step: u64,
}

impl Adam {
    /// Optimizes every trainable variable of `vs`, in name order (deterministic).
    #[must_use]
    pub fn new(vs: &VarStore, config: AdamConfig) -> Self {
        let mut params: Vec<(String, Tensor)> = vs
            .variables()
            .into_iter()
            .filter(|(_, t)| t.requires_grad())
            .collect();
        params.sort_by(|a, b| a.0.cmp(&b.0));
        let m = params.iter().map(|(_, p)| p.zeros_like()).collect();
        let v = params.iter().map(|(_, p)| p.zeros_like()).collect();
        Self {
            config,
            params,
            m,
            v,
            step: 0,
        }
    }

    /// Steps taken.
    #[must_use]
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// Clears every gradient.
    pub fn zero_grad(&mut self) {
        for (_, p) in &mut self.params {
            p.zero_grad();
        }
    }

    /// One update from the gradients in place (variables without a gradient are skipped).
    pub fn step(&mut self) {
        let c = self.config;
        self.step += 1;
        let t = self.step as i32;
        let bc1 = 1.0 - c.beta1.powi(t);
        let bc2 = 1.0 - c.beta2.powi(t);
        tch::no_grad(|| {
            for (((_, p), m), v) in self.params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let g = if c.weight_decay > 0.0 {
                    g + &*p * c.weight_decay
                } else {
                    g
                };
                let _ = m.g_mul_scalar_(c.beta1).g_add_(&(&g * (1.0 - c.beta1)));
                let _ = v
                    .g_mul_scalar_(c.beta2)
                    .g_add_(&(&g * &g * (1.0 - c.beta2)));
                let denom = v.sqrt() / bc2.sqrt() + c.eps;
                let update = &*m / denom * (c.lr / bc1);
                let _ = p.g_sub_(&update);
            }
        });
    }

    /// The moments as named tensors (`m.<var>`, `v.<var>`) for a checkpoint.
    #[must_use]
    pub fn state(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::with_capacity(self.params.len() * 2);
        for (((name, _), m), v) in self.params.iter().zip(&self.m).zip(&self.v) {
            out.push((format!("m.{name}"), m.shallow_clone()));
            out.push((format!("v.{name}"), v.shallow_clone()));
        }
        out
    }

    /// Restores the moments and the step count saved by [`Adam::state`].
    pub fn load_state(&mut self, tensors: &[(String, Tensor)], step: u64) -> Result<()> {
        let by_name: BTreeMap<&str, &Tensor> =
            tensors.iter().map(|(n, t)| (n.as_str(), t)).collect();
        for (((name, p), m), v) in self.params.iter().zip(&mut self.m).zip(&mut self.v) {
            for (prefix, dst) in [("m", &mut *m), ("v", &mut *v)] {
                let key = format!("{prefix}.{name}");
                let src = by_name.get(key.as_str()).ok_or_else(|| {
                    crate::Error::Invalid(format!("optimizer state lacks `{key}`"))
                })?;
                if src.size() != p.size() {
                    return Err(crate::Error::Invalid(format!(
                        "optimizer state `{key}` has shape {:?}, the variable {:?}",
                        src.size(),
                        p.size()
                    )));
                }
                tch::no_grad(|| dst.copy_(src));
            }
        }
        self.step = step;
        Ok(())
    }
}
