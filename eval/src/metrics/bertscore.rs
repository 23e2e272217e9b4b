//! BERTScore (Zhang et al., 2020) as the `bert_score` package computes it: greedy
//! cosine matching of contextual token embeddings from one encoder layer.
//!
//! - Tokens: `[CLS] … [SEP]` as the tokenizer adds them. `[CLS]`/`[SEP]` take part as match
//!   targets but weigh 0 (`bert_score` with `idf=False` gives every other token weight 1).
//! - Optional idf weights: `idf(w) = ln((M + 1) / (df(w) + 1))` over the M references,
//!   special tokens 0 — `bert_score`'s `get_idf_dict`.
//! - `P = Σ_hyp w · max_ref cos / Σ w`, R likewise over reference tokens, `F = 2PR/(P+R)`
//!   (0 when undefined).
//! - Several references: P, R and F are each the maximum over the references.
//! - Optional baseline rescaling: `(s − b) / (1 − b)` per P/R/F.
//!
//! The paper used `roberta-large` (layer 17) with `rescale_with_baseline=True`; we ship
//! all-MiniLM-L6-v2, so every reported score names its model, layer and baseline
//! ([`BertScoreConfig`]).

use crate::Result;
use crate::text::{TextEncoder, TokenEmbeddings};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Precision, recall and F1 of one candidate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Prf {
    /// Precision.
    pub p: f64,
    /// Recall.
    pub r: f64,
    /// F1.
    pub f: f64,
}

/// What produced a score; reported with every BERTScore.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BertScoreConfig {
    /// Model directory or name.
    pub model: String,
    /// Layer whose token vectors are compared.
    pub layer: usize,
    /// Whether idf weighting was used.
    pub idf: bool,
    /// Baseline (P, R, F) used for rescaling, if any.
    pub baseline: Option<[f64; 3]>,
}

/// Scores candidates against their references with one encoder.
pub struct BertScorer<'a> {
    encoder: &'a TextEncoder,
    config: BertScoreConfig,
    idf: Option<(HashMap<u32, f64>, f64)>,
    cache: HashMap<String, TokenEmbeddings>,
}

impl<'a> BertScorer<'a> {
    /// A scorer; `idf_references` (all references of the corpus) turns on idf weighting.
    pub fn new(
        encoder: &'a TextEncoder,
        layer: usize,
        idf_references: Option<&[String]>,
        baseline: Option<[f64; 3]>,
    ) -> Result<Self> {
        if layer == 0 || layer > encoder.num_layers() {
            return Err(crate::Error::Invalid(format!(
                "layer must be 1..={}",
                encoder.num_layers()
            )));
        }
        let idf = idf_references
            .map(|refs| -> Result<_> {
                let mut df: HashMap<u32, usize> = HashMap::new();
                for r in refs {
                    let mut ids = encoder.tokenizer().encode(r.trim(), 512)?;
                    ids.sort_unstable();
                    ids.dedup();
                    for id in ids {
                        *df.entry(id).or_default() += 1;
                    }
                }
                let m = refs.len() as f64;
                let table = df
                    .into_iter()
                    .map(|(id, c)| (id, ((m + 1.0) / (c as f64 + 1.0)).ln()))
                    .collect();
                Ok((table, (m + 1.0).ln()))
            })
            .transpose()?;
        let config = BertScoreConfig {
            model: encoder.dir().display().to_string(),
            layer,
            idf: idf.is_some(),
            baseline,
        };
        Ok(Self {
            encoder,
            config,
            idf,
            cache: HashMap::new(),
        })
    }

    /// The configuration to report.
    #[must_use]
    pub fn config(&self) -> &BertScoreConfig {
        &self.config
    }

    fn embed(&mut self, text: &str) -> Result<TokenEmbeddings> {
        if let Some(e) = self.cache.get(text) {
            return Ok(e.clone());
        }
        let mut e = self.encoder.token_embeddings(text, self.config.layer)?;
        for row in e.vectors.chunks_exact_mut(e.dim) {
            let norm = row.iter().map(|v| v * v).sum::<f32>().sqrt();
            if norm > 0.0 {
                for v in row.iter_mut() {
                    *v /= norm;
                }
            }
        }
        self.cache.insert(text.to_owned(), e.clone());
        Ok(e)
    }

    fn weight(&self, id: u32) -> f64 {
        let tok = self.encoder.tokenizer();
        if id == tok.cls_id() || id == tok.sep_id() {
            return 0.0;
        }
        match &self.idf {
            // Tokens never seen in the references get ln(M + 1), as if df = 0.
            Some((table, unseen)) => table.get(&id).copied().unwrap_or(*unseen),
            None => 1.0,
        }
    }

    /// Scores one candidate against one reference.
    pub fn score_pair(&mut self, candidate: &str, reference: &str) -> Result<Prf> {
        let (c, r) = (self.embed(candidate)?, self.embed(reference)?);
        let d = c.dim;
        let sim = |i: usize, j: usize| -> f64 {
            f64::from(
                c.vectors[i * d..(i + 1) * d]
                    .iter()
                    .zip(&r.vectors[j * d..(j + 1) * d])
                    .map(|(a, b)| a * b)
                    .sum::<f32>(),
            )
        };
        let (nc, nr) = (c.ids.len(), r.ids.len());
        let greedy =
            |n_src: usize, n_dst: usize, src_ids: &[u32], s: &dyn Fn(usize, usize) -> f64| -> f64 {
                let (mut num, mut den) = (0.0, 0.0);
                for (i, &id) in src_ids.iter().enumerate().take(n_src) {
                    let w = self.weight(id);
                    let best = (0..n_dst)
                        .map(|j| s(i, j))
                        .fold(f64::NEG_INFINITY, f64::max);
                    num += w * best;
                    den += w;
                }
                if den > 0.0 { num / den } else { 0.0 }
            };
        let p = greedy(nc, nr, &c.ids, &sim);
        let r_ = greedy(nr, nc, &r.ids, &|i, j| sim(j, i));
        let f = if p + r_ > 0.0 {
            2.0 * p * r_ / (p + r_)
        } else {
            0.0
        };
        let mut prf = Prf { p, r: r_, f };
        if let Some([bp, br, bf]) = self.config.baseline {
            prf = Prf {
                p: (p - bp) / (1.0 - bp),
                r: (r_ - br) / (1.0 - br),
                f: (f - bf) / (1.0 - bf),
            };
        }
        Ok(prf)
    }

    /// Scores one candidate against several valid references: the maximum P, R and F.
    pub fn score(&mut self, candidate: &str, references: &[String]) -> Result<Prf> {
        let mut best = Prf {
            p: f64::NEG_INFINITY,
            r: f64::NEG_INFINITY,
            f: f64::NEG_INFINITY,
        };
        if references.is_empty() {
            return Err(crate::Error::Invalid(format!(
                "candidate {candidate:?} has no reference"
            )));
        }
        for r in references {
            let s = self.score_pair(candidate, r)?;
            best = Prf {
                p: best.p.max(s.p),
                r: best.r.max(s.r),
                f: best.f.max(s.f),
            };
        }
        Ok(best)
    }
}
