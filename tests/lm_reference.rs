//! The frozen language model: our GGUF reader, BPE tokenizer and llama forward on the
//! bundled `SmolLM2-135M-Instruct` (`Q4_1`), against Hugging Face transformers loading the
//! same file (`gguf_file=`) — same token ids, same logits within 2e-3 (both dequantize the
//! same blocks to f32; the difference is float summation order), same greedy answer — and
//! gradients reach input embeddings, never the frozen weights.
//!
//! Needs the reference venv and `narrated models install smollm2`, both set up by `make test`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use narrated_model::lm::LanguageModel;
use narrated_model::lm::precision::Precision;
use narrated_weights::registry;
use serde_json::json;
use tch::{Device, Kind};

fn smollm2() -> std::path::PathBuf {
    registry::installed(&registry::default_cache_dir(), "smollm2")
        .unwrap()
        .expect("SmolLM2 missing: run `narrated models install smollm2` (make test does)")
        .dir
        .join("SmolLM2-135M-Instruct.Q4_1.gguf")
}

#[test]
fn smollm2_matches_transformers_and_answers_fluently() {
    let path = smollm2();
    let lm = LanguageModel::open(&path, Device::Cpu).unwrap();
    let prompt = lm.tokenizer.chat_prompt(
        "You are a helpful AI assistant named SmolLM, trained by Hugging Face",
        "What is the capital of France?",
    );
    let ids = lm.tokenizer.encode(&prompt).unwrap();
    let last = ids.len() - 1;
    let positions = [0, ids.len() / 2, last];
    let reference = common::run_reference(
        "lm_reference.py",
        &json!({"gguf": path, "prompt": prompt, "positions": positions}),
    );
    let ref_ids: Vec<u32> = serde_json::from_value(reference["ids"].clone()).unwrap();
    assert_eq!(
        ids, ref_ids,
        "token ids differ from the Hugging Face tokenizer"
    );

    let logits = tch::no_grad(|| lm.model.forward_embeds(&lm.model.embed(&ids)));
    for p in positions {
        let ours: Vec<f32> = Vec::try_from(logits.get(0).get(p as i64)).unwrap();
        let theirs: Vec<f32> =
            serde_json::from_value(reference["logits"][p.to_string()].clone()).unwrap();
        let worst = ours
            .iter()
            .zip(&theirs)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        assert!(worst < 2e-3, "position {p}: max |Δlogit| = {worst}");
    }

    let greedy = lm.model.generate(&ids, 12, lm.tokenizer.eos);
    let ref_greedy: Vec<u32> = serde_json::from_value(reference["greedy"].clone()).unwrap();
    let ref_greedy: Vec<u32> = ref_greedy
        .into_iter()
        .take_while(|t| Some(*t) != lm.tokenizer.eos)
        .collect();
    assert_eq!(greedy, ref_greedy);
    let answer = lm.tokenizer.decode(&greedy).unwrap();
    assert!(answer.contains("Paris"), "{answer}");

    // bf16 products (`narrate --lm-precision bf16`): logits within a few percent of their
    // range of transformers' f32 ones, the same next token where it is not a near tie,
    // and the same answer.
    let bf16 = LanguageModel::open_with(&path, Device::Cpu, Precision::Bf16).unwrap();
    let logits16 = tch::no_grad(|| bf16.model.forward_embeds(&bf16.model.embed(&ids)));
    for p in positions {
        let ours: Vec<f32> = Vec::try_from(logits16.get(0).get(p as i64)).unwrap();
        let theirs: Vec<f32> =
            serde_json::from_value(reference["logits"][p.to_string()].clone()).unwrap();
        let range = theirs.iter().fold(0f32, |m, v| m.max(v.abs()));
        let worst = ours
            .iter()
            .zip(&theirs)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        assert!(
            worst < 0.05 * range,
            "bf16, position {p}: max |Δlogit| = {worst} of {range}"
        );
        let top = |v: &[f32]| (0..v.len()).max_by(|&a, &b| v[a].total_cmp(&v[b])).unwrap();
        let (t, o) = (top(&theirs), top(&ours));
        let mut sorted = theirs.clone();
        sorted.sort_by(|a, b| b.total_cmp(a));
        if sorted[0] - sorted[1] > 2.0 * worst {
            assert_eq!(o, t, "bf16, position {p}: another next token");
        }
    }
    let greedy16 = bf16.model.generate(&ids, 12, bf16.tokenizer.eos);
    assert_eq!(greedy16, greedy, "bf16 answers otherwise");

    // Left-padded batched decoding (stage 3 captions events in batches) answers each
    // prompt as it answers alone; the shorter prompt is padded by several positions.
    let other = lm
        .tokenizer
        .chat_prompt("You are a helpful assistant.", "Name a fruit.");
    let other_ids = lm.tokenizer.encode(&other).unwrap();
    assert_ne!(other_ids.len(), ids.len());
    let alone = lm.model.generate(&other_ids, 12, lm.tokenizer.eos);
    let embeds = [&ids, &other_ids].map(|i| lm.model.embed(i).squeeze_dim(0));
    let batched = lm.model.generate_batch(&embeds, 12, lm.tokenizer.eos);
    assert_eq!(batched, [greedy.clone(), alone]);

    // Gradients flow to the inputs (stage 3's sensor prompts), not into the frozen weights.
    let x = lm.model.embed(&ids).detach().set_requires_grad(true);
    let y = lm.model.forward_embeds(&x);
    y.select(1, last as i64)
        .logsumexp([-1], false)
        .sum(Kind::Float)
        .backward();
    let g = x.grad();
    assert!(g.defined() && g.abs().sum(Kind::Float).double_value(&[]) > 0.0);
    assert_eq!(g.isfinite().all().int64_value(&[]), 1);
}

/// The two prompt layouts on `SmolLM2`'s tokenizer: the same words around the semantic
/// tokens, and in `positions-first` everything an event's interval changes comes after
/// them, so a session's events share their whole start (with 15 positions, most of the
/// prompt).
#[test]
fn positions_first_moves_what_events_share_to_the_start() {
    use narrated_model::narrator::PromptLayout;
    use narrated_model::narrator::prompt::event;
    let lm = LanguageModel::open(&smollm2(), Device::Cpu).unwrap();
    let tok = &lm.tokenizer;
    let all: Vec<&str> = narrated_dataset::BodyPosition::ALL
        .iter()
        .map(|p| p.code())
        .collect();
    assert_eq!(all.len(), 15);
    let words = |p: &narrated_model::narrator::prompt::Prompt| {
        let text = format!(
            "{} {}",
            tok.decode(&p.before).unwrap(),
            tok.decode(&p.after).unwrap()
        );
        let mut w: Vec<String> = text
            .split(|c: char| !c.is_alphanumeric() && c != '_' && c != '.')
            .map(|w| w.trim_end_matches('.').to_lowercase())
            .filter(|w| !w.is_empty())
            .collect();
        w.sort();
        w
    };
    let paper = event(tok, PromptLayout::Paper, 12.44, 17.96, &all).unwrap();
    let first = event(tok, PromptLayout::PositionsFirst, 12.44, 17.96, &all).unwrap();
    assert_eq!(words(&first), words(&paper));
    let later = event(tok, PromptLayout::PositionsFirst, 1234.5, 1240.0, &all).unwrap();
    assert_eq!(
        later.before, first.before,
        "the interval is not in the shared start"
    );
    let fewer = event(tok, PromptLayout::PositionsFirst, 12.44, 17.96, &all[..2]).unwrap();
    assert_eq!(
        fewer.after, first.after,
        "the positions are not after the tokens"
    );
    assert!(
        first.after.len() * 3 < paper.after.len(),
        "per-event text: {} tokens against {}",
        first.after.len(),
        paper.after.len()
    );
}
