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
//!
//! A second table has the shape of `narrated narrate`'s prompts in the `positions-first`
//! layout: a start every event shares (the chat turn's opening and all 15 positions), 16
//! stand-ins for the semantic tokens, the event's interval, then the caption (12 tokens).
//! Ours runs the shared start once per batch (`Llama::generate_shared`) and, as a check,
//! the whole prompts (`generate_batch`); the peer runs transformers' `generate` on the
//! whole prompts, as a PyTorch user would.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: a panic is its failure report

#[path = "common/peer.rs"]
#[allow(dead_code)] // its step timer serves the training benchmarks
mod peer;

use narrated_model::lm::LanguageModel;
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
            let text = lm.tokenizer.chat_prompt("You are a helpful assistant.", q);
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
    compare_peer(&path, &prompts, NEW, &BATCHES, &reference.unwrap(), &ours);
    narrate_shaped(&lm, &path);
}

/// Prompts shaped like `narrate`'s (positions-first): 16 events of one session, batch 8.
fn narrate_shaped(lm: &LanguageModel, path: &std::path::Path) {
    const CAPTION: usize = 12;
    const BATCH: usize = 8;
    let positions: Vec<&str> = narrated_dataset::BodyPosition::ALL
        .iter()
        .map(|p| p.code())
        .collect();
    let start = lm
        .tokenizer
        .encode(&format!(
            "<|im_start|>user\nUsing IMU evidence from {}:",
            positions.join(", ")
        ))
        .unwrap();
    let semantic = lm
        .tokenizer
        .encode(" the wearer moves an arm while the legs stay still and the trunk is upright now")
        .unwrap();
    let semantic = &semantic[..16.min(semantic.len())];
    let rests: Vec<Vec<u32>> = (0..16)
        .map(|k| {
            let a = 3.7 + 211.3 * f64::from(k);
            let text = format!(
                " Describe the activity between {a:.1} and {:.1} seconds.<|im_end|>\n<|im_start|>assistant\n",
                a + 4.2
            );
            [semantic, &lm.tokenizer.encode(&text).unwrap()].concat()
        })
        .collect();
    let whole: Vec<Vec<u32>> = rests.iter().map(|r| [&start[..], r].concat()).collect();
    println!(
        "narrate-shaped prompts: a shared start of {} tokens, rests of {}–{} tokens, {CAPTION} new tokens each, batch {BATCH}",
        start.len(),
        rests.iter().map(Vec::len).min().unwrap(),
        rests.iter().map(Vec::len).max().unwrap()
    );
    let embed = |ids: &[u32]| lm.model.embed(ids).squeeze_dim(0);
    let start_e = embed(&start);
    let rest_e: Vec<_> = rests.iter().map(|r| embed(r)).collect();
    let whole_e: Vec<_> = whole.iter().map(|w| embed(w)).collect();
    let _ = lm
        .model
        .generate_shared(&start_e, &rest_e[..BATCH], 2, None);
    let t0 = std::time::Instant::now();
    let shared: Vec<Vec<u32>> = rest_e
        .chunks(BATCH)
        .flat_map(|c| lm.model.generate_shared(&start_e, c, CAPTION, None))
        .collect();
    let ms_shared = t0.elapsed().as_secs_f64() * 1e3 / rests.len() as f64;
    let t0 = std::time::Instant::now();
    let full: Vec<Vec<u32>> = whole_e
        .chunks(BATCH)
        .flat_map(|c| lm.model.generate_batch(c, CAPTION, None))
        .collect();
    let ms_full = t0.elapsed().as_secs_f64() * 1e3 / rests.len() as f64;
    let same = shared.iter().zip(&full).filter(|(a, b)| a == b).count();
    println!("  narrated, shared start once  {ms_shared:8.1} ms an event");
    println!(
        "  narrated, whole prompts      {ms_full:8.1} ms an event   same tokens as shared: {same}/{}",
        rests.len()
    );
    compare_peer(path, &whole, CAPTION, &[BATCH], &shared, &[ms_shared]);
}

/// The transformers peer on `prompts` at `batches`, against our tokens (`reference`) and
/// milliseconds (`ours`, one a batch size).
fn compare_peer(
    path: &std::path::Path,
    prompts: &[Vec<u32>],
    new: usize,
    batches: &[usize],
    reference: &[Vec<u32>],
    ours: &[f64],
) {
    let ids = serde_json::to_string(&prompts).unwrap();
    let batches_arg: Vec<String> = batches.iter().map(ToString::to_string).collect();
    let args = [
        path.to_str().unwrap(),
        &ids,
        &new.to_string(),
        &THREADS.to_string(),
        &batches_arg.join(","),
    ];
    let Some(theirs) = peer::run("lm_decode_peer.py", &args) else {
        println!("  transformers    (peer unavailable: run `make test-deps`)");
        return;
    };
    for (i, batch) in batches.iter().enumerate() {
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
