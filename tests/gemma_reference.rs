//! Gemma 3 270M (the larger backbone of the stage-3 scaling ablation) on our GGUF reader,
//! `SentencePiece` tokenizer and Gemma 3 forward, against Hugging Face transformers loading
//! the same file (`gguf_file=`): the same token ids on texts that exercise every rule of
//! the tokenizer, the same logits within 2e-3 — also past the 512-position sliding window
//! of the local layers, where a wrong window or `RoPE` base shows at once — and the same
//! greedy tokens, alone and in a left-padded batch.
//!
//! Needs the reference venv and `narrated models install gemma3-270m`, both set up by
//! `make test`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use narrated_model::lm::LanguageModel;
use narrated_weights::registry;
use serde_json::json;
use tch::Device;

fn gemma() -> std::path::PathBuf {
    registry::installed(&registry::default_cache_dir(), "gemma3-270m")
        .unwrap()
        .expect("Gemma 3 missing: run `narrated models install gemma3-270m` (make test does)")
        .dir
        .join(registry::GEMMA3_FILE)
}

fn worst(ours: &[f32], theirs: &[f32]) -> f32 {
    ours.iter()
        .zip(theirs)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max)
}

#[test]
fn gemma3_matches_transformers() {
    let path = gemma();
    let lm = LanguageModel::open(&path, Device::Cpu).unwrap();
    let prompt = lm.tokenizer.chat_prompt(
        "You answer in one short sentence.",
        "What is the capital of France?",
    );
    assert!(prompt.starts_with("<bos><start_of_turn>user\n"), "{prompt}");
    let ids = lm.tokenizer.encode(&prompt).unwrap();
    // A caption ends with the template's end of turn, or with `<eos>` for a base model.
    {
        use narrated_model::narrator::{CaptionEnd, prompt};
        let turn = prompt::end_id(&lm.tokenizer, CaptionEnd::Turn).unwrap();
        let eos = prompt::end_id(&lm.tokenizer, CaptionEnd::Eos).unwrap();
        assert_eq!(lm.tokenizer.decode(&[turn]).unwrap(), "", "a control token");
        assert_eq!((turn, eos), (106, 1));
        let target = prompt::target(&lm.tokenizer, "walking slowly", eos).unwrap();
        assert_eq!(target.last(), Some(&eos));
        assert_eq!(lm.tokenizer.decode(&target).unwrap(), "walking slowly");
    }
    // A long prompt: every local layer's window (512) is passed well before its end.
    let story = "The participant walks to the kitchen, opens the fridge, and pours a glass \
                 of milk; then she sits down, reads for a while, stands up and climbs the \
                 stairs. ";
    let long = format!("<bos>{}", story.repeat(24));
    let long_ids = lm.tokenizer.encode(&long).unwrap();
    assert!(long_ids.len() > 640, "{} tokens", long_ids.len());
    let texts = [
        "Describe walking, then sitting.  Twice:  café 日本 ",
        "  leading spaces,\ttabs\t\tand\n\n\nnewlines\n",
        "digits 12345 and 3.14159, emoji 🦆🏃‍♀️, symbols ∮ ≠ ½",
        "<start_of_turn>model\nopen-vocabulary narration<end_of_turn>",
        "ÀÉÎÕÜ ßſ ﬁ Ǆ — “quotes” ‘and’ «guillemets»",
        story,
    ];
    let last = long_ids.len() - 1;
    let positions = [0, ids.len() / 2, ids.len() - 1];
    let reference = common::run_reference(
        "lm_reference.py",
        &json!({"gguf": path, "prompt": prompt, "positions": positions,
                "texts": texts, "stop": false,
                "more": [{"prompt": long, "positions": [last]}]}),
    );
    let ref_ids: Vec<u32> = serde_json::from_value(reference["ids"].clone()).unwrap();
    assert_eq!(ids, ref_ids, "prompt token ids differ from transformers'");
    for (i, t) in texts.iter().enumerate() {
        let theirs: Vec<u32> = serde_json::from_value(reference["text_ids"][i].clone()).unwrap();
        assert_eq!(lm.tokenizer.encode(t).unwrap(), theirs, "text {i}: {t:?}");
        if !t.contains("<start_of_turn>") {
            assert_eq!(
                lm.tokenizer.decode(&theirs).unwrap(),
                *t,
                "decoding text {i}"
            );
        }
    }

    let logits = tch::no_grad(|| lm.model.forward_embeds(&lm.model.embed(&ids)));
    for p in positions {
        let ours: Vec<f32> = Vec::try_from(logits.get(0).get(p as i64)).unwrap();
        let theirs: Vec<f32> =
            serde_json::from_value(reference["logits"][p.to_string()].clone()).unwrap();
        let w = worst(&ours, &theirs);
        assert!(w < 2e-3, "position {p}: max |Δlogit| = {w}");
    }

    let greedy = lm.model.generate(&ids, 12, None);
    let ref_greedy: Vec<u32> = serde_json::from_value(reference["greedy"].clone()).unwrap();
    assert_eq!(greedy, ref_greedy, "{:?}", lm.tokenizer.decode(&greedy));

    // Left-padded batched decoding answers each prompt as alone.
    let other = lm.tokenizer.chat_prompt("Be brief.", "Name a fruit.");
    let other_ids = lm.tokenizer.encode(&other).unwrap();
    let alone = lm.model.generate(&other_ids, 12, None);
    let embeds = [&ids, &other_ids].map(|i| lm.model.embed(i).squeeze_dim(0));
    assert_eq!(lm.model.generate_batch(&embeds, 12, None), [greedy, alone]);

    // Past the window.
    let long_ref = &reference["more"][0];
    let ref_long: Vec<u32> = serde_json::from_value(long_ref["ids"].clone()).unwrap();
    assert_eq!(long_ids, ref_long);
    let h = tch::no_grad(|| {
        let h = lm.model.hidden(&lm.model.embed(&long_ids));
        lm.model.project(&h.get(0).get(last as i64))
    });
    let ours: Vec<f32> = Vec::try_from(h).unwrap();
    let theirs: Vec<f32> =
        serde_json::from_value(long_ref["logits"][last.to_string()].clone()).unwrap();
    let w = worst(&ours, &theirs);
    assert!(
        w < 2e-3,
        "position {last} of {}: max |Δlogit| = {w}",
        long_ids.len()
    );
}
