//! `narrated release` end to end: a withdrawn participant appears nowhere, ids are
//! pseudonyms, pyarrow reads the Parquet, builds are byte-identical, verify catches a
//! single flipped byte.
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
    let mut args = vec!["ingest".to_owned()];
    args.extend(sessions.iter().cloned());
    args.extend(["--out".into(), store.display().to_string()]);
    run_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    run_ok(&[
        "export",
        store.to_str().unwrap(),
        "--out",
        shards.to_str().unwrap(),
    ]);

    let key = dir.path().join("lab/release.key");
    fs_err::create_dir_all(key.parent().unwrap()).unwrap();
    let (a, b) = (dir.path().join("rel-a"), dir.path().join("rel-b"));
    let text = run_ok(&[
        "release",
        shards.to_str().unwrap(),
        "--version",
        "1.0.0",
        "--out",
        a.to_str().unwrap(),
        "--pseudonym-key",
        key.to_str().unwrap(),
    ]);
    assert!(
        text.contains("2 sessions")
            && text.contains("excluded 1 sessions: participant withdrew consent"),
        "{text}"
    );
    run_ok(&[
        "release",
        shards.to_str().unwrap(),
        "--version",
        "1.0.0",
        "--out",
        b.to_str().unwrap(),
        "--pseudonym-key",
        key.to_str().unwrap(),
    ]);
    let (fa, fb) = (all_files(&a), all_files(&b));
    assert_eq!(fa.len(), 8);
    for (x, y) in fa.iter().zip(&fb) {
        assert_eq!(
            fs_err::read(x).unwrap(),
            fs_err::read(y).unwrap(),
            "{} differs between builds",
            x.display()
        );
    }
    // No original id anywhere, and the withdrawn participant's data is gone.
    for f in &fa {
        let bytes = fs_err::read(f).unwrap();
        for id in ["P01_s1", "P02_s1", "P03_s1", "\"P02\"", "P02\0"] {
            assert!(
                !bytes.windows(id.len()).any(|w| w == id.as_bytes()),
                "{id} found in {}",
                f.display()
            );
        }
    }
    let read: Value =
        serde_json::from_str(&python("read_release.py", &[a.to_str().unwrap()], "")).unwrap();
    assert_eq!(read["sessions"]["rows"], 2);
    assert!(
        read["sessions"]["participant"]
            .as_array()
            .unwrap()
            .iter()
            .all(|p| p.as_str().unwrap().starts_with('p') && p.as_str().unwrap().len() == 11)
    );
    assert!(
        !read["sessions"]["columns"]
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c == "provenance" || c == "consent_withdrawn")
    );
    let kept_rows: usize = ["P01_s1", "P03_s1"]
        .iter()
        .map(|s| {
            narrated_dataset::SessionDir::open(&store.join(s))
                .unwrap()
                .read_imu()
                .unwrap()
                .t_ns
                .len()
        })
        .sum();
    assert_eq!(read["imu"]["rows"].as_u64().unwrap() as usize, kept_rows);
    let card = fs_err::read_to_string(a.join("README.md")).unwrap();
    assert!(
        card.starts_with("---\n")
            && card.contains("config_name: imu")
            && card.contains("path: data/imu/all-*.parquet")
    );

    // verify: sound, then one flipped byte, then an unlisted file.
    assert!(run_ok(&["release", "verify", a.to_str().unwrap()]).contains("verified"));
    let victim = a.join("data/intervals/all-00000-of-00001.parquet");
    let mut bytes = fs_err::read(&victim).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 1;
    fs_err::write(&victim, bytes).unwrap();
    fs_err::write(a.join("notes.txt"), "x").unwrap();
    let out = run(&["release", "verify", a.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text.contains("data/intervals/all-00000-of-00001.parquet: checksum mismatch")
            && text.contains("notes.txt: not in the manifest"),
        "{text}"
    );
}
