//! The plain-Rust BERT encoder and BERTScore against the official PyTorch stack
//! (transformers, sentence-transformers, `bert_score`) on the same all-MiniLM-L6-v2 weights.
//!
//! Needs the reference venv and the installed model, both set up by `make test`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use narrated_eval::metrics::bertscore::BertScorer;
use narrated_eval::text::{TextEncoder, cosine};
use narrated_weights::registry;
use serde_json::{Value, json};

fn run_reference(request: &Value) -> Value {
    common::run_reference("text_reference.py", request)
}

#[test]
fn encoder_and_bertscore_match_the_pytorch_reference() {
    let model = registry::installed(&registry::default_cache_dir(), "minilm")
        .unwrap()
        .expect("all-MiniLM-L6-v2 missing: run `narrated models install minilm` (make test does)");
    let encoder = TextEncoder::load(&model.dir).unwrap();
    let layer = encoder.num_layers();
    let sentences = [
        "picking up a cup from the table",
        "Now I'm getting a glass of water!",
        "The participant sits down on the sofa, then stands up again.",
        "Café déjà-vu: naïve résumé — 3.5 km/h",
        "wiping the counter with a cloth",
        "unaffable hyperventilating",
    ];
    let cands: Vec<&str> = vec![
        "picking up a cup",
        "walking to the kitchen",
        "sitting on the sofa",
        "drinking water slowly",
    ];
    let refs: Vec<Vec<&str>> = vec![
        vec!["grabbing the mug", "picking up a cup from the table"],
        vec!["strolling to the kitchen"],
        vec!["lying on the sofa", "resting on the couch"],
        vec!["sipping a glass of water", "drinking"],
    ];
    let reference = run_reference(&json!({
        "model": model.dir, "layer": layer, "sentences": sentences, "cands": cands, "refs": refs,
    }));

    let mut worst_hidden = 0.0f32;
    for (i, s) in sentences.iter().enumerate() {
        let ours = encoder.token_embeddings(s, layer).unwrap();
        let ids: Vec<u32> = serde_json::from_value(reference["ids"][i].clone()).unwrap();
        assert_eq!(ours.ids, ids, "tokenization of {s:?}");
        let hidden: Vec<f32> = serde_json::from_value(reference["hidden"][i].clone()).unwrap();
        assert_eq!(hidden.len(), ours.vectors.len());
        for (a, b) in ours.vectors.iter().zip(&hidden) {
            worst_hidden = worst_hidden.max((a - b).abs());
        }
        let st: Vec<f32> = serde_json::from_value(reference["st"][i].clone()).unwrap();
        let cos = cosine(&encoder.embed(s).unwrap(), &st);
        assert!(cos >= 0.9999, "sentence embedding of {s:?}: cosine {cos}");
    }
    assert!(
        worst_hidden < 1e-4,
        "hidden states differ by {worst_hidden}"
    );

    for (key, idf) in [("bertscore", false), ("bertscore_idf", true)] {
        let all_refs: Vec<String> = refs.iter().flatten().map(|s| (*s).to_owned()).collect();
        let mut scorer =
            BertScorer::new(&encoder, layer, idf.then_some(all_refs.as_slice()), None).unwrap();
        for (i, c) in cands.iter().enumerate() {
            let r: Vec<String> = refs[i].iter().map(|s| (*s).to_owned()).collect();
            let ours = scorer.score(c, &r).unwrap();
            for (name, value) in [("P", ours.p), ("R", ours.r), ("F", ours.f)] {
                let want = reference[key][name][i].as_f64().unwrap();
                assert!(
                    (value - want).abs() < 1e-5,
                    "{key} {name} of {c:?}: {value} vs {want}"
                );
            }
        }
    }
}
