//! `narrated narrate`'s captioning against its PyTorch peer doing the same: a trained
//! narrator's captions of a fixed timeline, ours (`Captioner::caption`, the command's own
//! code path) side by side with Hugging Face transformers' `generate` on the same GGUF
//! file (`benches/narrate_peer.py`, the reference venv's torch and transformers).
//!
//! `cargo bench --bench narrate --profile dev -- NARRATOR TOKENS INTERVALS [EVENTS]`
//! (`make bench-narrate` runs it on the 60-minute session's scripted intervals after the
//! command's own runs). NARRATOR is a `narrated train narrator` run, TOKENS the session's
//! `narrated tokenize` folder, INTERVALS the timeline to caption (JSON lines, session
//! clock), EVENTS an evenly spread subset (default: all).
//!
//! The peer is given what our Q-Former and prompt assembly produce — each event's whole
//! input embeddings, `[T, 576]`, in the batches our captioner forms — and decodes them the
//! plain PyTorch way: left-padded batches of whole prompts with an attention mask, greedy,
//! the run's caption cap and end token, transformers' KV cache. So it does strictly less
//! than our timed rows, which also recall from the memory, run the Q-Former, tokenize the
//! prompts and decode the captions to text. Four rows: ours as `narrate` runs (the shared
//! prompt start once a batch where the layout has one, the recalled captions as drafts),
//! ours one token a decoding step (`--draft 0`), ours with the LM's products in bf16
//! (`--lm-precision bf16`), and the peer (f32). The captions are compared with the first
//! row's: the same inputs and greedy decoding give the same captions in f32, up to float
//! near-ties; bf16 changes a few near-ties.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: a panic is its failure report

#[path = "common/peer.rs"]
#[allow(dead_code)] // its step timer serves the training benchmarks
mod peer;

use narrated_dataset::NoProgress;
use narrated_model::lm::precision::Precision;
use narrated_model::narrator::events::{CaptionEvent, normalize_caption};
use narrated_model::narrator::given;
use narrated_model::narrator::narrate::{TrainedNarrator, caption_events};
use narrated_model::narrator::score::{DRAFT_TOKENS, spread};
use narrated_model::segmenter::data::Timelines;
use std::path::{Path, PathBuf};
use tch::Device;

const THREADS: i32 = 2;

fn main() {
    // `cargo nextest run --all-targets` lists every target's tests: a bench has none.
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let [narrator, tokens, intervals, rest @ ..] = args.as_slice() else {
        eprintln!("usage: cargo bench --bench narrate -- NARRATOR TOKENS INTERVALS [EVENTS]");
        std::process::exit(2);
    };
    let limit: Option<usize> = rest.first().map(|n| n.parse().expect("EVENTS: a count"));
    tch::set_num_threads(THREADS);
    let (narrator, tokens) = (Path::new(narrator), Path::new(tokens));
    let data = Timelines::load(tokens, None, None).unwrap();
    let trained = TrainedNarrator::load(narrator, None, Device::Cpu, Precision::F32).unwrap();
    let events = events(&data, Path::new(intervals), limit);
    let cfg = &trained.run.narrator;
    println!(
        "{}: {} events ({:.0} s of intervals), batch {}, cap {} tokens, layout {}, {THREADS} threads",
        narrator.display(),
        events.len(),
        seconds_of(&events),
        cfg.batch,
        cfg.max_caption_tokens,
        cfg.prompt
    );
    let mut rows: Vec<(String, f64, Vec<String>)> = Vec::new();
    for (name, draft) in [
        ("narrated, as `narrate` runs", DRAFT_TOKENS),
        ("narrated, --draft 0", 0),
    ] {
        let captioner = trained.captioner(&data, Device::Cpu, draft, None).unwrap();
        let t0 = std::time::Instant::now();
        let captions = captioner.caption(&events, &NoProgress).unwrap();
        rows.push((name.to_owned(), t0.elapsed().as_secs_f64(), captions));
    }
    {
        let bf16 = TrainedNarrator::load(narrator, None, Device::Cpu, Precision::Bf16).unwrap();
        let captioner = bf16
            .captioner(&data, Device::Cpu, DRAFT_TOKENS, None)
            .unwrap();
        let t0 = std::time::Instant::now();
        let captions = captioner.caption(&events, &NoProgress).unwrap();
        let name = "narrated, --lm-precision bf16";
        rows.push((name.to_owned(), t0.elapsed().as_secs_f64(), captions));
    }
    let captioner = trained.captioner(&data, Device::Cpu, 0, None).unwrap();
    let inputs = captioner.lm_inputs(&events).unwrap();
    let lens: Vec<i64> = inputs.iter().map(|x| x.size()[0]).collect();
    println!(
        "prompts of {}–{} embeddings (mean {:.0})",
        lens.iter().min().unwrap(),
        lens.iter().max().unwrap(),
        lens.iter().sum::<i64>() as f64 / lens.len() as f64
    );
    match run_peer(&trained, &inputs, captioner.end, cfg) {
        Some((seconds, ids)) => {
            let captions = ids
                .iter()
                .map(|id| normalize_caption(&trained.lm.tokenizer.decode(id).unwrap()))
                .collect();
            rows.push(("transformers generate".to_owned(), seconds, captions));
        }
        None => println!("  transformers: peer unavailable (run `make test-deps`)"),
    }
    let reference = &rows[0].2;
    for (name, seconds, captions) in &rows {
        let same = reference
            .iter()
            .zip(captions)
            .filter(|(a, b)| a == b)
            .count();
        println!(
            "  {name:30} {seconds:8.1} s  {:7.1} ms an event  {:6.1}x the intervals' duration   same captions as the first: {same}/{}",
            seconds * 1e3 / events.len() as f64,
            seconds_of(&events) / seconds,
            events.len()
        );
    }
}

/// Seconds of intervals `events` cover.
fn seconds_of(events: &[CaptionEvent]) -> f64 {
    events.iter().map(|e| e.end_s - e.start_s).sum()
}

/// The intervals of `file` as caption events, in session order, evenly spread down to
/// `limit`.
fn events(data: &Timelines, file: &Path, limit: Option<usize>) -> Vec<CaptionEvent> {
    let (lines, report) = given::read(file, data).unwrap();
    given::warn(file, &report);
    let index = data.index();
    let all: Vec<CaptionEvent> = lines
        .iter()
        .flat_map(|(session, l)| caption_events(data, index[session.as_str()], l))
        .collect();
    match limit {
        Some(n) if n < all.len() => spread(&all, n),
        _ => all,
    }
}

/// The peer on `inputs` (written to a scratch safetensors file): its seconds and each
/// event's caption ids (the end excluded).
fn run_peer(
    trained: &TrainedNarrator,
    inputs: &[tch::Tensor],
    end: u32,
    cfg: &narrated_model::narrator::NarratorConfig,
) -> Option<(f64, Vec<Vec<u32>>)> {
    let scratch = tempfile::tempdir().unwrap();
    let file: PathBuf = scratch.path().join("inputs.safetensors");
    let named: Vec<(String, &tch::Tensor)> = inputs
        .iter()
        .enumerate()
        .map(|(i, x)| (format!("e{i:05}"), x))
        .collect();
    tch::Tensor::write_safetensors(&named, &file).unwrap();
    let args = [
        trained.run.lm.to_str().unwrap(),
        file.to_str().unwrap(),
        &cfg.batch.max(1).to_string(),
        &cfg.max_caption_tokens.to_string(),
        &end.to_string(),
        &THREADS.to_string(),
    ];
    let out = peer::run("narrate_peer.py", &args)?;
    let ids = serde_json::from_value(out["tokens"].clone()).unwrap();
    Some((out["seconds"].as_f64().unwrap(), ids))
}
