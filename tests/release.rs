//! `narrated release` end to end: a withdrawn participant appears nowhere, ids are
//! pseudonyms, pyarrow / DuckDB / mlcroissant read the release, candidate pools match an
//! independent recomputation, builds are byte-identical, verify catches a flipped byte and
//! a leaking split, and a private build carries media only for consenting participants.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::{python, run, run_ok};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn all_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in fs_err::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(all_files(&p));
        } else {
            out.push(p);
        }
    }
    out.sort();
    out
}

#[test]
#[allow(clippy::too_many_lines)] // one pipeline, then every property of the release
fn releases_are_private_checksummed_and_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    let (raw, store, shards) = (
        dir.path().join("raw"),
        dir.path().join("store"),
        dir.path().join("shards"),
    );
    let printed = common::simulate(
        &raw,
        &[
            "--participants",
            "3",
            "--minutes",
            "0.5",
            "--positions",
            "pelvis,wrist_r,thigh_l",
            "--no-video",
            "--no-audio",
        ],
    );
    let sessions: Vec<String> = printed.lines().map(str::to_owned).collect();
    // The lab records that participant 2 withdrew consent.
    let toml_path = raw.join("P02_s1/session.toml");
    let text = fs_err::read_to_string(&toml_path).unwrap();
    fs_err::write(
        &toml_path,
        text.replace("withdrawn = false", "withdrawn = true"),
    )
    .unwrap();
    // The lab's media folder (recorder sound per session) for the private build.
    let media_dir = dir.path().join("media");
    for s in &sessions {
        let d = media_dir.join(Path::new(s).file_name().unwrap());
        fs_err::create_dir_all(&d).unwrap();
        fs_err::write(d.join("audio.wav"), b"RIFF-test-audio").unwrap();
        fs_err::write(d.join("notes.txt"), b"not media").unwrap();
    }
    let mut args = vec!["ingest".to_owned()];
    args.extend(sessions.iter().cloned());
    args.extend(["--out".into(), store.display().to_string()]);
    run_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    // The simulator's script stands in for the experts' intervals.
    for s in &sessions {
        let id = Path::new(s).file_name().unwrap().to_str().unwrap();
        run_ok(&[
            "annotations",
            "import",
            "--format",
            "truth",
            store.join(id).to_str().unwrap(),
            Path::new(s).join("truth.json").to_str().unwrap(),
        ]);
    }
    run_ok(&[
        "export",
        store.to_str().unwrap(),
        "--out",
        shards.to_str().unwrap(),
    ]);

    let key = dir.path().join("lab/release.key");
    fs_err::create_dir_all(key.parent().unwrap()).unwrap();
    let release = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "release",
            shards.to_str().unwrap(),
            "--version",
            "1.0.0",
            "--date",
            "2026-12-01",
            "--out",
            out.to_str().unwrap(),
            "--pseudonym-key",
            key.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        run_ok(&args)
    };
    let (a, b) = (dir.path().join("rel-a"), dir.path().join("rel-b"));
    let text = release(&a, &[]);
    assert!(
        text.contains("2 sessions")
            && text.contains("xs (2 folds)")
            && text.contains("excluded 1 sessions: participant withdrew consent"),
        "{text}"
    );
    release(&b, &[]);
    let (fa, fb) = (all_files(&a), all_files(&b));
    // 7 tables, 4 split files, card, croissant, report, manifest.
    assert_eq!(fa.len(), 15, "{fa:?}");
    for (x, y) in fa.iter().zip(&fb) {
        assert_eq!(
            fs_err::read(x).unwrap(),
            fs_err::read(y).unwrap(),
            "{} differs between builds",
            x.display()
        );
    }
    // No original id anywhere, and the withdrawn participant's data is gone.
    let no_ids = |files: &[PathBuf]| {
        for f in files {
            let bytes = fs_err::read(f).unwrap();
            for id in ["P01_s1", "P02_s1", "P03_s1", "\"P02\"", "P02\0"] {
                assert!(
                    !bytes.windows(id.len()).any(|w| w == id.as_bytes()),
                    "{id} found in {}",
                    f.display()
                );
            }
        }
    };
    no_ids(&fa);

    // pyarrow, DuckDB and mlcroissant see the same release.
    let read: Value =
        serde_json::from_str(&python("check_release.py", &[a.to_str().unwrap()], "")).unwrap();
    let tables = &read["tables"];
    assert_eq!(tables["sessions"]["rows"], 2);
    assert!(
        read["participants"].as_array().unwrap().iter().all(|p| p
            .as_str()
            .unwrap()
            .starts_with('p')
            && p.as_str().unwrap().len() == 11)
    );
    assert!(
        !tables["sessions"]["columns"]
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c == "provenance" || c == "consent_withdrawn")
    );
    let imu_rows = |s: &str| {
        narrated_dataset::SessionDir::open(&store.join(s))
            .unwrap()
            .read_imu()
            .unwrap()
            .t_ns
            .len() as u64
    };
    let kept_rows = imu_rows("P01_s1") + imu_rows("P03_s1");
    assert_eq!(tables["imu"]["rows"].as_u64().unwrap(), kept_rows);
    let by_duckdb: u64 = read["duckdb_imu_rows"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(by_duckdb, kept_rows);
    // Hugging Face `datasets` loads every config of the card: one split, `train`, with the
    // table's rows (the card used to declare `split: all`, which `datasets` refuses).
    let hf = read["hf"].as_object().unwrap();
    let with_rows = tables
        .as_object()
        .unwrap()
        .values()
        .filter(|t| t["rows"] != 0);
    assert_eq!(hf.len(), with_rows.count(), "{hf:?}");
    for (config, splits) in hf {
        assert_eq!(
            splits,
            &serde_json::json!({ "train": tables[config]["rows"] }),
            "{config}"
        );
    }
    assert_eq!(read["croissant_issues"], serde_json::json!([]));
    assert_eq!(read["croissant_warnings"], serde_json::json!([]));
    assert_eq!(
        read["croissant_record_sets"],
        serde_json::json!([
            "imu",
            "intervals",
            "sessions",
            "synonyms",
            "taxonomy",
            "transcript",
            "weak_labels"
        ])
    );
    assert_eq!(read["croissant_sessions"].as_array().unwrap().len(), 2);
    // Instance counts: the taxonomy table counts the released intervals by class.
    let counted: u64 = read["croissant_taxonomy"]
        .as_array()
        .unwrap()
        .iter()
        .map(|kv| kv[1].as_u64().unwrap())
        .sum();
    assert_eq!(counted, tables["intervals"]["rows"].as_u64().unwrap());
    assert_eq!(read["pools_match"], true);
    assert!(
        read["pool_sizes"]
            .as_array()
            .unwrap()
            .iter()
            .all(|n| n.as_u64().unwrap() >= 5),
        "{}",
        read["pool_sizes"]
    );
    let card = fs_err::read_to_string(a.join("README.md")).unwrap();
    assert!(
        card.starts_with("---\n")
            && card.contains("config_name: taxonomy")
            && card.contains("path: data/imu/train-*.parquet")
            && card.contains("splits/xsp.json")
            && !card.contains("PRIVATE")
    );
    // Held-out classes: nothing of walk/sit/jump left to train on, only those to test.
    let held: Value = serde_json::from_str(
        &fs_err::read_to_string(a.join("splits/held_out_classes.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        held["held_out_classes"],
        serde_json::json!(["walk", "sit", "jump"])
    );
    for f in held["folds"].as_array().unwrap() {
        assert!(f["train_intervals_removed"].as_u64().unwrap() > 0);
        assert!(f["test_intervals"].as_u64().unwrap() > 0);
    }

    // verify: sound; then a split that leaks (manifest patched so only the split check can
    // see it); then one flipped byte and an unlisted file.
    assert!(run_ok(&["release", "verify", a.to_str().unwrap()]).contains("verified"));
    let split = a.join("splits/xs.json");
    let mut xs: Value = serde_json::from_str(&fs_err::read_to_string(&split).unwrap()).unwrap();
    let leaked = xs["folds"][0]["test"]["participants"][0].clone();
    xs["folds"][0]["train"]["participants"]
        .as_array_mut()
        .unwrap()
        .push(leaked);
    let bytes = serde_json::to_vec_pretty(&xs).unwrap();
    let manifest_path = a.join("manifest-sha256.txt");
    let manifest = fs_err::read_to_string(&manifest_path).unwrap();
    let old = narrated_release::export::sha256_hex(&fs_err::read(&split).unwrap());
    let new = narrated_release::export::sha256_hex(&bytes);
    fs_err::write(&split, &bytes).unwrap();
    fs_err::write(&manifest_path, manifest.replace(&old, &new)).unwrap();
    let out = run(&["release", "verify", a.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(3), "verification problems exit 3");
    assert!(
        text.contains("in both train and test") && text.contains("differs from the splits"),
        "{text}"
    );
    let victim = a.join("data/intervals/train-00000-of-00001.parquet");
    let mut bytes = fs_err::read(&victim).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 1;
    fs_err::write(&victim, bytes).unwrap();
    fs_err::write(a.join("notes.txt"), "x").unwrap();
    let out = run(&["release", "verify", a.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(3), "verification problems exit 3");
    assert!(
        text.contains("data/intervals/train-00000-of-00001.parquet: checksum mismatch")
            && text.contains("notes.txt: not in the manifest"),
        "{text}"
    );

    // A private build carries the media of the consenting participants only, and says so.
    let private = dir.path().join("private");
    let text = release(
        &private,
        &["--private", "--media-from", media_dir.to_str().unwrap()],
    );
    assert!(
        text.contains("PRIVATE release") && text.contains("2 media files"),
        "{text}"
    );
    let media: Vec<PathBuf> = all_files(&private.join("media"));
    assert_eq!(media.len(), 2, "{media:?}");
    assert!(media.iter().all(|m| m.ends_with("audio.wav")));
    no_ids(&all_files(&private));
    assert!(
        fs_err::read_to_string(private.join("README.md"))
            .unwrap()
            .contains("PRIVATE BUILD")
    );
    assert!(run_ok(&["release", "verify", private.to_str().unwrap()]).contains("verified"));
    // Media without --private is refused.
    let out = run(&[
        "release",
        shards.to_str().unwrap(),
        "--version",
        "1.0.0",
        "--out",
        dir.path().join("x").to_str().unwrap(),
        "--pseudonym-key",
        key.to_str().unwrap(),
        "--media-from",
        media_dir.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    // A date that does not exist is refused, naming the field, and nothing is written.
    let out = run(&[
        "release",
        shards.to_str().unwrap(),
        "--version",
        "1.0.0",
        "--date",
        "2026-13-45",
        "--out",
        dir.path().join("y").to_str().unwrap(),
        "--pseudonym-key",
        key.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("date") && err.contains("2026-13-45"), "{err}");
    assert!(!dir.path().join("y").exists());
}
