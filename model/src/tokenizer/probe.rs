//! The linear probe of the tokenizer acceptance: a multinomial logistic regression on
//! per-case token histograms (counts divided by the case's token count), trained
//! full-batch with Adam (lr 0.05, 500 steps, L2 1e-3) from zero weights — deterministic,
//! and deliberately weak, so that accuracy measures what the tokens carry.

use crate::nn::adam::{Adam, AdamConfig};
use crate::nn::tensor::{from_f32, to_i64};
use std::collections::BTreeMap;
use tch::nn::{self, Module};
use tch::{Device, Tensor};

/// Per-case histograms: case id → (label, normalized histogram over `k` codes).
#[must_use]
pub fn case_histograms(
    rows: &super::tokens::TokenRows,
    k: usize,
) -> BTreeMap<String, (String, Vec<f32>)> {
    let mut out: BTreeMap<String, (String, Vec<f32>)> = BTreeMap::new();
    for (m, t) in rows.meta.iter().zip(&rows.token) {
        let Some(t) = t else { continue };
        let e = out
            .entry(m.session.clone())
            .or_insert_with(|| (m.label.clone().unwrap_or_default(), vec![0.0; k]));
        e.1[usize::from(*t)] += 1.0;
    }
    for (_, h) in out.values_mut() {
        let n: f32 = h.iter().sum();
        if n > 0.0 {
            for v in h.iter_mut() {
                *v /= n;
            }
        }
    }
    out
}

/// Fits the probe on `train` and returns the accuracy on `test` (labels must occur in
/// training to be predictable; others count as errors).
#[must_use]
pub fn accuracy(train: &[(String, Vec<f32>)], test: &[(String, Vec<f32>)]) -> f64 {
    if test.is_empty() {
        return 0.0;
    }
    let features: Vec<&[f32]> = test.iter().map(|(_, h)| h.as_slice()).collect();
    let correct = predict(train, &features)
        .iter()
        .zip(test)
        .filter(|(p, (l, _))| p.as_deref() == Some(l.as_str()))
        .count();
    correct as f64 / test.len() as f64
}

/// Fits the probe on `train` (label, features) and predicts the label of each of `test`
/// (none when there is nothing to fit on).
#[must_use]
pub fn predict(train: &[(String, Vec<f32>)], test: &[&[f32]]) -> Vec<Option<String>> {
    let labels: Vec<&str> = {
        let mut l: Vec<&str> = train.iter().map(|(l, _)| l.as_str()).collect();
        l.sort_unstable();
        l.dedup();
        l
    };
    if train.is_empty() || test.is_empty() {
        return vec![None; test.len()];
    }
    let k = train[0].1.len() as i64;
    let device = Device::Cpu;
    let xs = |rows: &mut dyn Iterator<Item = &[f32]>, n: usize| {
        let flat: Vec<f32> = rows.flat_map(|h| h.iter().copied()).collect();
        from_f32(&flat, &[n as i64, k], device)
    };
    let y: Vec<i64> = train
        .iter()
        .map(|(l, _)| labels.iter().position(|c| c == l).unwrap_or(0) as i64)
        .collect();
    let y = Tensor::from_slice(&y);
    let vs = nn::VarStore::new(device);
    let linear = nn::linear(
        vs.root() / "probe",
        k,
        labels.len() as i64,
        nn::LinearConfig {
            ws_init: nn::Init::Const(0.0),
            bs_init: Some(nn::Init::Const(0.0)),
            bias: true,
        },
    );
    let mut adam = Adam::new(
        &vs,
        AdamConfig {
            lr: 0.05,
            weight_decay: 1e-3,
            ..AdamConfig::default()
        },
    );
    let x = xs(&mut train.iter().map(|(_, h)| h.as_slice()), train.len());
    for _ in 0..500 {
        let loss = linear.forward(&x).cross_entropy_for_logits(&y);
        adam.zero_grad();
        loss.backward();
        adam.step();
    }
    let test_x = xs(&mut test.iter().copied(), test.len());
    let pred = tch::no_grad(|| linear.forward(&test_x).argmax(1, false));
    to_i64(&pred)
        .unwrap_or_default()
        .into_iter()
        .map(|p| labels.get(p as usize).map(|l| (*l).to_owned()))
        .collect()
}
