//! A BERT encoder forward pass in plain Rust (f32), for sentence embeddings and
//! BERTScore. Inference only: no autograd is needed to embed text, so this path needs no
//! libtorch and runs wherever the binary runs.
//!
//! Layout follows Hugging Face `BertModel` (post-LayerNorm, GELU with erf, absolute
//! positions, token type 0 for single sentences).

use super::safetensors::{self, Tensor};
use crate::{Error, Result};
use std::path::Path;

/// The hyper-parameters read from `config.json`.
#[derive(Clone, Debug, serde::Deserialize)]
pub struct BertConfig {
    /// Width of every layer.
    pub hidden_size: usize,
    /// Number of transformer layers.
    pub num_hidden_layers: usize,
    /// Attention heads per layer.
    pub num_attention_heads: usize,
    /// Width of the feed-forward layer.
    pub intermediate_size: usize,
    /// Longest supported input, in tokens.
    pub max_position_embeddings: usize,
    /// LayerNorm epsilon.
    #[serde(default = "default_eps")]
    pub layer_norm_eps: f32,
    /// Activation; only `gelu` (erf) is supported.
    #[serde(default = "default_act")]
    pub hidden_act: String,
}

fn default_eps() -> f32 {
    1e-12
}

fn default_act() -> String {
    "gelu".into()
}

struct Linear {
    weight: Vec<f32>, // [out, in]
    bias: Vec<f32>,
    n_in: usize,
}

impl Linear {
    /// `x [n, in] → [n, out]`: each output is a dot product with a weight row.
    fn forward(&self, x: &[f32]) -> Vec<f32> {
        let n_out = self.bias.len();
        let rows = x.len() / self.n_in;
        let mut out = vec![0.0; rows * n_out];
        for (r, xr) in x.chunks_exact(self.n_in).enumerate() {
            let o = &mut out[r * n_out..(r + 1) * n_out];
            for (j, w) in self.weight.chunks_exact(self.n_in).enumerate() {
                o[j] = dot(xr, w) + self.bias[j];
            }
        }
        out
    }
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    acc.iter().sum::<f32>() + tail
}

struct LayerNorm {
    gamma: Vec<f32>,
    beta: Vec<f32>,
    eps: f32,
}

impl LayerNorm {
    fn forward(&self, x: &mut [f32]) {
        let d = self.gamma.len();
        for row in x.chunks_exact_mut(d) {
            let mean = row.iter().sum::<f32>() / d as f32;
            let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / d as f32;
            let inv = 1.0 / (var + self.eps).sqrt();
            for (i, v) in row.iter_mut().enumerate() {
                *v = (*v - mean) * inv * self.gamma[i] + self.beta[i];
            }
        }
    }
}

struct Layer {
    query: Linear,
    key: Linear,
    value: Linear,
    attn_out: Linear,
    attn_ln: LayerNorm,
    intermediate: Linear,
    output: Linear,
    out_ln: LayerNorm,
}

/// A loaded BERT encoder.
pub struct Bert {
    config: BertConfig,
    word: Tensor,
    position: Tensor,
    token_type: Tensor,
    emb_ln: LayerNorm,
    layers: Vec<Layer>,
}

impl Bert {
    /// Loads `config.json` and `model.safetensors` from a model directory.
    #[allow(clippy::too_many_lines)] // one tensor lookup per weight, in model order
    pub fn load(dir: &Path) -> Result<Self> {
        let config_path = dir.join("config.json");
        let config: BertConfig = serde_json::from_str(&fs_err::read_to_string(&config_path)?)
            .map_err(|e| Error::Model {
                path: config_path.clone(),
                message: e.to_string(),
            })?;
        if config.hidden_act != "gelu"
            || !config
                .hidden_size
                .is_multiple_of(config.num_attention_heads)
        {
            return Err(Error::Model {
                path: config_path,
                message: format!(
                    "unsupported configuration (activation `{}`, hidden {} / heads {})",
                    config.hidden_act, config.hidden_size, config.num_attention_heads
                ),
            });
        }
        let weights_path = dir.join("model.safetensors");
        let mut w = safetensors::load(&weights_path)?;
        let mut take = |name: &str, shape: &[usize]| -> Result<Tensor> {
            // Checkpoints saved from BertForX prefix every name with `bert.`.
            let t = w
                .remove(name)
                .or_else(|| w.remove(&format!("bert.{name}")))
                .ok_or_else(|| Error::Model {
                    path: weights_path.clone(),
                    message: format!("missing tensor `{name}`"),
                })?;
            if t.shape != shape {
                return Err(Error::Model {
                    path: weights_path.clone(),
                    message: format!(
                        "tensor `{name}` has shape {:?}, expected {shape:?}",
                        t.shape
                    ),
                });
            }
            Ok(t)
        };
        let (h, i) = (config.hidden_size, config.intermediate_size);
        let eps = config.layer_norm_eps;
        let mut linear = |name: &str, n_out: usize, n_in: usize| -> Result<Linear> {
            Ok(Linear {
                weight: take(&format!("{name}.weight"), &[n_out, n_in])?.data,
                bias: take(&format!("{name}.bias"), &[n_out])?.data,
                n_in,
            })
        };
        let mut layers = Vec::with_capacity(config.num_hidden_layers);
        for l in 0..config.num_hidden_layers {
            let p = format!("encoder.layer.{l}");
            layers.push(Layer {
                query: linear(&format!("{p}.attention.self.query"), h, h)?,
                key: linear(&format!("{p}.attention.self.key"), h, h)?,
                value: linear(&format!("{p}.attention.self.value"), h, h)?,
                attn_out: linear(&format!("{p}.attention.output.dense"), h, h)?,
                attn_ln: LayerNorm {
                    gamma: Vec::new(),
                    beta: Vec::new(),
                    eps,
                },
                intermediate: linear(&format!("{p}.intermediate.dense"), i, h)?,
                output: linear(&format!("{p}.output.dense"), h, i)?,
                out_ln: LayerNorm {
                    gamma: Vec::new(),
                    beta: Vec::new(),
                    eps,
                },
            });
        }
        let mut ln = |name: &str| -> Result<LayerNorm> {
            Ok(LayerNorm {
                gamma: take(&format!("{name}.weight"), &[h])?.data,
                beta: take(&format!("{name}.bias"), &[h])?.data,
                eps,
            })
        };
        for (l, layer) in layers.iter_mut().enumerate() {
            layer.attn_ln = ln(&format!("encoder.layer.{l}.attention.output.LayerNorm"))?;
            layer.out_ln = ln(&format!("encoder.layer.{l}.output.LayerNorm"))?;
        }
        let emb_ln = ln("embeddings.LayerNorm")?;
        let word = w
            .remove("embeddings.word_embeddings.weight")
            .or_else(|| w.remove("bert.embeddings.word_embeddings.weight"));
        let position = w
            .remove("embeddings.position_embeddings.weight")
            .or_else(|| w.remove("bert.embeddings.position_embeddings.weight"));
        let token_type = w
            .remove("embeddings.token_type_embeddings.weight")
            .or_else(|| w.remove("bert.embeddings.token_type_embeddings.weight"));
        let (Some(word), Some(position), Some(token_type)) = (word, position, token_type) else {
            return Err(Error::Model {
                path: weights_path,
                message: "missing embedding tensors".into(),
            });
        };
        Ok(Self {
            config,
            word,
            position,
            token_type,
            emb_ln,
            layers,
        })
    }

    /// The model's configuration.
    #[must_use]
    pub fn config(&self) -> &BertConfig {
        &self.config
    }

    /// Hidden states of every layer for one sequence: entry 0 is the embedding output,
    /// entry `l` the output of layer `l` (Hugging Face `output_hidden_states`); each is
    /// `[tokens × hidden]`, row-major.
    pub fn hidden_states(&self, ids: &[u32]) -> Result<Vec<Vec<f32>>> {
        let h = self.config.hidden_size;
        let n = ids.len();
        if n == 0 || n > self.config.max_position_embeddings {
            return Err(Error::Invalid(format!(
                "{n} tokens: must be 1..={}",
                self.config.max_position_embeddings
            )));
        }
        let vocab = self.word.shape[0];
        let mut x = vec![0.0f32; n * h];
        for (t, &id) in ids.iter().enumerate() {
            let id = id as usize;
            if id >= vocab {
                return Err(Error::Invalid(format!(
                    "token id {id} outside the vocabulary of {vocab}"
                )));
            }
            for k in 0..h {
                x[t * h + k] = self.word.data[id * h + k]
                    + self.position.data[t * h + k]
                    + self.token_type.data[k];
            }
        }
        self.emb_ln.forward(&mut x);
        let mut states = vec![x.clone()];
        for layer in &self.layers {
            x = self.layer_forward(layer, &x, n);
            states.push(x.clone());
        }
        Ok(states)
    }

    fn layer_forward(&self, layer: &Layer, x: &[f32], n: usize) -> Vec<f32> {
        let h = self.config.hidden_size;
        let heads = self.config.num_attention_heads;
        let d = h / heads;
        let (q, k, v) = (
            layer.query.forward(x),
            layer.key.forward(x),
            layer.value.forward(x),
        );
        let scale = 1.0 / (d as f32).sqrt();
        let mut ctx = vec![0.0f32; n * h];
        let mut scores = vec![0.0f32; n];
        for head in 0..heads {
            let off = head * d;
            for i in 0..n {
                let qi = &q[i * h + off..i * h + off + d];
                for j in 0..n {
                    scores[j] = dot(qi, &k[j * h + off..j * h + off + d]) * scale;
                }
                let max = scores.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                let mut sum = 0.0;
                for s in &mut scores {
                    *s = (*s - max).exp();
                    sum += *s;
                }
                let out = &mut ctx[i * h + off..i * h + off + d];
                for (j, s) in scores.iter().enumerate() {
                    let p = s / sum;
                    for (o, vv) in out.iter_mut().zip(&v[j * h + off..j * h + off + d]) {
                        *o += p * vv;
                    }
                }
            }
        }
        let mut a = layer.attn_out.forward(&ctx);
        for (ai, xi) in a.iter_mut().zip(x) {
            *ai += xi;
        }
        layer.attn_ln.forward(&mut a);
        let mut inter = layer.intermediate.forward(&a);
        for v in &mut inter {
            *v = 0.5 * *v * (1.0 + libm::erff(*v / std::f32::consts::SQRT_2));
        }
        let mut out = layer.output.forward(&inter);
        for (oi, ai) in out.iter_mut().zip(&a) {
            *oi += ai;
        }
        layer.out_ln.forward(&mut out);
        out
    }
}
