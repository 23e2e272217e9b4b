//! The dataset card (`README.md`): Hugging Face YAML front matter (one config per table,
//! loadable with `datasets.load_dataset(path, config)`), then what the data is, how it was
//! made, what privacy filtering did, the taxonomy, the protocols and how to cite.

use super::ReleaseReport;
use super::SPLIT;
use super::splits::SplitFile;
use narrated_dataset::Taxonomy;
use std::fmt::Write as _;

pub(crate) fn render(
    report: &ReleaseReport,
    taxonomy: &Taxonomy,
    instances: &[(String, u64)],
    splits: &[SplitFile],
) -> String {
    let mut s = String::from("---\nlicense: other\npretty_name: ActivityNarrated\n");
    s.push_str("tags:\n- human-activity-recognition\n- imu\n- dense-captioning\nconfigs:\n");
    // A config without rows is left out of the YAML: `datasets` cannot load an empty
    // split ("corresponds to no data"); its Parquet file stays, and the card says so.
    for name in report.rows.iter().filter(|(_, n)| **n > 0).map(|(t, _)| t) {
        let _ = write!(
            s,
            "- config_name: {name}\n  data_files:\n  - split: {SPLIT}\n    path: data/{name}/{SPLIT}-*.parquet\n"
        );
    }
    s.push_str("---\n\n");
    if report.private {
        s.push_str("> **PRIVATE BUILD — do not distribute.** This build contains raw audio and video of participants (`media/`). It is for the lab and its ethics-approved collaborators only.\n\n");
    }
    let _ = write!(
        s,
        "# ActivityNarrated {}\n\nDense sensor-signal captioning data: synchronized body-worn IMU streams (30 Hz; acceleration, free acceleration, gyroscope, orientation) with time intervals, open-vocabulary narrations and the classes of a movement taxonomy (version {}: {} classes).\n\n",
        report.version,
        taxonomy.version(),
        taxonomy.len()
    );
    s.push_str("## How it was made\n\nRecorded sessions were ingested with `narrated ingest` (clock synchronization from sync gestures, resampling onto a common 30 Hz grid, gaps masked), annotated, exported with `narrated export` and released with `narrated release`. `croissant.json` describes every file and table in Croissant 1.0 with Responsible-AI fields; `manifest-sha256.txt` lists every file's checksum (`sha256sum -c manifest-sha256.txt`, or `narrated release verify`).\n\n");
    s.push_str("## Privacy\n\nParticipant and session identifiers are keyed pseudonyms. Participants who withdrew consent appear in no file; transcripts are included only with consent; provenance paths are removed.");
    s.push_str(if report.private {
        " This private build includes raw media.\n\n"
    } else {
        " Raw audio and video are not part of this release.\n\n"
    });
    let _ = write!(
        s,
        "## Contents\n\n| config | rows |\n|---|---|\n{}\n",
        report
            .rows
            .iter()
            .map(|(t, r)| format!("| {t} | {r} |"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    let empty: Vec<&str> = report
        .rows
        .iter()
        .filter(|(_, n)| **n == 0)
        .map(|(t, _)| t.as_str())
        .collect();
    if !empty.is_empty() {
        let _ = write!(
            s,
            "\nWithout rows in this release (files present, no `datasets` config): {}.\n",
            empty.join(", ")
        );
    }
    s.push_str("\n## Taxonomy\n\n| id | key | description | intervals |\n|---|---|---|---|\n");
    for (c, (_, n)) in taxonomy.classes().iter().zip(instances) {
        let _ = writeln!(s, "| {} | {} | {} | {n} |", c.id, c.key, c.description);
    }
    s.push_str("\nThe verb-to-class synonym table is the `synonyms` config.\n\n## Protocols (`splits/`)\n\n");
    for f in splits {
        let _ = writeln!(
            s,
            "- `splits/{}.json` — {} ({} folds)",
            f.protocol,
            f.description,
            f.folds.len()
        );
    }
    let _ = write!(
        s,
        "\nCandidate pools (per fold) hold the unique normalized expert descriptions of the test intervals; normalization: {}.\n",
        splits.first().map_or("", |f| f.normalization.as_str())
    );
    s.push_str("\n## Citation\n\nRay et al., *ActivityNarrated: An Open-Ended Dense Signal Captioning Method for Wearable Sensor-based Human Activity Understanding*.\n");
    s
}
