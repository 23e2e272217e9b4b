//! Stage 3's caption decoding on 2 cores: greedy continuations of 16 chat prompts by
//! SmolLM2-135M (`Q4_1` dequantized to f32) one prompt at a time and in left-padded batches
//! (`Llama::generate_batch`), side by side with Hugging Face transformers' `generate` on
//! the same GGUF file, prompts, batch sizes and left padding
//! (`benches/lm_decode_peer.py`, the reference venv's torch and transformers).
//!
//! `cargo bench --bench lm_decode --profile dev` (or `make bench-lm-decode`). Every row
//! decodes exactly `NEW` tokens per prompt (no end token), so the work is equal; the
//! figure is milliseconds per prompt. The tokens of every batched row are checked against
//! the one-at-a-time row, and the peer's against ours.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: a panic is its failure report

#[path = "common/peer.rs"]
#[allow(dead_code)] // its step timer serves the training benchmarks
mod peer;

use narrated_model::lm::LanguageModel;
use narrated_model::lm::bpe::BpeTokenizer;
use narrated_weights::registry;
use tch::Device;

const THREADS: i32 = 2;
const NEW: usize = 16;
const BATCHES: [usize; 3] = [1, 8, 16];
const QUESTIONS: [&str; 16] = [
    "Name a fruit.",
    "What is the capital of France?",
    "Describe walking in one sentence.",
    "What do people do in a kitchen?",
    "Say something about running.",
    "Which sport uses a racket?",
    "How do you pour water from a bottle into a glass?",
    "What is a wrist?",
    "Name a colour.",
    "What is the opposite of standing still?",
    "Describe sitting down on a chair, briefly.",
    "Why do people stretch before exercise?",
    "What is an accelerometer?",
    "Tell me a verb.",
    "What does a gyroscope measure, and where is one found in a phone?",
    "Count to three.",
];

fn main() {
    // `cargo nextest run --all-targets` lists every target's tests: a bench has none.
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    tch::set_num_threads(THREADS);
    let path = registry::installed(&registry::default_cache_dir(), "smollm2")
        .unwrap()
        .expect("SmolLM2 missing: run `narrated models install smollm2`")
        .dir
        .join("SmolLM2-135M-Instruct.Q4_1.gguf");
    let lm = LanguageModel::open(&path, Device::Cpu).unwrap();
    let prompts: Vec<Vec<u32>> = QUESTIONS
        .iter()
        .map(|q| {
            let text = BpeTokenizer::chat_prompt("You are a helpful assistant.", q);
            lm.tokenizer.encode(&text).unwrap()
        })
        .collect();
    let lens: Vec<usize> = prompts.iter().map(Vec::len).collect();
    println!(
        "greedy decoding, SmolLM2-135M f32, {} prompts of {}–{} tokens, {NEW} new tokens each, {THREADS} threads",
        prompts.len(),
        lens.iter().min().unwrap(),
        lens.iter().max().unwrap()
    );
    let mut reference: Option<Vec<Vec<u32>>> = None;
    let mut ours = Vec::new();
    for batch in BATCHES {
        // One untimed warm-up batch, then every prompt.
        let embeds: Vec<_> = prompts
            .iter()
            .map(|p| lm.model.embed(p).squeeze_dim(0))
            .collect();
        let _ = lm.model.generate_batch(&embeds[..batch], 2, None);
        let t0 = std::time::Instant::now();
        let out: Vec<Vec<u32>> = embeds
            .chunks(batch)
            .flat_map(|c| lm.model.generate_batch(c, NEW, None))
            .collect();
        let ms = t0.elapsed().as_secs_f64() * 1e3 / prompts.len() as f64;
        let same = reference.as_ref().map_or(prompts.len(), |r| {
            r.iter().zip(&out).filter(|(a, b)| a == b).count()
        });
        reference.get_or_insert(out);
        ours.push(ms);
        println!(
            "  narrated (tch)  batch {batch:2}  {ms:8.1} ms a prompt   same tokens as batch 1: {same}/{}",
            prompts.len()
        );
    }
    let ids = serde_json::to_string(&prompts).unwrap();
    let batches: Vec<String> = BATCHES.iter().map(ToString::to_string).collect();
    let args = [
        path.to_str().unwrap(),
        &ids,
        &NEW.to_string(),
        &THREADS.to_string(),
        &batches.join(","),
    ];
    let Some(theirs) = peer::run("lm_decode_peer.py", &args) else {
        println!("  transformers    (peer unavailable: run `make test-deps`)");
        return;
    };
    let reference = reference.unwrap();
    for (i, batch) in BATCHES.iter().enumerate() {
        let row = &theirs["rows"][i];
        let ms = row["ms"].as_f64().unwrap();
        let tokens: Vec<Vec<u32>> = serde_json::from_value(row["tokens"].clone()).unwrap();
        let same = reference
            .iter()
            .zip(&tokens)
            .filter(|(a, b)| a == b)
            .count();
        println!(
            "  transformers    batch {batch:2}  {ms:8.1} ms a prompt   same tokens as ours: {same}/{}   ratio {:.2}",
            prompts.len(),
            ours[i] / ms
        );
    }
}
