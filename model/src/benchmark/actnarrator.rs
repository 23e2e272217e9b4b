//! ActNarrator's rows: finished narrator runs, one per (protocol, fold), read from the
//! folder `--narrators DIR` names: `DIR/<protocol>-<fold>/` (e.g. `DIR/xs-P03`) is a
//! `narrated train narrator --joint` run of that split on the benchmark's export
//! (`DIR/held_out-P03`: the XS split with `--held-out`, the held-out-classes protocol).
//!
//! The grid does not train them itself. A fold's ActNarrator needs its own stage-1
//! tokenizer, tokens, and then the joint model. On this machine's 2 cores that is hours
//! of training per fold, against minutes for a closed-set cell. A GPU user trains them
//! with the commands the report prints, and the benchmark reads them back. Each run is
//! checked before its figures are used: its split must be the cell's, and its export's
//! digest the benchmark's (the same check a resume makes). A run trained alone (not
//! `--joint`) gives the captioning and closed-set rows but no localization row.

use super::Protocol;
use crate::narrator::score::CaptionScores;
use crate::narrator::train::{RUN_FORMAT, RunConfig, TrainReport};
use crate::nn::inputs::check_export;
use crate::segmenter::eval::Scores;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One finished narrator run's test figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NarratorCell {
    /// Protocol.
    pub protocol: Protocol,
    /// Fold.
    pub fold: String,
    /// The run folder.
    pub run: PathBuf,
    /// Its test captions' scores (BERTScore, retrieval, the closed-set view).
    pub test: CaptionScores,
    /// The jointly trained segmenter's test localization, where joint.
    pub localization: Option<Scores>,
}

/// The run folder of `(protocol, fold)` under `dir`.
#[must_use]
pub fn run_dir(dir: &Path, protocol: Protocol, fold: &str) -> PathBuf {
    dir.join(format!("{}-{fold}", protocol.name()))
}

/// The command that trains the missing run of `(protocol, fold)`.
#[must_use]
pub fn command(dir: &Path, protocol: Protocol, fold: &str, shards: &Path) -> String {
    let held_out = if protocol == Protocol::HeldOut {
        format!(
            " --held-out {}",
            narrated_release::splits::DEFAULT_HELD_OUT.join(",")
        )
    } else {
        String::new()
    };
    format!(
        "narrated train narrator --tokens TOKENS_OF_{fold} --data {} --split {}{held_out} --joint --out {}",
        shards.display(),
        protocol.split(fold),
        run_dir(dir, protocol, fold).display()
    )
}

/// The finished runs under `dir` for `protocols` × `folds` (absent ones skipped: the
/// report says how to train them), each checked against the cell it fills.
pub fn load(
    dir: &Path,
    protocols: &[Protocol],
    folds: &[String],
    shards_sha256: &str,
) -> Result<Vec<NarratorCell>> {
    let mut out = Vec::new();
    for &protocol in protocols {
        for fold in folds {
            let run = run_dir(dir, protocol, fold);
            if !run.join("report.json").exists() {
                continue;
            }
            let (config, report): (RunConfig, TrainReport) = crate::nn::run::load_finished(
                &run,
                RUN_FORMAT,
                |r: &RunConfig| r.format.as_str(),
                "narrated train narrator",
            )?;
            let config_file = run.join("config.json");
            if config.split != protocol.split(fold) {
                return Err(Error::Model {
                    path: config_file,
                    message: format!(
                        "trained on split {}, but it stands in the {} cell of fold {fold}",
                        config.split,
                        protocol.name()
                    ),
                });
            }
            if config.held_out.is_empty() == (protocol == Protocol::HeldOut) {
                return Err(Error::Model {
                    path: config_file,
                    message: if protocol == Protocol::HeldOut {
                        "trained without --held-out, but it stands in a held-out-classes cell"
                            .into()
                    } else {
                        format!(
                            "trained with classes held out ({}): it belongs under held_out-{fold}",
                            config.held_out.join(", ")
                        )
                    },
                });
            }
            check_export(&config_file, &config.inputs.shards_sha256, shards_sha256)?;
            let Some(test) = report.test else {
                return Err(Error::Model {
                    path: run.join("report.json"),
                    message: "no test part scored".into(),
                });
            };
            out.push(NarratorCell {
                protocol,
                fold: fold.clone(),
                localization: report.segmenter.and_then(|s| s.test),
                run,
                test,
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::narrator::NarratorConfig;
    use crate::narrator::score::{ClosedSet, HeldOut};
    use crate::nn::checkpoint::save_json;
    use crate::split::SplitSpec;

    fn config(fold: &str, shards_sha256: &str, held_out: &[&str]) -> RunConfig {
        RunConfig {
            format: RUN_FORMAT.to_owned(),
            narrator: NarratorConfig::default(),
            lm: "lm.gguf".into(),
            lm_sha256: "00".into(),
            lm_width: 576,
            tokens: "tokens".into(),
            tokenizer: "tok".into(),
            chunk_s: 2.0,
            codebook: 128,
            shards: "shards".into(),
            inputs: crate::nn::inputs::Inputs {
                tokens_sha256: "aa".into(),
                shards_sha256: shards_sha256.into(),
            },
            split: SplitSpec::Xs { fold: fold.into() },
            positions: std::collections::BTreeSet::new(),
            events: [10, 5, 5],
            joint: None,
            held_out: held_out.iter().map(|&k| k.to_owned()).collect(),
            taxonomy: None,
        }
    }

    fn report(held_out: bool) -> TrainReport {
        let test = CaptionScores {
            events: 5,
            bertscore_f1: 0.6,
            closed_set: Some(ClosedSet {
                events: 5,
                accuracy: 0.5,
                macro_f1: 0.2,
                macro_f1_present: 0.4,
                by_rules: 1.0,
                held_out: held_out.then(|| HeldOut {
                    classes: vec!["walk".into()],
                    events: 2,
                    accuracy: 0.5,
                    macro_f1: 0.25,
                }),
            }),
            nearest: Some(Box::new(CaptionScores {
                closed_set: Some(ClosedSet {
                    events: 5,
                    accuracy: 0.8,
                    macro_f1: 0.3,
                    macro_f1_present: 0.6,
                    ..ClosedSet::default()
                }),
                ..CaptionScores::default()
            })),
            ..CaptionScores::default()
        };
        TrainReport {
            epochs: 3,
            best_epoch: 2,
            best_val_bertscore: 0.5,
            validation: CaptionScores::default(),
            test: Some(test),
            bertscore: None,
            segmenter: None,
            align: None,
            step_seconds: 1.0,
            seconds: 10.0,
        }
    }

    fn write(dir: &Path, name: &str, config: &RunConfig) {
        let run = dir.join(name);
        fs_err::create_dir_all(&run).unwrap();
        save_json(&run.join("config.json"), config).unwrap();
        save_json(
            &run.join("report.json"),
            &report(!config.held_out.is_empty()),
        )
        .unwrap();
    }

    /// A run stands in its cell only: the right split, held-out classes exactly in the
    /// held-out cells, and the benchmark's export. Its figures fill ActNarrator's rows; a
    /// cell without a run gets the command that trains it.
    #[test]
    fn finished_runs_fill_their_cells_and_foreign_ones_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "xs-P03", &config("P03", "bb", &[]));
        write(dir.path(), "held_out-P03", &config("P03", "bb", &["walk"]));
        let folds = ["P03".to_owned(), "P01".to_owned()];
        let protocols = [Protocol::Xs, Protocol::HeldOut];
        let cells = load(dir.path(), &protocols, &folds, "bb").unwrap();
        assert_eq!(cells.len(), 2);
        let missing: Vec<String> = protocols
            .iter()
            .map(|&p| command(dir.path(), p, "P01", Path::new("shards")))
            .collect();
        assert!(
            missing[0].contains("--split xs:fold=P01 --joint"),
            "{missing:?}"
        );
        assert!(
            missing[1].contains("--split xs:fold=P01 --held-out walk,sit,jump --joint"),
            "{missing:?}"
        );
        let rows = super::super::ActNarratorRows {
            cells: &cells,
            missing: &missing,
        };
        let md = super::super::markdown(&[], &protocols, Some(&rows), &[], "bb", "b");
        for want in [
            "| ActNarrator (caption → class) | — | 1 | 50.0 ± 0.0 | 20.0 ± 0.0 | 40.0 ± 0.0 | — | — | — |",
            "| Nearest training caption (tokens, no model) | — | 1 | 80.0 ± 0.0 | 30.0 ± 0.0 | 60.0 ± 0.0 | — | — | — |",
            "## Captioning and retrieval (ActNarrator)",
            "| xs | 1 | 0.600 ± 0.000 |",
            "| held_out | 1 | 0.600 ± 0.000 |",
            "## Held-out classes (walk)",
            "| Closed-set TinyHAR | — | N/A | N/A |",
            "| ActNarrator (caption → class) | 1 | 50.0 ± 0.0 | 25.0 ± 0.0 |",
            "--split xs:fold=P01 --held-out walk,sit,jump --joint",
        ] {
            assert!(md.contains(want), "{want}\n{md}");
        }
        assert_eq!(
            md.matches("| ActNarrator (caption → class) | — |").count(),
            1,
            "one closed-set table (XS): the held-out run is not an XS row\n{md}"
        );

        let err = load(dir.path(), &protocols, &folds, "cc")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("another export") && err.contains("config.json"),
            "{err}"
        );
        write(dir.path(), "xs-P01", &config("P03", "bb", &[]));
        let err = load(dir.path(), &protocols, &folds, "bb")
            .unwrap_err()
            .to_string();
        assert!(err.contains("xs-P01") && err.contains("fold P01"), "{err}");
        write(dir.path(), "xs-P01", &config("P01", "bb", &["walk"]));
        let err = load(dir.path(), &protocols, &folds, "bb")
            .unwrap_err()
            .to_string();
        assert!(err.contains("belongs under held_out-P01"), "{err}");
    }
}
