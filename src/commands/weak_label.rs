//! `narrated weak-label`: automatic draft labels for a session, one tier per source.

use crate::output::Output;
use crate::settings::Settings;
use anyhow::Context as _;
use clap::Args;
use narrated_annotate::interchange::truth;
use narrated_dataset::sync::VideoIndex;
use narrated_dataset::truth::Truth;
use narrated_dataset::{Interval, SessionDir, Taxonomy, WeakLabel, write_atomic};
use narrated_eval::text::{TextEncoder, cosine};
use narrated_weak::{self as weak, external, score, transcript::ClassEmbedder};
use narrated_weights::registry;
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Derive weak labels for sessions: IMU posture / locomotion / activity level / jumps,
/// video still / moving, the participant's narration mapped to classes, and optionally an
/// external captioner's captions.
///
/// Each source is its own tier (`imu.posture`, `imu.locomotion`, `imu.activity`,
/// `imu.jump`, `video.motion`, `transcript`, `external:<name>`), every label with a
/// confidence; they replace the session's weak_labels.arrow. A summary goes to
/// report/weak_labels.json. With --truth-from (simulated sessions), posture and locomotion
/// are scored per 1 s epoch against the scripted activities: precision, recall and F1 per
/// class, printed and written to the report.
///
/// The external captioner protocol (JSON lines on stdin and stdout) is documented in
/// ARCHITECTURE.md and the `narrated_weak::external` module.
///
/// Examples:
///   narrated weak-label store/P01_s1
///   narrated weak-label store/* --truth-from raw/
///   narrated weak-label store/P01_s1 --captioner "python3 my_vlm.py" --captioner-name vlm --video-from raw/
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct WeakLabelArgs {
    /// Session directories.
    #[arg(required = true)]
    sessions: Vec<PathBuf>,
    /// Folder holding `<session id>/truth.json` (simulated sessions): score the IMU tiers.
    #[arg(long, value_name = "DIR")]
    truth_from: Option<PathBuf>,
    /// Sentence encoder for narrations without a known verb (default: installed MiniLM;
    /// without one, such narrations keep no class).
    #[arg(long, value_name = "DIR")]
    model: Option<PathBuf>,
    /// Do not use a sentence encoder.
    #[arg(long)]
    no_embeddings: bool,
    /// External captioner command (run with `sh -c`), see the protocol.
    #[arg(long, value_name = "CMD")]
    captioner: Option<String>,
    /// Tier name of the captioner's labels (`external:<name>`).
    #[arg(long, default_value = "captioner")]
    captioner_name: String,
    /// Window sent to the captioner, seconds (also the hop).
    #[arg(long, default_value_t = 10.0)]
    captioner_window_s: f64,
    /// Folder holding `<session id>/` with the video file named in video.json.
    #[arg(long, value_name = "DIR")]
    video_from: Option<PathBuf>,
    /// Mean motion energy above which a video second is `moving`.
    #[arg(long, default_value_t = weak::video::MOVING_THRESHOLD)]
    video_threshold: f64,
    /// Taxonomy file (default: settings, else the bundled default).
    #[arg(long, value_name = "FILE")]
    taxonomy: Option<PathBuf>,
}

/// MiniLM over the class descriptions.
struct Classes {
    encoder: TextEncoder,
    classes: Vec<(String, Vec<f32>)>,
}

impl ClassEmbedder for Classes {
    fn nearest(&self, text: &str) -> Result<(String, f32), narrated_weak::SourceError> {
        let e = self.encoder.embed(text)?;
        self.classes
            .iter()
            .map(|(k, c)| (k.clone(), cosine(&e, c)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .ok_or_else(|| "the taxonomy has no classes".into())
    }
}

/// The posture/locomotion class a simulated activity is scored as (transitions, overlays
/// and other activities are not scored).
fn reference_class(activity: &str) -> Option<&'static str> {
    match activity {
        "stand" => Some("stand"),
        "sit" | "read" | "type" => Some("sit"),
        "lie" => Some("lie"),
        "walk" => Some("walk"),
        "run" => Some("run"),
        _ => None,
    }
}

const SCORED: [&str; 5] = ["lie", "sit", "stand", "walk", "run"];

impl WeakLabelArgs {
    fn embedder(&self, taxonomy: &Taxonomy) -> anyhow::Result<Option<Classes>> {
        if self.no_embeddings {
            return Ok(None);
        }
        let dir = match &self.model {
            Some(d) => Some(d.clone()),
            None => registry::installed(&registry::default_cache_dir(), "minilm")?.map(|m| m.dir),
        };
        let Some(dir) = dir else {
            tracing::warn!(
                "no sentence encoder installed: narrations without a known verb keep no class"
            );
            return Ok(None);
        };
        let encoder = TextEncoder::load(&dir)?;
        let mut classes = Vec::new();
        for c in taxonomy.classes() {
            if c.key == taxonomy.fallback().key {
                continue;
            }
            classes.push((c.key.clone(), encoder.embed(&c.description)?));
        }
        Ok(Some(Classes { encoder, classes }))
    }

    fn captioner_requests(
        &self,
        dir: &SessionDir,
        video: Option<&VideoIndex>,
    ) -> Vec<external::Request> {
        let id = dir.meta().session_id.to_string();
        let (file, clock) = match (video, &self.video_from) {
            (Some(v), Some(from)) => (
                Some(from.join(&id).join(&v.file).display().to_string()),
                Some(v.clock),
            ),
            _ => (None, None),
        };
        let duration = dir.meta().duration_ns.as_secs_f64();
        let w = self.captioner_window_s.max(0.5);
        let mut out = Vec::new();
        let mut t = 0.0;
        while t < duration {
            let end = (t + w).min(duration);
            let to_video = |s: f64| clock.map(|c| c.to_device(s));
            out.push(external::Request {
                session: id.clone(),
                start_s: t,
                end_s: end,
                video: file.clone(),
                video_start_s: file.as_ref().and(to_video(t)),
                video_end_s: file.as_ref().and(to_video(end)),
            });
            t += w;
        }
        out
    }

    pub fn run(&self, settings: &Settings, out: &Output) -> anyhow::Result<ExitCode> {
        let taxonomy = settings.taxonomy(self.taxonomy.as_deref())?;
        let embedder = self.embedder(&taxonomy)?;
        let mut all_ok = true;
        for path in &self.sessions {
            let dir = SessionDir::open(path)?;
            let id = dir.meta().session_id.to_string();
            let imu = dir.read_imu()?;
            let (mut labels, sensors) = weak::imu::label(&imu);
            let video = dir.read_video_index()?;
            if let Some(v) = &video {
                labels.extend(weak::video::label(
                    &v.frame_times_s,
                    &v.motion_energy,
                    self.video_threshold,
                ));
            }
            let transcript = dir.read_transcript()?;
            labels.extend(
                weak::transcript::label(
                    &transcript,
                    &taxonomy,
                    embedder.as_ref().map(|e| e as &dyn ClassEmbedder),
                )
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?,
            );
            if let Some(cmd) = &self.captioner {
                let requests = self.captioner_requests(&dir, video.as_ref());
                labels.extend(
                    external::run(cmd, &self.captioner_name, &requests, &taxonomy)
                        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?,
                );
            }
            labels
                .sort_by(|a, b| (a.interval.start, &a.source).cmp(&(b.interval.start, &b.source)));
            dir.write_weak_labels(&labels)?;

            let mut tiers: BTreeMap<&str, usize> = BTreeMap::new();
            for l in &labels {
                *tiers.entry(l.source.as_str()).or_default() += 1;
            }
            let mut report = json!({
                "session": id,
                "tiers": tiers,
                "imu_sensors": sensors,
            });
            let line = tiers
                .iter()
                .map(|(t, n)| format!("{t} {n}"))
                .collect::<Vec<_>>()
                .join(", ");
            out.line(&format!("{id}: {} weak labels ({line})", labels.len()))?;
            if let Some(from) = &self.truth_from {
                let s = score_against_truth(&dir, &from.join(&id).join("truth.json"), &labels)?;
                for c in s.classes.iter().filter(|c| c.support + c.predicted > 0) {
                    out.line(&format!(
                        "  {:<6} support {:>4}  P {:>6.1}%  R {:>6.1}%  F1 {:>6.1}%",
                        c.class,
                        c.support,
                        100.0 * c.precision,
                        100.0 * c.recall,
                        100.0 * c.f1
                    ))?;
                    if c.support > 0 && c.f1 < 0.8 {
                        all_ok = false;
                    }
                }
                report["score"] = serde_json::to_value(&s)?;
            }
            let report_path = dir.path().join("report/weak_labels.json");
            fs_err::create_dir_all(dir.path().join("report"))?;
            let mut bytes = serde_json::to_vec_pretty(&report)?;
            bytes.push(b'\n');
            write_atomic(&report_path, &bytes)?;
        }
        if !all_ok {
            tracing::warn!("some scored class has F1 below 0.8");
        }
        Ok(ExitCode::SUCCESS)
    }
}

/// Scores the IMU tiers against the simulator's scripted activities.
fn score_against_truth(
    dir: &SessionDir,
    truth_path: &Path,
    labels: &[WeakLabel],
) -> anyhow::Result<score::TierScore> {
    let truth = Truth::read(truth_path)?;
    let sync = dir.require_sync("scoring maps the truth's times through it")?;
    let events = truth::events(&truth, &sync).with_context(|| truth_path.display().to_string())?;
    let reference: Vec<(Interval, String)> = events
        .iter()
        .filter(|e| !e.overlay)
        .filter_map(|e| reference_class(&e.activity).map(|c| (e.interval, c.to_owned())))
        .collect();
    Ok(score::score(
        labels,
        &["imu.locomotion", "imu.posture"],
        &reference,
        &SCORED,
        dir.meta().duration_ns.as_secs_f64(),
    ))
}
