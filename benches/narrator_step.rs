//! Stage-3 training speed on 2 cores, side by side with the same model in PyTorch
//! (`benches/narrator_step_peer.py`: the Q-Former in torch, SmolLM2-135M loaded by
//! transformers from the same GGUF file, frozen).
//!
//! `cargo bench --bench narrator_step --profile dev` (or `make bench-narrator-step`). One
//! training step — the Q-Former (default configuration: 16 queries, 2 layers of width 256)
//! on 8 events × 15 positions × 10 tokens, the frozen LM's forward over prompt, semantic
//! tokens and caption, the loss on the caption positions only, backward, Adam — on one
//! deterministic batch that both sides build by the same formula, in both prompt layouts.
//! Ours runs the prompt start the batch shares once, without gradients
//! (`Narrator::loss`); the peer runs every event's whole sequence, as a PyTorch user
//! would. The bound: within 1.2× of PyTorch.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: a panic is its failure report

#[path = "common/peer.rs"]
mod peer;

use narrated_dataset::BodyPosition;
use narrated_model::lm::LanguageModel;
use narrated_model::narrator::model::Narrator;
use narrated_model::narrator::prompt::{self, Prompt};
use narrated_model::narrator::qformer::{Input, QFormer};
use narrated_model::narrator::{NarratorConfig, PromptLayout};
use narrated_model::nn::Adam;
use narrated_model::nn::adam::AdamConfig;
use narrated_model::segmenter::model::Batch;
use narrated_weights::registry;
use serde_json::json;
use tch::{Device, Tensor, nn};

const THREADS: i32 = 2;
const STEPS: usize = 5;
/// Events, positions, tokens per position, codebook.
const B: i64 = 8;
const P: i64 = 15;
const N: i64 = 10;
const K: i64 = 128;
const CAPTIONS: [&str; 8] = [
    "walking to the kitchen",
    "standing still",
    "pouring water into a glass",
    "sitting down on a chair",
    "picking up a box from the floor",
    "brushing teeth",
    "running on the spot",
    "lying down on the sofa",
];

/// The batch the peer builds: event `b` observes `2 + b` chunks of every position (the
/// rest masked, id `K`), token `(b·31 + p·7 + n·3) mod K`.
fn sensors() -> (Batch, Vec<Vec<i64>>) {
    let mut tokens = Vec::new();
    for b in 0..B {
        for p in 0..P {
            for n in 0..N {
                tokens.push(if n < 2 + b {
                    (b * 31 + p * 7 + n * 3) % K
                } else {
                    K
                });
            }
        }
    }
    let t = Tensor::from_slice(&tokens).view([B, P, N]);
    let rows = tokens
        .chunks((P * N) as usize)
        .map(<[i64]>::to_vec)
        .collect();
    let batch = Batch {
        padding: t.eq(K),
        tokens: t,
        body: Tensor::arange(P, (tch::Kind::Int64, Device::Cpu))
            .unsqueeze(0)
            .repeat([B, 1]),
    };
    (batch, rows)
}

/// The run's optimizer settings (what `train narrator` steps with).
fn adam(vs: &nn::VarStore, cfg: &NarratorConfig) -> Adam {
    Adam::new(
        vs,
        AdamConfig {
            lr: cfg.lr,
            weight_decay: cfg.weight_decay,
            ..AdamConfig::default()
        },
    )
}

fn main() {
    // `cargo nextest run --all-targets` lists every target's tests: a bench has none.
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    tch::set_num_threads(THREADS);
    tch::manual_seed(0);
    let path = registry::installed(&registry::default_cache_dir(), "smollm2")
        .unwrap()
        .expect("SmolLM2 missing: run `narrated models install smollm2`")
        .dir
        .join("SmolLM2-135M-Instruct.Q4_1.gguf");
    let lm = LanguageModel::open(&path, Device::Cpu).unwrap();
    let positions: Vec<&str> = BodyPosition::ALL.iter().map(|p| p.code()).collect();
    let (batch, token_rows) = sensors();
    let captions: Vec<Vec<u32>> = CAPTIONS
        .iter()
        .map(|c| prompt::target(&lm.tokenizer, c, lm.tokenizer.end_of_turn).unwrap())
        .collect();
    println!(
        "one stage-3 training step, SmolLM2-135M f32 frozen, Q-Former 16 queries × 2 layers, \
         {B} events × {P} positions × {N} tokens, {THREADS} threads"
    );
    let mut layouts = Vec::new();
    let mut ours = Vec::new();
    for layout in [PromptLayout::Paper, PromptLayout::PositionsFirst] {
        let prompts: Vec<Prompt> = (0..B)
            .map(|b| {
                let start = 12.4 + 97.3 * b as f64;
                let end = start + 4.0 + 2.0 * b as f64;
                prompt::event(&lm.tokenizer, layout, start, end, &positions).unwrap()
            })
            .collect();
        let cfg = NarratorConfig {
            prompt: layout,
            ..NarratorConfig::default()
        };
        let vs = nn::VarStore::new(Device::Cpu);
        let narrator = Narrator {
            qformer: QFormer::new(
                &vs.root(),
                &cfg,
                Input::Tokens {
                    codebook: K,
                    positions: P,
                },
                lm.model.config.n_embd,
            ),
            segmenter: None,
            align: None,
        };
        let mut adam = adam(&vs, &cfg);
        let ms = peer::mean_step_ms(STEPS, || {
            adam.zero_grad();
            let (loss, _) = narrator.loss(&lm.model, &batch, &prompts, &captions, true);
            loss.backward();
            adam.step();
        });
        let shared = prompts[0].before.len();
        let rest: usize = prompts
            .iter()
            .zip(&captions)
            .map(|(p, c)| 16 + p.after.len() + c.len())
            .sum::<usize>()
            / prompts.len();
        println!(
            "  narrated (tch)  {:<15}  {ms:8.1} ms a step   shared start {shared} tokens, then {rest} an event on average",
            layout.to_string()
        );
        ours.push(ms);
        layouts.push(json!({
            "layout": layout.to_string(),
            "events": prompts.iter().zip(&captions).map(|(p, c)| json!({
                "before": p.before, "after": p.after, "caption": c,
            })).collect::<Vec<_>>(),
        }));
    }
    let spec = json!({"tokens": token_rows, "P": P, "N": N, "K": K, "layouts": layouts});
    let args = [
        path.to_str().unwrap(),
        &spec.to_string(),
        &STEPS.to_string(),
        &THREADS.to_string(),
    ];
    let Some(theirs) = peer::run("narrator_step_peer.py", &args) else {
        println!("  PyTorch         (peer unavailable: run `make test-deps`)");
        return;
    };
    for (i, row) in theirs["rows"].as_array().unwrap().iter().enumerate() {
        let ms = row["step_ms"].as_f64().unwrap();
        println!(
            "  PyTorch         {:<15}  {ms:8.1} ms a step   ratio ours/theirs {:.2}",
            row["layout"].as_str().unwrap(),
            ours[i] / ms
        );
    }
}
