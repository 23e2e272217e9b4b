//! `narrated annotations`: validate, export and import a session's annotated intervals.

use crate::output::Output;
use crate::settings::Settings;
use clap::{Args, Subcommand, ValueEnum};
use narrated_annotate::interchange::{ImportFormat, eaf, import, table, textgrid};
use narrated_annotate::{Severity, validate};
use narrated_dataset::{Interval, SessionDir, Timestamp, write_atomic};
use std::path::PathBuf;
use std::process::ExitCode;

/// Validate, export and import a session's annotated intervals.
///
/// Formats: ELAN EAF 3.0 (one tier per narration lane and paraphrase, the taxonomy as a
/// controlled vocabulary), Praat TextGrid (long format, gap-filled; UTF-8 or UTF-16 read),
/// CSV, JSON lines; timeline (export only: the evaluation's `{"session", "start", "end",
/// "references"}` lines in seconds, which `narrated eval detection` and `eval captions` read
/// as ground truth and `narrated narrate --intervals` captions). `validate` exits 1 when
/// there are errors (for CI).
///
/// Examples:
///   narrated annotations validate store/P01_s1
///   narrated annotations export store/P01_s1 --format eaf --out P01.eaf
///   narrated annotations export store/P01_s1 --format timeline --out P01-gt.jsonl
///   narrated annotations import store/P01_s1 --format textgrid P01.TextGrid --annotator ana
///   narrated annotations agreement store-ana/P01_s1 store-ben/P01_s1
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct AnnotationsArgs {
    #[command(subcommand)]
    action: Action,
    /// Taxonomy file (default: settings, else the bundled default).
    #[arg(long, global = true, value_name = "FILE")]
    taxonomy: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Format {
    Eaf,
    Textgrid,
    Csv,
    Jsonl,
    /// The evaluation's JSON lines (export only): session, start and end in seconds, the
    /// narrations as references.
    Timeline,
    /// The simulator's truth.json (import only): scripted events as expert intervals,
    /// mapped onto the session clock through the store's sync.json.
    Truth,
}

#[derive(Debug, Subcommand)]
enum Action {
    /// List overlaps, zero-length or out-of-recording intervals, missing narrations or
    /// classes, unknown classes and `other` intervals to review.
    Validate {
        /// The session directory.
        session: PathBuf,
        /// Print JSON lines.
        #[arg(long)]
        json: bool,
    },
    /// Write the intervals in an interchange format.
    Export {
        /// The session directory.
        session: PathBuf,
        /// Format.
        #[arg(long, value_enum)]
        format: Format,
        /// Output file.
        #[arg(long)]
        out: PathBuf,
    },
    /// Agreement of two annotators on one session: Cohen's κ on class per frame, interval F1
    /// at tIoU ≥ 0.5, and the list of disagreements.
    Agreement {
        /// Session directory with annotator A's intervals.
        a: PathBuf,
        /// Session directory (a copy of the same session) with annotator B's intervals.
        b: PathBuf,
        /// Frame rate of the comparison.
        #[arg(long, default_value_t = 30.0)]
        fps: f64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Replace the session's intervals with those of a file.
    Import {
        /// The session directory.
        session: PathBuf,
        /// Format.
        #[arg(long, value_enum)]
        format: Format,
        /// Input file.
        file: PathBuf,
        /// Author recorded on imported narrations.
        #[arg(long, default_value = "import")]
        annotator: String,
        /// EAF/TextGrid tier whose annotations are narrations (repeat for several; default:
        /// this tool's `narration` tiers, else every free-text tier).
        #[arg(long, value_name = "TIER")]
        narration_tier: Vec<String>,
        /// EAF/TextGrid tier whose annotations are the classes (default: `class`, else a
        /// tier on a controlled vocabulary or named like a class).
        #[arg(long, value_name = "TIER")]
        class_tier: Option<String>,
    },
}

/// The session's media for an EAF export: its audio on the session clock.
fn media_links(dir: &SessionDir) -> anyhow::Result<Vec<eaf::MediaLink>> {
    let audio = dir.path().join("audio.wav");
    if !audio.is_file() {
        return Ok(Vec::new());
    }
    let abs = std::path::absolute(&audio)?;
    Ok(vec![eaf::MediaLink {
        url: format!("file://{}", abs.display()),
        mime: "audio/x-wav".into(),
        origin_ms: 0,
    }])
}

impl AnnotationsArgs {
    pub fn run(&self, settings: &Settings, out: &Output) -> anyhow::Result<ExitCode> {
        let taxonomy = settings.taxonomy(self.taxonomy.as_deref())?;
        match &self.action {
            Action::Validate { session, json } => {
                let dir = SessionDir::open(session)?;
                let recording =
                    Interval::new(Timestamp::ZERO, Timestamp::ZERO + dir.meta().duration_ns);
                let issues = validate(&dir.read_intervals()?, &taxonomy, recording);
                for i in &issues {
                    if *json {
                        out.line(&serde_json::to_string(i)?)?;
                    } else {
                        let level = if i.severity == Severity::Error {
                            "error"
                        } else {
                            "warning"
                        };
                        out.line(&format!(
                            "{level}: interval {}: {}",
                            i.interval_id, i.message
                        ))?;
                    }
                }
                let errors = issues
                    .iter()
                    .filter(|i| i.severity == Severity::Error)
                    .count();
                if !json {
                    out.line(&format!(
                        "{errors} errors, {} warnings",
                        issues.len() - errors
                    ))?;
                }
                Ok(if errors == 0 {
                    ExitCode::SUCCESS
                } else {
                    crate::cli::problems_found()
                })
            }
            Action::Agreement { a, b, fps, json } => agreement(a, b, *fps, *json, out),
            Action::Export {
                session,
                format,
                out: file,
            } => {
                let dir = SessionDir::open(session)?;
                let rows = dir.read_intervals()?;
                let text = match format {
                    Format::Eaf => eaf::write(&rows, &taxonomy, "narrated", &media_links(&dir)?),
                    Format::Textgrid => {
                        textgrid::write(&rows, dir.meta().duration_ns.as_secs_f64())
                    }
                    Format::Csv => table::write_csv(&rows),
                    Format::Jsonl => table::write_jsonl(&rows),
                    Format::Timeline => {
                        table::write_timeline(dir.meta().session_id.as_str(), &rows)
                    }
                    Format::Truth => anyhow::bail!("truth is an import-only format"),
                };
                write_atomic(file, text.as_bytes())?;
                out.line(&format!("{} intervals → {}", rows.len(), file.display()))?;
                Ok(ExitCode::SUCCESS)
            }
            Action::Import {
                session,
                format,
                file,
                annotator,
                narration_tier,
                class_tier,
            } => {
                let dir = SessionDir::open(session)?;
                let choice = narrated_annotate::interchange::tiers::TierChoice {
                    narration: narration_tier.clone(),
                    class: class_tier.clone(),
                };
                let format = match format {
                    Format::Eaf => ImportFormat::Eaf,
                    Format::Textgrid => ImportFormat::TextGrid,
                    Format::Csv => ImportFormat::Csv,
                    Format::Jsonl => ImportFormat::JsonLines,
                    Format::Truth => ImportFormat::Truth,
                    Format::Timeline => anyhow::bail!(
                        "timeline is an export-only format (its lines hold no classes' \
                         review state or ids); import JSON lines or CSV"
                    ),
                };
                let rows = import(file, format, &dir, annotator, &choice)?;
                dir.write_intervals(&rows, Some(taxonomy.version()))?;
                out.line(&format!("{} intervals ← {}", rows.len(), file.display()))?;
                Ok(ExitCode::SUCCESS)
            }
        }
    }
}

fn agreement(
    a: &std::path::Path,
    b: &std::path::Path,
    fps: f64,
    json: bool,
    out: &Output,
) -> anyhow::Result<ExitCode> {
    let (da, db) = (SessionDir::open(a)?, SessionDir::open(b)?);
    let duration = da
        .meta()
        .duration_ns
        .as_secs_f64()
        .min(db.meta().duration_ns.as_secs_f64());
    let r =
        narrated_annotate::agreement(&da.read_intervals()?, &db.read_intervals()?, duration, fps);
    if json {
        out.json(&r)?;
    } else {
        out.line(&format!(
                "{} frames: agreement {:.1}%, Cohen's kappa {}, intervals matched {} (F1 {:.3} at tIoU 0.5)",
                r.frames,
                100.0 * r.observed,
                r.kappa.map_or("n/a".into(), |k| format!("{k:.3}")),
                r.matched,
                r.interval_f1
            ))?;
        for d in &r.disagreements {
            out.line(&format!(
                "  {:>8.2}–{:<8.2} s  A {:<8} B {}",
                d.start_s, d.end_s, d.a, d.b
            ))?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
