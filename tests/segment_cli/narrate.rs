//! Stage 3 on the segmenter test's sessions: `narrated train narrator --quick` on the
//! same tokens and split, then `narrated narrate --sessions` (the test subject only)
//! over the trained segmenter and narrator — the same events as `narrated segment`, each
//! with a caption and a class of the taxonomy, in the output folder and in the store's
//! `predictions.arrow`, which the annotation UI opens as its `model` tier.

use super::common::{python, run, run_ok};
use super::{POSITIONS, inputs, json, s, stage_args};
use std::path::Path;

fn lines(path: &Path) -> Vec<serde_json::Value> {
    fs_err::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// The tokens, positions and session (the test subject) every narrate call here reads.
fn select(tokens: &Path) -> [&str; 6] {
    [
        "--tokens",
        s(tokens),
        "--positions",
        POSITIONS,
        "--sessions",
        "P03_s1",
    ]
}

/// `narrated train narrator --quick` for one epoch, with two passes of the alignment
/// objective first and its term beside the caption loss (so that `narrate` below reads a
/// run whose weights hold the alignment head it never builds), and two captions recalled
/// into each prompt (so that `narrate` reads the run's memory); returns the run folder.
fn train_quick(dir: &Path, tokens: &Path, shards: &Path) -> std::path::PathBuf {
    let cap = dir.join("cap");
    let mut args = stage_args("narrator", tokens, shards, &cap);
    args.extend([
        "--epochs",
        "1",
        "--align-epochs",
        "2",
        "--align-weight",
        "0.5",
        "--recall",
        "2",
    ]);
    let train = run_ok(&args);
    assert!(train.contains("BERTScore-F1"), "{train}");
    assert!(
        train.contains("the alignment head's nearest training caption"),
        "{train}"
    );
    let report = json(&cap.join("report.json"));
    let passes = lines(&cap.join("align.jsonl"));
    assert_eq!(passes.len(), 2, "one line a pass");
    let metrics = lines(&cap.join("metrics.jsonl"));
    assert!(metrics[0]["align_loss"].as_f64().unwrap().is_finite());
    for part in report["align"].as_array().unwrap() {
        let accuracy = part["class_accuracy"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&accuracy), "{report}");
        assert!(part["closed_set"]["macro_f1_present"].as_f64().is_some());
    }
    assert!(
        train.contains("the nearest training event's caption"),
        "{train}"
    );
    let memory = json(&cap.join("memory.json"));
    let entries = memory["entries"].as_array().unwrap();
    assert!(!entries.is_empty(), "{memory}");
    assert!(
        entries.iter().all(|e| e["participant"] != "P03"),
        "the memory is the training part's"
    );
    for part in ["validation", "test"] {
        let nearest = &report[part]["nearest"];
        let f1 = nearest["closed_set"]["macro_f1_present"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&f1), "{report}");
        assert_eq!(nearest["events"], report[part]["events"]);
    }
    let f1 = report["test"]["bertscore_f1"].as_f64().unwrap();
    assert!(f1.is_finite() && f1.abs() <= 1.0, "{report}");
    assert_eq!(
        report["test"]["events"].as_u64().unwrap(),
        8,
        "the quick report's cap"
    );
    // Retrieval against the test subject's candidate pool: every test event whose
    // description is in the pool is a query, and the ranks are scores in [0, 1].
    let r = &report["test"]["retrieval"];
    assert!(r["pool_size"].as_u64().unwrap() > 0, "{report}");
    assert_eq!(
        r["n_queries"].as_u64().unwrap() + r["n_excluded"].as_u64().unwrap(),
        8
    );
    for m in ["hit_at_1", "hit_at_5", "mrr", "ndcg_at_5"] {
        let v = r[m].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&v), "{m} {v}");
    }
    assert!(r["hit_at_5"].as_f64() >= r["hit_at_1"].as_f64());
    let config = json(&cap.join("config.json"));
    assert_eq!(config["lm_width"], 576, "SmolLM2-135M's width");
    for line in lines(&cap.join("captions.jsonl")) {
        assert_eq!(
            line["session"], "P03_s1",
            "test captions are the test subject's"
        );
        assert!(!line["references"].as_array().unwrap().is_empty());
    }

    cap
}

/// `narrated eval tokens` on the quick run's tokens, export, split, positions and report
/// events (8) gives the run's own token-probe and nearest-caption figures, with no LM and
/// no training; with no events named it scores every event of each part.
fn check_token_evidence(dir: &Path, cap: &Path, tokens: &Path, shards: &Path) {
    let results = dir.join("evidence.json");
    let args = |more: &[&'static str]| -> Vec<&str> {
        [
            &["eval", "tokens"][..],
            &inputs(tokens, shards),
            &["--json"],
            more,
        ]
        .concat()
    };
    let mut eight = args(&["--events", "8", "--consensus", "1,4", "--results"]);
    eight.push(s(&results));
    let evidence: serde_json::Value = serde_json::from_str(&run_ok(&eight)).unwrap();
    let report = json(&cap.join("report.json"));
    let memory = json(&cap.join("memory.json"));
    assert_eq!(
        evidence["training_events"].as_u64().unwrap(),
        memory["entries"].as_array().unwrap().len() as u64,
        "the probe's fit and the memory are the training part's events"
    );
    for part in ["validation", "test"] {
        let (ours, run) = (&evidence[part], &report[part]);
        assert_eq!(ours["events"], run["events"], "{part}");
        assert_eq!(ours["token_probe"], run["token_probe"], "{part}");
        // The consensus of one neighbour is the nearest caption.
        let (one, four) = (&ours["consensus"][0], &ours["consensus"][1]);
        assert_eq!((&one["k"], &four["k"]), (&1.into(), &4.into()), "{part}");
        assert_eq!(four["scores"]["events"], ours["events"], "{part}");
        for key in ["events", "bertscore_f1", "exact", "distinct", "closed_set"] {
            assert_eq!(ours["nearest"][key], run["nearest"][key], "{part} {key}");
            assert_eq!(one["scores"][key], ours["nearest"][key], "{part} {key}");
        }
    }
    let file = json(&results);
    assert_eq!(file["task"], "tokens");
    for key in ["probe_macro_f1_present", "consensus4_macro_f1_present"] {
        let f1 = file["metrics"][key].as_f64().unwrap();
        assert!((0.0..=100.0).contains(&f1), "{key}: {file}");
    }
    let every: serde_json::Value =
        serde_json::from_str(&run_ok(&args(&["--consensus", "0"]))).unwrap();
    for part in ["validation", "test"] {
        let n = every[part]["events"].as_u64().unwrap();
        assert!(n >= 8, "every {part} event, at least the report's 8: {n}");
        assert_eq!(every[part]["nearest"]["events"].as_u64().unwrap(), n);
        assert!(
            every[part].get("consensus").is_none(),
            "--consensus 0: none"
        );
    }
}

/// Trains a quick narrator and narrates the test subject; `pred` is `narrated segment`'s
/// output of the same segmenter and tokens.
pub fn check_narrate(dir: &Path, seg: &Path, tokens: &Path, shards: &Path, pred: &Path) {
    let cap = train_quick(dir, tokens, shards);
    check_token_evidence(dir, &cap, tokens, shards);
    let narrated = dir.join("narrated");
    let store = dir.join("store");
    let args: Vec<&str> = [
        &["narrate", "--segmenter", s(seg), "--narrator", s(&cap)][..],
        &select(tokens),
        &["--out", s(&narrated), "--store", s(&store)],
    ]
    .concat();
    // A session the tokens do not hold is named, with those they do.
    let mut unknown = args.clone();
    unknown.extend(["--sessions", "P09_s1"]);
    let o = run(&unknown);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("no session `P09_s1`") && err.contains("P03_s1"),
        "{err}"
    );
    // Another file as the LM is refused, and nothing is written.
    let foreign = tokens.join("tokens.arrow");
    let mut wrong_lm = args.clone();
    wrong_lm.extend(["--lm", s(&foreign)]);
    let o = run(&wrong_lm);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("not the language model"),
        "{err}"
    );
    assert!(!narrated.exists());
    // A run trained to recall cannot narrate without its memory.
    let memory = cap.join("memory.json");
    let aside = dir.join("memory.json");
    fs_err::rename(&memory, &aside).unwrap();
    let o = run(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("memory.json"), "{err}");
    assert!(!narrated.exists());
    fs_err::rename(&aside, &memory).unwrap();

    run_ok(&args);
    let written: Vec<String> = fs_err::read_dir(&narrated)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "jsonl"))
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(written, ["P03_s1.jsonl"], "--sessions narrates only those");
    let taxonomy = narrated_dataset::Taxonomy::default_v1();
    let ours = lines(&narrated.join("P03_s1.jsonl"));
    let segmented = lines(&pred.join("P03_s1.jsonl"));
    assert_eq!(ours.len(), segmented.len(), "one caption per event");
    assert!(!ours.is_empty());
    for (n, p) in ours.iter().zip(&segmented) {
        for field in ["session", "start", "end", "score", "window"] {
            assert_eq!(n[field], p[field], "{field}");
        }
        let caption = n["caption"].as_str().unwrap();
        let key = n["class_key"].as_str().unwrap();
        assert!(taxonomy.id_of(key).is_some(), "{key} is a class");
        if n["class_from"] == "rules" {
            let m = taxonomy.map_narration(caption);
            assert_eq!(taxonomy.class(m.class_id).unwrap().key, key, "{caption}");
        } else {
            assert!(taxonomy.map_narration(caption).needs_review, "{caption}");
        }
    }
    let read: serde_json::Value =
        serde_json::from_str(&python("read_store.py", &[s(&store.join("P03_s1"))], "")).unwrap();
    let col = |name: &str| {
        read["predictions.arrow"]["columns"][name]
            .as_array()
            .unwrap()
            .clone()
    };
    let (captions, classes) = (col("caption"), col("class_key"));
    assert_eq!(captions.len(), ours.len());
    for (i, n) in ours.iter().enumerate() {
        assert_eq!(captions[i], n["caption"]);
        assert_eq!(classes[i], n["class_key"]);
    }
    check_decodings(dir, (seg, &cap), tokens, &narrated, &ours);
    check_given(dir, &cap, tokens, pred, &ours);
    check_ground_truth(dir, &cap, tokens, shards);
    check_recordings(dir, seg, &cap, &ours);
    check_joint(dir, seg, &cap, tokens, shards);
    check_hand(dir, seg, tokens, shards);
}

/// The handedness gate (`--recall-hand`): the arm activity finds the simulator's
/// left-handed participant (P01 in this set) and no other; a quick narrator trained with
/// the gate swaps the arms of exactly P01's memory entries, `eval tokens --recall-hand`
/// reproduces its nearest captions, and `narrate --tokens` is refused without the export
/// the gate reads, then runs with it.
fn check_hand(dir: &Path, seg: &Path, tokens: &Path, shards: &Path) {
    let activity = narrated_model::narrator::hand::arm_activity(shards).unwrap();
    let sessions: Vec<&String> = activity.keys().collect();
    assert_eq!(
        sessions,
        ["P01_s1", "P02_s1", "P03_s1"],
        "every session has arms"
    );
    for (session, a) in &activity {
        let truth = json(&dir.join("raw").join(session).join("truth.json"));
        let right = truth["participant"]["right_handed"].as_bool().unwrap();
        assert_eq!(a.left_dominant(), !right, "{session}: {a:?}");
        assert_eq!(a.pairs, 3, "{session}: upper arm, forearm and wrist");
    }

    let cap = dir.join("cap-hand");
    let mut args = stage_args("narrator", tokens, shards, &cap);
    args.extend(["--epochs", "1", "--recall", "2", "--recall-hand"]);
    run_ok(&args);
    let memory = json(&cap.join("memory.json"));
    assert_eq!(memory["hand"], true, "{memory}");
    for e in memory["entries"].as_array().unwrap() {
        let swapped = e.get("arms_swapped").is_some_and(|v| v == true);
        assert_eq!(swapped, e["participant"] == "P01", "{e}");
    }
    let report = json(&cap.join("report.json"));
    let evidence: serde_json::Value = serde_json::from_str(&run_ok(
        &[
            &["eval", "tokens"][..],
            &super::inputs(tokens, shards),
            &[
                "--json",
                "--events",
                "8",
                "--consensus",
                "0",
                "--recall-hand",
            ],
        ]
        .concat(),
    ))
    .unwrap();
    assert_eq!(evidence["arms_swapped"], serde_json::json!(["P01_s1"]));
    for part in ["validation", "test"] {
        for key in ["events", "bertscore_f1", "exact", "closed_set"] {
            assert_eq!(
                evidence[part]["nearest"][key], report[part]["nearest"][key],
                "{part} {key}"
            );
        }
    }

    let narrated = dir.join("narrated-hand");
    let args: Vec<&str> = [
        &["narrate", "--segmenter", s(seg), "--narrator", s(&cap)][..],
        &select(tokens),
        &["--out", s(&narrated)],
    ]
    .concat();
    let o = run(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("--recall-hand") && err.contains("--data"),
        "{err}"
    );
    assert!(!narrated.exists(), "nothing written on refusal");
    let mut with = args.clone();
    with.extend(["--data", s(shards)]);
    run_ok(&with);
    assert!(!lines(&narrated.join("P03_s1.jsonl")).is_empty());
}

/// The same narration with `--draft 0` (the recalled captions as drafts change the
/// forwards, not the timeline) and with `--decoding rerank` (the same events, each
/// captioned with one of the memory's captions); `narrated` is the default's output.
fn check_decodings(
    dir: &Path,
    (seg, cap): (&Path, &Path),
    tokens: &Path,
    narrated: &Path,
    ours: &[serde_json::Value],
) {
    // The recalled captions as drafts change the forwards, not the timeline.
    let plain = dir.join("narrated-draft0");
    run_ok(
        &[
            &["narrate", "--segmenter", s(seg), "--narrator", s(cap)][..],
            &select(tokens),
            &["--draft", "0", "--out", s(&plain)],
        ]
        .concat(),
    );
    assert_eq!(lines(&plain.join("P03_s1.jsonl")), ours, "--draft 0");
    // The LM's products in bf16: the same events (stage 2 does not use the LM), each
    // captioned, and the summary says so; the default's summary does not mention it.
    let bf16 = dir.join("narrated-bf16");
    run_ok(
        &[
            &["narrate", "--segmenter", s(seg), "--narrator", s(cap)][..],
            &select(tokens),
            &["--lm-precision", "bf16", "--out", s(&bf16)],
        ]
        .concat(),
    );
    assert_eq!(json(&bf16.join("summary.json"))["lm_precision"], "bf16");
    assert!(
        json(&narrated.join("summary.json"))
            .get("lm_precision")
            .is_none()
    );
    let rounded = lines(&bf16.join("P03_s1.jsonl"));
    assert_eq!(rounded.len(), ours.len());
    for (r, g) in rounded.iter().zip(ours) {
        assert_eq!(
            (&r["start"], &r["end"], &r["score"]),
            (&g["start"], &g["end"], &g["score"])
        );
        assert!(
            r["caption"].is_string() && r["class_key"].is_string(),
            "{r}"
        );
    }
    let o = run(&[
        &["narrate", "--segmenter", s(seg), "--narrator", s(cap)][..],
        &select(tokens),
        &[
            "--lm-precision",
            "f16",
            "--out",
            s(&dir.join("narrated-f16")),
        ],
    ]
    .concat());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("expected f32 or bf16"),
        "{err}"
    );
    assert!(!dir.join("narrated-f16").exists());
    // Reranked: the same events, each captioned with one of the memory's captions.
    let reranked = dir.join("narrated-rerank");
    run_ok(
        &[
            &["narrate", "--segmenter", s(seg), "--narrator", s(cap)][..],
            &select(tokens),
            &["--decoding", "rerank", "--out", s(&reranked)],
        ]
        .concat(),
    );
    assert_eq!(json(&reranked.join("summary.json"))["decoding"], "rerank");
    assert_eq!(json(&narrated.join("summary.json"))["decoding"], "greedy");
    let said: Vec<serde_json::Value> = json(&cap.join("memory.json"))["entries"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["caption"].clone())
        .collect();
    let picked = lines(&reranked.join("P03_s1.jsonl"));
    assert_eq!(picked.len(), ours.len());
    for (r, g) in picked.iter().zip(ours) {
        assert_eq!(r["start"], g["start"]);
        assert!(said.contains(&r["caption"]), "{r} is not a memory caption");
    }
}

/// `--intervals FILE` with no segmenter: the segmenter's own timeline given as a file (and
/// a line of a session not narrated, left out) gets the same captions; a file of other
/// sessions only is refused.
fn check_given(dir: &Path, cap: &Path, tokens: &Path, pred: &Path, ours: &[serde_json::Value]) {
    let file = dir.join("given.jsonl");
    let mut body = fs_err::read_to_string(pred.join("P03_s1.jsonl")).unwrap();
    body.push_str("{\"session\":\"P09_s1\",\"start\":0,\"end\":4}\n");
    fs_err::write(&file, body).unwrap();
    let given = dir.join("narrated-given");
    let args = |file: &Path, out: &Path| -> Vec<String> {
        [
            &["narrate", "--narrator", s(cap), "--intervals", s(file)][..],
            &select(tokens),
            &["--out", s(out)],
        ]
        .concat()
        .into_iter()
        .map(str::to_owned)
        .collect()
    };
    let a = args(&file, &given);
    let o = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("1 intervals of sessions not narrated left out (P09_s1)"),
        "{err}"
    );
    let captioned = lines(&given.join("P03_s1.jsonl"));
    assert_eq!(captioned.len(), ours.len());
    for (g, n) in captioned.iter().zip(ours) {
        for field in ["start", "end", "score", "caption", "class_key"] {
            assert_eq!(g[field], n[field], "{field}");
        }
        assert_eq!(g["identity"], serde_json::json!([]));
    }
    let summary = json(&given.join("summary.json"));
    assert!(
        summary["segmenter"].is_null() && summary["threshold"].is_null(),
        "{summary}"
    );
    assert_eq!(summary["intervals"], s(&file));
    let other = dir.join("other.jsonl");
    fs_err::write(&other, "{\"session\":\"P09_s1\",\"start\":0,\"end\":4}\n").unwrap();
    let a = args(&other, &dir.join("narrated-other"));
    let o = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("no interval of a narrated session (P03_s1)"),
        "{err}"
    );
    assert!(!dir.join("narrated-other").exists());
}

/// Dense captioning's ground-truth protocol end to end: the store's intervals exported as
/// the evaluation's timeline (the same spans as an independent reading of the export),
/// captioned with `--intervals`, and the narrated lines scored by `eval captions` and
/// `eval classes` as they are — every event matched to its own interval.
fn check_ground_truth(dir: &Path, cap: &Path, tokens: &Path, shards: &Path) {
    let timeline = dir.join("timeline.jsonl");
    run_ok(&[
        "annotations",
        "export",
        s(&dir.join("store").join("P03_s1")),
        "--format",
        "timeline",
        "--out",
        s(&timeline),
    ]);
    let gt = lines(&timeline);
    let span = |l: &serde_json::Value| {
        (
            l["session"].as_str().unwrap().to_owned(),
            l["start"].as_f64().unwrap(),
            l["end"].as_f64().unwrap(),
        )
    };
    let independent: Vec<serde_json::Value> = python("intervals_gt.py", &[s(shards), "P03_s1"], "")
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let (mut ours, mut theirs): (Vec<_>, Vec<_>) = (
        gt.iter().map(span).collect(),
        independent.iter().map(span).collect(),
    );
    ours.sort_by(|a, b| a.partial_cmp(b).unwrap());
    theirs.sort_by(|a, b| a.partial_cmp(b).unwrap());
    assert_eq!(ours, theirs, "the store's intervals are the export's");
    assert!(
        gt.iter()
            .all(|l| !l["references"].as_array().unwrap().is_empty())
    );
    let narrated = dir.join("narrated-gt");
    run_ok(
        &[
            &["narrate", "--narrator", s(cap), "--intervals", s(&timeline)][..],
            &select(tokens),
            &["--out", s(&narrated)],
        ]
        .concat(),
    );
    let pred = narrated.join("P03_s1.jsonl");
    assert_eq!(
        lines(&pred).len(),
        gt.len(),
        "one caption per given interval"
    );
    let eval = |task: &str| -> serde_json::Value {
        let args = [
            "eval",
            task,
            "--gt",
            s(&timeline),
            "--pred",
            s(&pred),
            "--json",
        ];
        serde_json::from_str(&run_ok(&args)).unwrap()
    };
    let scored = eval("captions");
    assert_eq!(
        scored["n_matched"].as_u64(),
        Some(gt.len() as u64),
        "{scored}"
    );
    let f1 = scored["bertscore"]["f1"].as_f64().unwrap();
    assert!(f1.is_finite() && f1.abs() <= 1.0, "{scored}");
    // And their classes, by span, every interval with its own caption's class.
    let classes = eval("classes");
    assert_eq!(
        classes["all"]["n"].as_u64(),
        Some(gt.len() as u64),
        "{classes}"
    );
    assert_eq!(classes["matching"]["unmatched_pred"], 0, "{classes}");
}

/// `narrated train narrator --joint RUN` trains both stages from that segmenter: the
/// run holds its own segmenter run folder (`narrated segment` reads it), whose weights
/// moved away from the start, and `narrated narrate --model` captions exactly the events
/// that segmenter finds. A narrator trained alone is no `--model`.
fn check_joint(dir: &Path, seg: &Path, cap: &Path, tokens: &Path, shards: &Path) {
    let model = dir.join("joint");
    let mut args = stage_args("narrator", tokens, shards, &model);
    args.extend([
        "--epochs",
        "1",
        "--held-out",
        "walk,sit,jump",
        "--joint",
        s(seg),
    ]);
    let text = run_ok(&args);
    assert!(text.contains("stage 2 (trained jointly"), "{text}");
    assert!(text.contains("held-out classes walk, sit, jump"), "{text}");
    let config = json(&model.join("config.json"));
    assert_eq!(config["joint"]["from"], s(seg), "{config}");
    assert_eq!(config["joint"]["caption_weight"], 1.0);
    let metrics = lines(&model.join("metrics.jsonl"));
    let detection = metrics[0]["detection_loss"].as_f64().unwrap();
    assert!(detection.is_finite() && detection > 0.0, "{metrics:?}");
    assert!(metrics[0]["val_map"].as_f64().is_some());
    let report = json(&model.join("report.json"));
    assert_eq!(
        config["held_out"],
        serde_json::json!(["walk", "sit", "jump"])
    );
    let held = &report["test"]["closed_set"]["held_out"];
    let n = held["events"].as_u64().unwrap();
    let accuracy = held["accuracy"].as_f64().unwrap();
    assert!(n > 0 && (0.0..=1.0).contains(&accuracy), "{held}");
    // The validation part has no held-out figures: its intervals of those classes went.
    assert!(
        report["validation"]["closed_set"]["held_out"].is_null(),
        "{report}"
    );
    let inner = model.join("segmenter");
    assert_eq!(
        report["segmenter"]["threshold"],
        json(&inner.join("report.json"))["threshold"]
    );
    assert_ne!(
        fs_err::read(inner.join("model.safetensors")).unwrap(),
        fs_err::read(seg.join("model.safetensors")).unwrap(),
        "the segmenter trained on"
    );

    let (pred, narrated) = (dir.join("joint-pred"), dir.join("joint-narrated"));
    let select = select(tokens);
    run_ok(
        &[
            &["segment", "--model", s(&inner)],
            &select[..],
            &["--out", s(&pred)],
        ]
        .concat(),
    );
    run_ok(
        &[
            &["narrate", "--model", s(&model)],
            &select[..],
            &["--out", s(&narrated)],
        ]
        .concat(),
    );
    let ours = lines(&narrated.join("P03_s1.jsonl"));
    let segmented = lines(&pred.join("P03_s1.jsonl"));
    assert_eq!(ours.len(), segmented.len(), "one caption per event");
    for (n, p) in ours.iter().zip(&segmented) {
        for field in ["start", "end", "score"] {
            assert_eq!(n[field], p[field], "{field}");
        }
        assert!(n["caption"].is_string());
    }
    let o = run(&[
        &["narrate", "--model", s(cap)],
        &select[..],
        &["--out", s(&dir.join("n3"))],
    ]
    .concat());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("not --joint"), "{err}");
}

/// `narrated narrate RECORDING…` on the test subject, from its store folder and from its
/// raw folder (ingested into a new store): the narrator's tokenizer makes the tokens
/// inside, and the timeline is the one `--tokens` gave (`ours`).
fn check_recordings(dir: &Path, seg: &Path, cap: &Path, ours: &[serde_json::Value]) {
    let models = [
        "--segmenter",
        s(seg),
        "--narrator",
        s(cap),
        "--positions",
        POSITIONS,
    ];
    let raw = dir.join("raw/P03_s1");
    let o = run(&[&["narrate", s(&raw)], &models[..]].concat());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("a raw recording") && err.contains("--store"),
        "{err}"
    );
    let same = |out: &Path| {
        let theirs = lines(&out.join("P03_s1.jsonl"));
        assert_eq!(theirs.len(), ours.len());
        for (a, b) in theirs.iter().zip(ours) {
            for field in ["start", "end", "score", "caption", "class_key"] {
                assert_eq!(a[field], b[field], "{field}");
            }
        }
        let summary = json(&out.join("summary.json"));
        assert!(summary["tokens"].is_null(), "{summary}");
    };
    let from_store = dir.join("narrated-store");
    let session = dir.join("store/P03_s1");
    run_ok(
        &[
            &["narrate", s(&session), "--out", s(&from_store)],
            &models[..],
        ]
        .concat(),
    );
    same(&from_store);

    let (store2, from_raw) = (dir.join("store2"), dir.join("narrated-raw"));
    let args = [
        "narrate",
        s(&raw),
        "--store",
        s(&store2),
        "--out",
        s(&from_raw),
    ];
    run_ok(&[&args[..], &models[..]].concat());
    same(&from_raw);
    opens_as_a_tier(&store2.join("P03_s1"), ours);
}

/// The narrated session opens in the annotation UI with the timeline as its `model`
/// tier: every event, its caption and class, drawn on the screen.
fn opens_as_a_tier(session: &Path, ours: &[serde_json::Value]) {
    use ratatui::{Terminal, backend::TestBackend};
    let taxonomy = narrated_dataset::Taxonomy::default_v1();
    let mut app = narrated_annotate::tui::load(session, "reviewer", taxonomy).unwrap();
    let rows = &app.proposals().expect("predictions.arrow is read").rows;
    assert_eq!(rows.len(), ours.len());
    for (p, n) in rows.iter().zip(ours) {
        assert_eq!(p.caption.as_deref(), n["caption"].as_str());
        assert_eq!(p.class_key.as_deref(), n["class_key"].as_str());
    }
    let mut t = Terminal::new(TestBackend::new(120, 20)).unwrap();
    t.draw(|f| narrated_annotate::tui::draw::draw(f, &mut app))
        .unwrap();
    let buf = t.backend().buffer().clone();
    let screen: Vec<String> = (0..buf.area.height)
        .map(|y| (0..buf.area.width).map(|x| buf[(x, y)].symbol()).collect())
        .collect();
    let tier = screen.iter().find(|l| l.starts_with("model")).unwrap();
    assert!(
        tier.contains('['),
        "no proposal drawn:\n{}",
        screen.join("\n")
    );
}
