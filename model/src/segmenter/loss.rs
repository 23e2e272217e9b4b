//! The set loss of stage 2: each window's queries matched one to one with its targets
//! ([`super::matcher`]), then, summed over every decoder layer (DETR's auxiliary losses):
//!
//! - **event / no event**: binary cross-entropy on every query's confidence logit, the
//!   matched ones towards 1, the rest towards 0 with weight [`LossWeights::no_event`]
//!   (DETR's `eos_coef` 0.1: most queries hold no event, and at full weight they teach the
//!   model to say "nothing" everywhere);
//! - **boundaries**: ℓ1 on start and end (before the clamp to the window, which would
//!   stop the gradient) of the matched queries (×5, DETR's `bbox_loss_coef`)
//!   and `1 − GIoU` in one dimension (×2, `giou_loss_coef`): the generalized overlap has a
//!   gradient even where a proposal does not overlap its target yet, which plain tIoU lacks.
//!
//! - **identity** (last layer): the unit identity embeddings of the queries matched to
//!   the *same* expert interval in different windows of the batch are pulled together
//!   (`1 − cos`), those of different intervals pushed below a cosine margin
//!   (`max(0, cos − m)`), each averaged over its pairs — what lets inference tell a
//!   duplicate or a fragment of one event from a neighbouring event. The paper names the
//!   loss but not its form; this is the contrastive cosine loss (Hadsell et al. 2006) on
//!   unit vectors, weight 1 and margin 0.2 by default.
//!
//! - **class** (where the network has the auxiliary class head): cross-entropy of the
//!   matched queries' taxonomy class, every layer, and `−log p̂(class)` in the matching
//!   cost — DETR's class term. The output stays class-agnostic; the classes teach the
//!   queries where one activity ends and the next begins (weight 1, DETR's).
//!
//! - **dense** (where the network has the dense head): per-chunk cross-entropy of
//!   background or the covering interval's class on the encoder's output ([`dense_loss`]),
//!   the frame-level supervision temporal detectors add to a set loss.
//!
//! Each set term is divided by the number of targets in the batch (DETR's `num_boxes`),
//! so the loss does not grow with the number of events.

use super::matcher::{MatchWeights, Proposal, assign_with};
use super::model::Heads;
use super::windows::Target;
use crate::nn::tensor::to_f32;
use crate::{Error, Result};
use tch::{Kind, Reduction, Tensor};

/// Weights of the loss terms.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LossWeights {
    /// Weight of the no-event class in the confidence loss.
    pub no_event: f64,
    /// ℓ1 on the boundaries.
    pub l1: f64,
    /// `1 − GIoU`.
    pub giou: f64,
    /// The identity term.
    #[serde(default = "one")]
    pub identity: f64,
    /// Cosine below which embeddings of different events need not be pushed further.
    #[serde(default = "margin")]
    pub identity_margin: f64,
    /// Cross-entropy of the matched queries' class head (where there is one).
    #[serde(default = "one")]
    pub class: f64,
    /// Cross-entropy of the dense per-chunk head (where there is one).
    #[serde(default = "one")]
    pub dense: f64,
}

const fn one() -> f64 {
    1.0
}

const fn margin() -> f64 {
    0.2
}

impl Default for LossWeights {
    fn default() -> Self {
        Self {
            no_event: 0.1,
            l1: 5.0,
            giou: 2.0,
            identity: one(),
            identity_margin: margin(),
            class: one(),
            dense: one(),
        }
    }
}

/// The loss of one batch, and its parts (summed over layers, for the log).
#[derive(Debug)]
pub struct SetLoss {
    /// What `backward` runs on.
    pub total: Tensor,
    /// Confidence term.
    pub confidence: f64,
    /// ℓ1 term.
    pub l1: f64,
    /// `1 − GIoU` term.
    pub giou: f64,
    /// Identity term (0 when the batch has no pair to compare).
    pub identity: f64,
    /// Class term (0 without a class head).
    pub class: f64,
    /// The last layer's `(window, query, target)` assignment.
    pub matched: Vec<(usize, usize, usize)>,
}

/// The last layer's proposals, window by window (values, not graph).
pub fn proposals(heads: &Heads) -> Result<Vec<Vec<Proposal>>> {
    let (b, q) = heads
        .logit
        .size2()
        .map_err(|e| Error::Invalid(format!("heads: {e}")))?;
    let (start, end) = heads.bounds();
    let [p, s, e] = [heads.logit.sigmoid(), start, end].map(|t| to_f32(&t));
    let (p, s, e) = (p?, s?, e?);
    let q = usize::try_from(q).unwrap_or(0);
    Ok((0..usize::try_from(b).unwrap_or(0))
        .map(|w| {
            (0..q)
                .map(|k| Proposal {
                    confidence: f64::from(p[w * q + k]),
                    start: f64::from(s[w * q + k]),
                    end: f64::from(e[w * q + k]),
                })
                .collect()
        })
        .collect())
}

/// The set loss of `layers` (one [`Heads`] per decoder layer) against each window's
/// `targets`; `sessions[b]` names window `b`'s session, so that a target's identity is
/// (session, event) across the batch (`None`: no identity term).
pub fn set_loss(
    layers: &[Heads],
    targets: &[Vec<Target>],
    sessions: Option<&[usize]>,
    matching: &MatchWeights,
    w: &LossWeights,
) -> Result<SetLoss> {
    let n_targets = targets.iter().map(Vec::len).sum::<usize>().max(1) as f64;
    let mut total: Option<Tensor> = None;
    let (mut conf_sum, mut l1_sum, mut giou_sum, mut class_sum) = (0.0, 0.0, 0.0, 0.0);
    let mut matched = Vec::new();
    for heads in layers {
        let props = proposals(heads)?;
        matched = match_layer(&props, class_log_probs(heads)?.as_ref(), targets, matching);
        let device = heads.logit.device();
        let mut labels = vec![0f32; heads.logit.numel()];
        let queries = usize::try_from(heads.logit.size()[1]).unwrap_or(0);
        for &(b, q, _) in &matched {
            labels[b * queries + q] = 1.0;
        }
        let labels = Tensor::from_slice(&labels)
            .view_as(&heads.logit)
            .to_device(device);
        let weights = &labels * (1.0 - w.no_event) + w.no_event;
        let conf = heads.logit.binary_cross_entropy_with_logits::<Tensor>(
            &labels,
            Some(weights),
            None,
            Reduction::Sum,
        ) / n_targets;
        let mut layer = &conf * 1.0;
        conf_sum += f64::try_from(&conf).unwrap_or(f64::NAN);
        if !matched.is_empty() {
            let idx = |f: fn(&(usize, usize, usize)) -> usize| {
                Tensor::from_slice(&matched.iter().map(|m| f(m) as i64).collect::<Vec<_>>())
                    .to_device(device)
            };
            let (bi, qi) = (idx(|m| m.0), idx(|m| m.1));
            let (start, end) = heads.unclamped_bounds();
            let pick = |t: &Tensor| t.index(&[Some(&bi), Some(&qi)]);
            let (s_hat, e_hat) = (pick(&start), pick(&end));
            let edge = |f: fn(&Target) -> f64| {
                Tensor::from_slice(
                    &matched
                        .iter()
                        .map(|&(b, _, k)| f(&targets[b][k]) as f32)
                        .collect::<Vec<_>>(),
                )
                .to_device(device)
            };
            let (s, e) = (edge(|t| t.start), edge(|t| t.end));
            let l1 = ((&s_hat - &s).abs() + (&e_hat - &e).abs()).sum(Kind::Float) / n_targets;
            let giou = giou_1d(&s_hat, &e_hat, &s, &e)
                .neg()
                .g_add_scalar(1.0)
                .sum(Kind::Float)
                / n_targets;
            l1_sum += f64::try_from(&l1).unwrap_or(f64::NAN);
            giou_sum += f64::try_from(&giou).unwrap_or(f64::NAN);
            layer = layer + l1 * w.l1 + giou * w.giou;
            if let Some(ce) = class_term(heads, &matched, targets, (&bi, &qi), n_targets)
                && w.class > 0.0
            {
                class_sum += f64::try_from(&ce).unwrap_or(f64::NAN);
                layer += ce * w.class;
            }
        }
        total = Some(match total {
            Some(t) => t + layer,
            None => layer,
        });
    }
    let mut total = total.ok_or_else(|| Error::Invalid("set loss of no decoder layer".into()))?;
    let mut identity = 0.0;
    if let (Some(sessions), Some(last)) = (sessions, layers.last())
        && w.identity > 0.0
    {
        let keys: Vec<(usize, usize, usize)> = matched
            .iter()
            .map(|&(b, _, k)| (sessions[b], targets[b][k].event, b))
            .collect();
        if let Some(term) = identity_loss(&last.identity, &matched, &keys, w.identity_margin) {
            identity = f64::try_from(&term).unwrap_or(f64::NAN);
            total += term * w.identity;
        }
    }
    Ok(SetLoss {
        total,
        confidence: conf_sum,
        l1: l1_sum,
        giou: giou_sum,
        identity,
        class: class_sum,
        matched,
    })
}

/// The matching of one decoder layer: `(window, query, target)` triples.
fn match_layer(
    props: &[Vec<Proposal>],
    class_logp: Option<&(Vec<f64>, usize)>,
    targets: &[Vec<Target>],
    matching: &MatchWeights,
) -> Vec<(usize, usize, usize)> {
    props
        .iter()
        .zip(targets)
        .enumerate()
        .flat_map(|(b, (p, t))| {
            let extra = |q: usize, k: usize| {
                class_logp.map_or(0.0, |(lp, c)| {
                    -matching.class * lp[(b * p.len() + q) * c + class_index(&t[k], *c)]
                })
            };
            assign_with(p, t, matching, extra)
                .into_iter()
                .map(move |(q, k)| (b, q, k))
        })
        .collect()
}

/// The dense head's cross-entropy: chunk `k` of window `b` is labelled 0 (background)
/// or `1 +` the class output of the target covering at least half of it; chunks without a
/// token (`padding` `[B, P, N]` everywhere) are left out. Mean over the labelled chunks.
pub fn dense_loss(logits: &Tensor, targets: &[Vec<Target>], padding: &Tensor) -> Result<Tensor> {
    let size = logits.size();
    let (n, c) = (
        usize::try_from(size[1]).unwrap_or(1),
        usize::try_from(size[2]).unwrap_or(2),
    );
    let empty = crate::nn::tensor::to_i64(
        &padding
            .logical_not()
            .sum_dim_intlist(1, false, Kind::Int64)
            .eq(0)
            .to_kind(Kind::Int64),
    )?;
    let mut y = Vec::with_capacity(targets.len() * n);
    for (b, t) in targets.iter().enumerate() {
        for k in 0..n {
            let (a, e) = (k as f64 / n as f64, (k + 1) as f64 / n as f64);
            let label = t
                .iter()
                .map(|x| (x.end.min(e) - x.start.max(a), x))
                .filter(|(o, _)| *o >= 0.5 / n as f64)
                .max_by(|x, y| x.0.total_cmp(&y.0))
                .map_or(0, |(_, x)| 1 + class_index(x, c - 1) as i64);
            y.push(if empty[b * n + k] != 0 { -100 } else { label });
        }
    }
    let y = Tensor::from_slice(&y).to_device(logits.device());
    Ok(logits.view([-1, size[2]]).cross_entropy_loss::<Tensor>(
        &y,
        None,
        Reduction::Mean,
        -100,
        0.0,
    ))
}

/// The class head's cross-entropy over the matched queries (`index`: their windows and
/// queries), per target; `None` without a class head.
fn class_term(
    heads: &Heads,
    matched: &[(usize, usize, usize)],
    targets: &[Vec<Target>],
    index: (&Tensor, &Tensor),
    n_targets: f64,
) -> Option<Tensor> {
    let logits = heads.class.as_ref()?;
    let c = usize::try_from(logits.size()[2]).unwrap_or(1);
    let y: Vec<i64> = matched
        .iter()
        .map(|&(b, _, k)| class_index(&targets[b][k], c) as i64)
        .collect();
    let y = Tensor::from_slice(&y).to_device(logits.device());
    Some(
        logits
            .index(&[Some(index.0), Some(index.1)])
            .cross_entropy_loss::<Tensor>(&y, None, Reduction::Sum, -100, 0.0)
            / n_targets,
    )
}

/// The class output of `target` among `c` (the last: an interval without a class).
fn class_index(target: &Target, c: usize) -> usize {
    target.class.filter(|&k| k + 1 < c).unwrap_or(c - 1)
}

/// `(log-probabilities [B·Q·C], C)` of the class head, when there is one (values).
fn class_log_probs(heads: &Heads) -> Result<Option<(Vec<f64>, usize)>> {
    let Some(logits) = &heads.class else {
        return Ok(None);
    };
    let c = usize::try_from(logits.size()[2]).unwrap_or(1);
    let lp = to_f32(&logits.log_softmax(-1, Kind::Float))?;
    Ok(Some((lp.into_iter().map(f64::from).collect(), c)))
}

/// The contrastive identity term over the matched queries: `keys[i]` is match `i`'s
/// (session, event, window). Positive pairs are the same event in different windows,
/// negative pairs different events; `None` when the batch has neither.
fn identity_loss(
    identity: &Tensor,
    matched: &[(usize, usize, usize)],
    keys: &[(usize, usize, usize)],
    margin: f64,
) -> Option<Tensor> {
    let m = matched.len();
    if m < 2 {
        return None;
    }
    let device = identity.device();
    let idx = |f: fn(&(usize, usize, usize)) -> usize| {
        Tensor::from_slice(&matched.iter().map(|x| f(x) as i64).collect::<Vec<_>>())
            .to_device(device)
    };
    let v = identity.index(&[Some(idx(|x| x.0)), Some(idx(|x| x.1))]);
    let sim = v.matmul(&v.transpose(0, 1));
    let (mut pos, mut neg) = (vec![0f32; m * m], vec![0f32; m * m]);
    for i in 0..m {
        for j in 0..m {
            let (a, b) = (keys[i], keys[j]);
            if (a.0, a.1) == (b.0, b.1) {
                if a.2 != b.2 {
                    pos[i * m + j] = 1.0;
                }
            } else {
                neg[i * m + j] = 1.0;
            }
        }
    }
    let (n_pos, n_neg) = (pos.iter().sum::<f32>(), neg.iter().sum::<f32>());
    let mask = |v: &[f32]| {
        Tensor::from_slice(v)
            .view([m as i64, m as i64])
            .to_device(device)
    };
    let mut terms = Vec::new();
    if n_pos > 0.0 {
        terms.push((sim.neg().g_add_scalar(1.0) * mask(&pos)).sum(Kind::Float) / f64::from(n_pos));
    }
    if n_neg > 0.0 {
        terms.push(
            ((&sim - margin).clamp_min(0.0) * mask(&neg)).sum(Kind::Float) / f64::from(n_neg),
        );
    }
    terms.into_iter().reduce(|a, b| a + b)
}

/// Generalized overlap of 1-D spans, element-wise: `IoU − (hull − union) / hull`.
pub fn giou_1d(s_hat: &Tensor, e_hat: &Tensor, s: &Tensor, e: &Tensor) -> Tensor {
    let inter = (e_hat.minimum(e) - s_hat.maximum(s)).clamp_min(0.0);
    let union = (e_hat - s_hat) + (e - s) - &inter;
    let hull = e_hat.maximum(e) - s_hat.minimum(s);
    &inter / union.clamp_min(1e-6) - (&hull - &union) / hull.clamp_min(1e-6)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::adam::{Adam, AdamConfig};
    use crate::nn::attention::Width;
    use crate::segmenter::matcher::assign;
    use crate::segmenter::model::{Batch, Segmenter, SegmenterConfig};
    use narrated_eval::metrics::tiou::tiou;
    use tch::{Device, nn::VarStore};

    #[test]
    fn giou_is_iou_when_overlapping_and_negative_apart() {
        let t = |v: f32| Tensor::from_slice(&[v]);
        let g = |a: f32, b: f32, c: f32, d: f32| {
            f64::try_from(giou_1d(&t(a), &t(b), &t(c), &t(d))).unwrap()
        };
        assert!((g(0.0, 0.4, 0.2, 0.6) - 1.0 / 3.0).abs() < 1e-6);
        assert!((g(0.1, 0.3, 0.1, 0.3) - 1.0).abs() < 1e-6);
        // Apart: 0.2 + 0.2 of a 0.8 hull, IoU 0.
        assert!((g(0.0, 0.2, 0.6, 0.8) + 0.5).abs() < 1e-6);
    }

    /// Windows of 2 positions × 10 chunks whose events are runs of token 7 in a
    /// background of token 1 (a chunk's tokens mark it), at the runs' chunk edges.
    fn toy() -> (Batch, Vec<Vec<Target>>) {
        let runs: [&[(usize, usize)]; 4] =
            [&[(2, 5)], &[(0, 3), (6, 9)], &[(4, 10)], &[(1, 2), (5, 8)]];
        let mut tokens = Vec::new();
        let mut targets = Vec::new();
        for r in runs {
            for _position in 0..2 {
                for c in 0..10 {
                    tokens.push(if r.iter().any(|&(a, b)| (a..b).contains(&c)) {
                        7i64
                    } else {
                        1
                    });
                }
            }
            targets.push(
                r.iter()
                    .enumerate()
                    .map(|(k, &(a, b))| Target {
                        event: k,
                        start: a as f64 / 10.0,
                        end: b as f64 / 10.0,
                        cut_start: a == 0,
                        cut_end: b == 10,
                        class: None,
                    })
                    .collect(),
            );
        }
        let batch = Batch {
            tokens: Tensor::from_slice(&tokens).view([4, 2, 10]),
            body: Tensor::from_slice(&[0i64, 5, 0, 5, 0, 5, 0, 5]).view([4, 2]),
            padding: Tensor::zeros([4, 2, 10], (Kind::Bool, Device::Cpu)),
        };
        (batch, targets)
    }

    /// Free queries: seeds 11–18 gave, after 600 steps, a worst target's tIoU of
    /// 0.876–0.964, a mean of 0.945–0.978, matched confidences ≥ 0.994 and every unmatched
    /// query ≥ 0.94 below them (the test runs seed 11, the first tried).
    #[test]
    fn a_handful_of_windows_is_overfit_to_near_perfect_matching() {
        overfit(false);
    }

    /// The same with anchored, refined queries (the default).
    #[test]
    fn anchored_queries_overfit_a_handful_of_windows_too() {
        overfit(true);
    }

    fn overfit(refine: bool) {
        tch::manual_seed(11);
        let vs = VarStore::new(Device::Cpu);
        let cfg = SegmenterConfig {
            codebook: 16,
            positions: 15,
            chunks: 10,
            width: Width {
                d_model: 32,
                heads: 4,
                ffn: 64,
                dropout: 0.0,
            },
            encoder_layers: 2,
            decoder_layers: 2,
            queries: 4,
            identity_dim: 8,
            classes: 0,
            dense: false,
            refine,
        };
        let model = Segmenter::new(&vs.root(), cfg);
        let mut adam = Adam::new(
            &vs,
            AdamConfig {
                lr: 3e-3,
                ..AdamConfig::default()
            },
        );
        let (batch, targets) = toy();
        let (m, w) = (MatchWeights::default(), LossWeights::default());
        let first = f64::try_from(
            &set_loss(&model.forward(&batch, true), &targets, None, &m, &w)
                .unwrap()
                .total,
        )
        .unwrap();
        for _ in 0..600 {
            adam.zero_grad();
            let loss = set_loss(&model.forward(&batch, true), &targets, None, &m, &w).unwrap();
            loss.total.backward();
            adam.step();
        }
        let heads = model.forward(&batch, false);
        let last = set_loss(&heads, &targets, None, &m, &w).unwrap();
        assert!(
            f64::try_from(&last.total).unwrap() < 0.1 * first,
            "{first} → {:?}",
            last.total
        );
        let props = proposals(heads.last().unwrap()).unwrap();
        let mut overlaps = Vec::new();
        for (b, (p, t)) in props.iter().zip(&targets).enumerate() {
            let pairs = assign(p, t, &m);
            // The queries that hold events say so, above every query that does not: what
            // a ranking metric (mAP) needs.
            let unmatched = (0..p.len())
                .filter(|q| !pairs.iter().any(|&(mq, _)| mq == *q))
                .map(|q| p[q].confidence)
                .fold(0.0, f64::max);
            for &(q, k) in &pairs {
                let overlap = tiou(p[q].span(), t[k].span());
                assert!(
                    overlap > 0.8,
                    "window {b} target {k}: tIoU {overlap:.2}, {:?}",
                    p[q]
                );
                assert!(p[q].confidence > 0.5, "window {b}: {:?}", p[q]);
                assert!(p[q].confidence > unmatched, "window {b}: {p:?}");
                overlaps.push(overlap);
            }
        }
        let mean = overlaps.iter().sum::<f64>() / overlaps.len() as f64;
        assert!(mean > 0.9, "mean tIoU {mean:.3}");
    }
}
