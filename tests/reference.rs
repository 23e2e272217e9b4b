//! Cross-checks of the metrics against independent Python references
//! (`tests/python/reference_metrics.py)`: ActivityNet's AP procedure re-stated in numpy,
//! scipy's Hungarian solver and Jensen–Shannon distance, scikit-learn's F1.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::{Rng, python};
use narrated_eval::metrics::classification::{evaluate as classes, evaluate_held_out};
use narrated_eval::metrics::detection::{GtEvent, PredEvent, evaluate as detection};
use narrated_eval::metrics::matching::linear_sum_assignment;
use narrated_eval::metrics::representation::js_divergence;
use serde_json::{Value, json};

const TIOU: [f64; 5] = [0.1, 0.3, 0.5, 0.7, 0.95];

/// Random detection cases on a coarse time grid, so tIoU and score ties, duplicates,
/// zero-length intervals and sessions without ground truth all occur.
fn detection_case(rng: &mut Rng) -> (Vec<GtEvent>, Vec<PredEvent>) {
    let sessions = ["s1", "s2", "s3"];
    let mut gt = Vec::new();
    for _ in 0..=rng.below(12) {
        let start = rng.below(40) as f64 * 0.5;
        let len = rng.below(12) as f64 * 0.5;
        gt.push(GtEvent {
            session: sessions[rng.below(2)].into(),
            start,
            end: start + len,
        });
    }
    let mut pred = Vec::new();
    for _ in 0..rng.below(20) {
        let start = rng.below(40) as f64 * 0.5;
        let len = rng.below(12) as f64 * 0.5;
        let score = (rng.below(8) as f64) / 8.0;
        pred.push(PredEvent {
            session: sessions[rng.below(3)].into(),
            start,
            end: start + len,
            score,
        });
    }
    if let Some(p) = pred.first().cloned() {
        pred.push(p); // a duplicate prediction
    }
    (gt, pred)
}

#[test]
#[allow(clippy::too_many_lines)] // one reference run, then one block of checks per metric
fn metrics_agree_with_python_references() {
    let mut rng = Rng::new(20_261_213);
    let det: Vec<(Vec<GtEvent>, Vec<PredEvent>)> =
        (0..60).map(|_| detection_case(&mut rng)).collect();
    let costs: Vec<Vec<Vec<f64>>> = (0..30)
        .map(|_| {
            let (n, m) = (rng.below(7) + 1, rng.below(7) + 1);
            (0..n)
                .map(|_| {
                    (0..m)
                        .map(|_| (rng.below(20) as f64) - 10.0 + rng.unit())
                        .collect()
                })
                .collect()
        })
        .collect();
    let js: Vec<(Vec<f64>, Vec<f64>)> = (0..30)
        .map(|_| {
            let k = rng.below(128) + 2;
            let mut draw = || {
                (0..k)
                    .map(|_| {
                        if rng.below(3) == 0 {
                            0.0
                        } else {
                            rng.below(50) as f64
                        }
                    })
                    .collect::<Vec<f64>>()
            };
            (draw(), draw())
        })
        .collect();
    let held_out = [7u16, 16, 21];
    let f1: Vec<(Vec<u16>, Vec<u16>)> = (0..30)
        .map(|_| {
            let n = rng.below(200) + 10;
            let truth: Vec<u16> = (0..n)
                .map(|i| {
                    if i < 3 {
                        held_out[i]
                    } else {
                        rng.below(23) as u16
                    }
                })
                .collect();
            let pred = truth
                .iter()
                .map(|&t| {
                    if rng.below(3) == 0 {
                        rng.below(23) as u16
                    } else {
                        t
                    }
                })
                .collect();
            (truth, pred)
        })
        .collect();

    let cases = json!({
        "detection": det.iter().map(|(g, p)| json!({"gt": g, "pred": p, "tiou": TIOU})).collect::<Vec<_>>(),
        "assignment": costs,
        "js": js,
        "f1": f1.iter().map(|(t, p)| json!({"truth": t, "pred": p, "n": 23, "held_out": held_out})).collect::<Vec<_>>(),
    });
    let reference: Value =
        serde_json::from_str(&python("reference_metrics.py", &[], &cases.to_string())).unwrap();

    let nontrivial = reference["detection"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|d| d["ap"].as_array().unwrap().clone())
        .filter(|a| {
            let a = a.as_f64().unwrap();
            a > 0.0 && a < 1.0
        })
        .count();
    assert!(
        nontrivial > 50,
        "the random cases exercise partial APs ({nontrivial})"
    );
    for (i, (g, p)) in det.iter().enumerate() {
        let ours = detection(g, p, &TIOU);
        let want = &reference["detection"][i];
        for (t, r) in ours.thresholds.iter().enumerate() {
            let ap = want["ap"][t].as_f64().unwrap();
            let recall = want["recall"][t].as_f64().unwrap();
            assert!(
                (r.ap.unwrap() - ap).abs() < 1e-12,
                "case {i} tIoU {}: AP {} vs {ap}",
                r.tiou,
                r.ap.unwrap()
            );
            assert!(
                (r.recall.unwrap() - recall).abs() < 1e-12,
                "case {i}: recall"
            );
        }
    }
    for (i, cost) in costs.iter().enumerate() {
        let total: f64 = linear_sum_assignment(cost)
            .iter()
            .map(|&(r, c)| cost[r][c])
            .sum();
        let want = reference["assignment"][i].as_f64().unwrap();
        assert!(
            (total - want).abs() < 1e-9,
            "assignment {i}: {total} vs {want}"
        );
        assert_eq!(
            linear_sum_assignment(cost).len(),
            cost.len().min(cost[0].len())
        );
    }
    for (i, (p, q)) in js.iter().enumerate() {
        let ours = js_divergence(p, q).unwrap();
        let want = reference["js"][i].as_f64().unwrap();
        assert!((ours - want).abs() < 1e-12, "js {i}: {ours} vs {want}");
    }
    for (i, (t, p)) in f1.iter().enumerate() {
        let (all, _) = classes(t, p, 23).unwrap();
        let ho = evaluate_held_out(t, p, 23, &held_out).unwrap();
        let want = &reference["f1"][i];
        let close = |a: f64, key: &str| {
            assert!(
                (a - want[key].as_f64().unwrap()).abs() < 1e-12,
                "f1 case {i} {key}"
            );
        };
        close(all.accuracy.unwrap(), "accuracy");
        close(all.macro_f1, "macro_f1");
        close(ho.accuracy.unwrap(), "held_out_accuracy");
        close(ho.macro_f1, "held_out_macro_f1");
    }
}
