//! The model crate's Adam against `torch.optim.Adam` (weight decay folded into the
//! gradient) on the same parameters and gradients: equal to f32 rounding after 20 steps.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use narrated_model::nn::Adam;
use narrated_model::nn::adam::AdamConfig;
use serde_json::json;
use tch::{Device, Kind, Tensor, nn};

#[test]
fn adam_matches_torch_optim_adam() {
    let p0: Vec<f32> = (0..7).map(|i| (i as f32 - 3.0) * 0.7).collect();
    let coefs: Vec<Vec<f32>> = (0..20)
        .map(|t| (0..7).map(|i| ((t * 7 + i) as f32 * 0.37).sin()).collect())
        .collect();
    let (lr, wd) = (0.05, 1e-2);
    let vs = nn::VarStore::new(Device::Cpu);
    let p = vs.root().var_copy("p", &Tensor::from_slice(&p0));
    let mut adam = Adam::new(
        &vs,
        AdamConfig {
            lr,
            weight_decay: wd,
            ..AdamConfig::default()
        },
    );
    for c in &coefs {
        adam.zero_grad();
        let loss = (&p * Tensor::from_slice(c)).sum(Kind::Float) + (&p * &p).sum(Kind::Float) * 0.5;
        loss.backward();
        adam.step();
    }
    let ours: Vec<f32> = Vec::try_from(&p.detach()).unwrap();
    let reference = common::run_reference(
        "adam_reference.py",
        &json!({"p0": p0, "coefs": coefs, "lr": lr, "weight_decay": wd}),
    );
    let theirs: Vec<f32> = serde_json::from_value(reference["p"].clone()).unwrap();
    for (a, b) in ours.iter().zip(&theirs) {
        assert!((a - b).abs() < 1e-6, "{ours:?} vs {theirs:?}");
    }
}
