//! `narrated annotations`: validation exit codes, and EAF / TextGrid / CSV / JSON-lines
//! round trips, with EAF and TextGrid read by pympi-ling.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

mod common;

use common::{python, run, run_ok};
use narrated_dataset::{AnnotatedInterval, SessionDir};
use serde_json::{Value, json};
use std::path::Path;

fn session(store: &Path, id: &str, intervals: &[AnnotatedInterval]) -> SessionDir {
    common::wrist_session(store, id, 20.0, intervals)
}

fn iv(id: u64, a: f64, b: f64, texts: &[&str], class: &str) -> AnnotatedInterval {
    common::interval(id, a, b, texts, class)
}

fn essentials(rows: &[AnnotatedInterval]) -> Vec<(i64, i64, Vec<String>, Option<String>)> {
    let mut v: Vec<_> = rows
        .iter()
        .map(|r| {
            (
                r.interval.start.ns(),
                r.interval.end.ns(),
                r.narrations.iter().map(|n| n.text.clone()).collect(),
                r.class_key.clone(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
#[allow(clippy::too_many_lines)] // four formats, then what pympi sees, then UTF-16 and TIME_ORIGIN
fn every_format_round_trips_and_pympi_reads_eaf_and_textgrid() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let rows = vec![
        iv(
            1,
            1.0,
            6.5,
            &["walking to the kitchen", "strolling, \"quickly\" — café"],
            "walk",
        ),
        iv(2, 3.0, 5.0, &["waving <hello> & smiling"], "gesture"),
        iv(3, 8.25, 9.5, &["picking up a cup"], "pick"),
    ];
    let src = session(&store, "S1", &rows);
    let path = src.path().to_str().unwrap().to_owned();
    let files = dir.path();
    for (fmt, ext) in [
        ("eaf", "eaf"),
        ("textgrid", "TextGrid"),
        ("csv", "csv"),
        ("jsonl", "jsonl"),
    ] {
        let file = files.join(format!("a.{ext}"));
        run_ok(&[
            "annotations",
            "export",
            &path,
            "--format",
            fmt,
            "--out",
            file.to_str().unwrap(),
        ]);
        let copy = session(&store, &format!("copy_{fmt}"), &[]);
        run_ok(&[
            "annotations",
            "import",
            copy.path().to_str().unwrap(),
            "--format",
            fmt,
            file.to_str().unwrap(),
            "--annotator",
            "ann",
        ]);
        let back = SessionDir::open(copy.path())
            .unwrap()
            .read_intervals()
            .unwrap();
        let mut want = essentials(&rows);
        if fmt == "textgrid" {
            // TextGrid keeps the primary narration and the class, not paraphrases.
            for w in &mut want {
                w.2.truncate(1);
            }
        }
        assert_eq!(essentials(&back), want, "{fmt} round trip");
    }
    let read: Value = serde_json::from_str(&python(
        "read_interchange.py",
        &[
            files.join("a.eaf").to_str().unwrap(),
            files.join("a.TextGrid").to_str().unwrap(),
        ],
        "",
    ))
    .unwrap();
    assert_eq!(
        read["eaf_tiers"],
        json!([
            "class",
            "class 2",
            "narration",
            "narration 2",
            "paraphrase 2"
        ])
    );
    assert_eq!(
        read["eaf"]["narration 2"],
        json!([[3000, 5000, "waving <hello> & smiling"]]),
        "overlaps go to their own tier"
    );
    assert_eq!(
        read["eaf"]["narration"],
        json!([
            [1000, 6500, "walking to the kitchen"],
            [8250, 9500, "picking up a cup"]
        ])
    );
    assert_eq!(
        read["cv"].as_array().unwrap().len(),
        23,
        "the 23 classes as a controlled vocabulary"
    );
    assert_eq!(
        read["tg"]["class"],
        json!([[1.0, 6.5, "walk"], [8.25, 9.5, "pick"]])
    );
    assert_eq!(
        read["tg_tiers"],
        json!(["class", "class 2", "narration", "narration 2"])
    );

    // UTF-16 TextGrids (what Praat writes for non-ASCII text) import too.
    let tg = fs_err::read_to_string(files.join("a.TextGrid")).unwrap();
    let mut utf16 = vec![0xFF, 0xFE];
    utf16.extend(tg.encode_utf16().flat_map(u16::to_le_bytes));
    fs_err::write(files.join("u.TextGrid"), utf16).unwrap();
    let copy = session(&store, "copy_utf16", &[]);
    run_ok(&[
        "annotations",
        "import",
        copy.path().to_str().unwrap(),
        "--format",
        "textgrid",
        files.join("u.TextGrid").to_str().unwrap(),
    ]);
    assert_eq!(
        SessionDir::open(copy.path())
            .unwrap()
            .read_intervals()
            .unwrap()
            .len(),
        3
    );

    // EAF TIME_ORIGIN shifts every annotation.
    let eaf = fs_err::read_to_string(files.join("a.eaf")).unwrap().replace("<HEADER MEDIA_FILE=\"\" TIME_UNITS=\"milliseconds\"/>", "<HEADER MEDIA_FILE=\"\" TIME_UNITS=\"milliseconds\"><MEDIA_DESCRIPTOR MEDIA_URL=\"file:///v.mp4\" MIME_TYPE=\"video/mp4\" TIME_ORIGIN=\"2000\"/></HEADER>");
    fs_err::write(files.join("o.eaf"), eaf).unwrap();
    let copy = session(&store, "copy_origin", &[]);
    run_ok(&[
        "annotations",
        "import",
        copy.path().to_str().unwrap(),
        "--format",
        "eaf",
        files.join("o.eaf").to_str().unwrap(),
    ]);
    let first = SessionDir::open(copy.path())
        .unwrap()
        .read_intervals()
        .unwrap()
        .into_iter()
        .map(|r| r.interval.start.ns())
        .min()
        .unwrap();
    assert_eq!(first, 3_000_000_000);
}

#[test]
fn validate_exits_nonzero_on_errors() {
    let dir = tempfile::tempdir().unwrap();
    let good = session(
        &dir.path().join("s"),
        "good",
        &[
            iv(1, 0.0, 1.0, &["sitting"], "sit"),
            iv(2, 0.5, 2.0, &["waving"], "gesture"),
        ],
    );
    let text = run_ok(&["annotations", "validate", good.path().to_str().unwrap()]);
    assert!(
        text.contains("0 errors, 1 warnings") && text.contains("overlaps interval 2"),
        "{text}"
    );
    let bad = session(
        &dir.path().join("s"),
        "bad",
        &[
            iv(1, 5.0, 5.0, &[""], "dance"),
            iv(2, 19.0, 25.0, &["x"], "walk"),
        ],
    );
    let out = run(&[
        "annotations",
        "validate",
        bad.path().to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(out.status.code(), Some(3), "validation problems exit 3");
    let kinds: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| {
            serde_json::from_str::<Value>(l).unwrap()["kind"]
                .as_str()
                .unwrap()
                .to_owned()
        })
        .collect();
    assert_eq!(
        kinds,
        [
            "non_positive_length",
            "no_narration",
            "unknown_class",
            "outside_recording"
        ]
    );
}

#[test]
fn agreement_matches_scikit_learn_kappa() {
    let dir = tempfile::tempdir().unwrap();
    let a = session(
        &dir.path().join("a"),
        "S",
        &[
            iv(1, 0.0, 5.0, &["walking"], "walk"),
            iv(2, 5.0, 9.0, &["sitting"], "sit"),
            iv(3, 12.0, 15.0, &["drinking"], "drink"),
        ],
    );
    let b = session(
        &dir.path().join("b"),
        "S",
        &[
            iv(1, 0.0, 4.0, &["walking"], "walk"),
            iv(2, 4.0, 9.0, &["sitting"], "sit"),
            iv(3, 12.5, 15.0, &["eating"], "eat"),
        ],
    );
    let r: Value = serde_json::from_str(&run_ok(&[
        "annotations",
        "agreement",
        a.path().to_str().unwrap(),
        b.path().to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    let labels =
        |d: &SessionDir| narrated_annotate::frame_labels(&d.read_intervals().unwrap(), 20.0, 30.0);
    let reference = python(
        "kappa.py",
        &[],
        &json!({"a": labels(&a), "b": labels(&b)}).to_string(),
    );
    let want: f64 = reference.trim().parse().unwrap();
    assert!(
        (r["kappa"].as_f64().unwrap() - want).abs() < 1e-12,
        "{r} vs {want}"
    );
    assert_eq!(r["frames"], 600);
    assert_eq!(
        r["matched"], 3,
        "walk (tIoU .8), sit (.8), drink/eat (.83) match by time"
    );
    assert_eq!(r["interval_f1"], 1.0);
    let d = r["disagreements"].as_array().unwrap();
    assert_eq!(d.len(), 3, "{d:?}");
    assert_eq!(
        (d[0]["a"].as_str(), d[0]["b"].as_str()),
        (Some("walk"), Some("sit"))
    );
}

/// An ELAN file from another lab: its own tier names, a controlled vocabulary on the class
/// tier, a dependent (symbolic) tier, character references — read, not silently empty.
const FOREIGN_EAF: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<ANNOTATION_DOCUMENT AUTHOR="other lab" FORMAT="3.0" VERSION="3.0">
  <HEADER MEDIA_FILE="" TIME_UNITS="milliseconds"/>
  <TIME_ORDER>
    <TIME_SLOT TIME_SLOT_ID="ts1" TIME_VALUE="1000"/>
    <TIME_SLOT TIME_SLOT_ID="ts2" TIME_VALUE="4500"/>
    <TIME_SLOT TIME_SLOT_ID="ts3" TIME_VALUE="6000"/>
    <TIME_SLOT TIME_SLOT_ID="ts4" TIME_VALUE="9000"/>
  </TIME_ORDER>
  <TIER LINGUISTIC_TYPE_REF="free" TIER_ID="expert-narration" PARTICIPANT="A&amp;B">
    <ANNOTATION><ALIGNABLE_ANNOTATION ANNOTATION_ID="a1" TIME_SLOT_REF1="ts1" TIME_SLOT_REF2="ts2">
      <ANNOTATION_VALUE>walking to the caf&#233; &amp; back</ANNOTATION_VALUE></ALIGNABLE_ANNOTATION></ANNOTATION>
    <ANNOTATION><ALIGNABLE_ANNOTATION ANNOTATION_ID="a2" TIME_SLOT_REF1="ts3" TIME_SLOT_REF2="ts4">
      <ANNOTATION_VALUE>picking up a cup</ANNOTATION_VALUE></ALIGNABLE_ANNOTATION></ANNOTATION>
  </TIER>
  <TIER LINGUISTIC_TYPE_REF="activity" PARENT_REF="expert-narration" TIER_ID="expert-class">
    <ANNOTATION><REF_ANNOTATION ANNOTATION_ID="a3" ANNOTATION_REF="a1"><ANNOTATION_VALUE>walk</ANNOTATION_VALUE></REF_ANNOTATION></ANNOTATION>
    <ANNOTATION><REF_ANNOTATION ANNOTATION_ID="a4" ANNOTATION_REF="a2"><ANNOTATION_VALUE>pick</ANNOTATION_VALUE></REF_ANNOTATION></ANNOTATION>
  </TIER>
  <LINGUISTIC_TYPE LINGUISTIC_TYPE_ID="free" TIME_ALIGNABLE="true" GRAPHIC_REFERENCES="false"/>
  <LINGUISTIC_TYPE LINGUISTIC_TYPE_ID="activity" CONSTRAINTS="Symbolic_Association" CONTROLLED_VOCABULARY_REF="acts" TIME_ALIGNABLE="false"/>
  <CONTROLLED_VOCABULARY CV_ID="acts"><CV_ENTRY_ML CVE_ID="c1"><CVE_VALUE LANG_REF="und">walk</CVE_VALUE></CV_ENTRY_ML></CONTROLLED_VOCABULARY>
</ANNOTATION_DOCUMENT>
"#;

#[test]
#[allow(clippy::too_many_lines)] // detection, naming, then the empty-import error
fn another_tools_elan_tiers_are_detected_or_named_and_an_empty_import_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let s = session(&store, "S1", &[iv(1, 1.0, 2.0, &["x"], "walk")]);
    let path = s.path().to_str().unwrap().to_owned();
    let eaf = dir.path().join("other.eaf");
    fs_err::write(&eaf, FOREIGN_EAF).unwrap();
    let import = |extra: &[&str]| {
        let mut args = vec![
            "annotations",
            "import",
            &path,
            "--format",
            "eaf",
            eaf.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        run(&args)
    };
    let out = import(&[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows = SessionDir::open(s.path())
        .unwrap()
        .read_intervals()
        .unwrap();
    assert_eq!(
        essentials(&rows),
        vec![
            (
                1_000_000_000,
                4_500_000_000,
                vec!["walking to the café & back".to_owned()],
                Some("walk".to_owned())
            ),
            (
                6_000_000_000,
                9_000_000_000,
                vec!["picking up a cup".to_owned()],
                Some("pick".to_owned())
            ),
        ]
    );
    // Named explicitly, the same; a tier that does not exist is named in the error.
    assert!(
        import(&[
            "--narration-tier",
            "expert-narration",
            "--class-tier",
            "expert-class"
        ])
        .status
        .success()
    );
    let out = import(&["--narration-tier", "speech"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("`speech`") && err.contains("expert-narration"),
        "{err}"
    );
    // Only a class tier named as narration-free: classes without narrations still import.
    assert!(
        import(&[
            "--class-tier",
            "expert-class",
            "--narration-tier",
            "expert-class"
        ])
        .status
        .success()
    );

    // Tiers that give nothing, from a file with annotations: an error listing the file's
    // tiers, exit 1, and the session's intervals untouched.
    let odd = FOREIGN_EAF.replace(
        "  <LINGUISTIC_TYPE LINGUISTIC_TYPE_ID=\"free\"",
        "  <TIER LINGUISTIC_TYPE_REF=\"free\" TIER_ID=\"notes\"/>\n  <LINGUISTIC_TYPE LINGUISTIC_TYPE_ID=\"free\"",
    );
    let eaf2 = dir.path().join("odd.eaf");
    fs_err::write(&eaf2, odd).unwrap();
    let before = SessionDir::open(s.path())
        .unwrap()
        .read_intervals()
        .unwrap();
    let out = run(&[
        "annotations",
        "import",
        &path,
        "--format",
        "eaf",
        eaf2.to_str().unwrap(),
        "--narration-tier",
        "notes",
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("odd.eaf")
            && err.contains("no intervals")
            && err.contains("`expert-class` (2 annotations, controlled vocabulary)")
            && err.contains("`notes` (0"),
        "{err}"
    );
    assert_eq!(
        SessionDir::open(s.path())
            .unwrap()
            .read_intervals()
            .unwrap(),
        before
    );
}

#[test]
fn eaf_export_links_the_sessions_audio() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let s = session(&store, "S1", &[iv(1, 1.0, 2.0, &["walking"], "walk")]);
    fs_err::write(
        s.path().join("audio.wav"),
        narrated_dataset::wav::encode_pcm16(&[0; 1600], 16_000),
    )
    .unwrap();
    let out = dir.path().join("a.eaf");
    run_ok(&[
        "annotations",
        "export",
        s.path().to_str().unwrap(),
        "--format",
        "eaf",
        "--out",
        out.to_str().unwrap(),
    ]);
    let text = fs_err::read_to_string(&out).unwrap();
    assert!(
        text.contains("<MEDIA_DESCRIPTOR MEDIA_URL=\"file:///")
            && text.contains("audio.wav\" MIME_TYPE=\"audio/x-wav\""),
        "{text}"
    );
    // pympi (an independent EAF reader) sees the link.
    let read: Value =
        serde_json::from_str(&python("read_interchange.py", &[out.to_str().unwrap()], "")).unwrap();
    assert!(
        read["media"][0].as_str().unwrap().ends_with("audio.wav"),
        "{read}"
    );
}
