//! The quality report of an ingested session: what was found in every stream, how well it
//! synchronized, and every warning — as JSON, a terminal summary and an SVG timeline.

use crate::raw::{RawImu, Warning};
use crate::sync::imu::StreamSync;
use crate::sync::model::ClockModel;
use narrated_dataset::BodyPosition;
use narrated_dataset::svg::Svg;
use serde::Serialize;
use std::fmt::Write as _;

/// One stream's findings.
#[derive(Clone, Debug, Serialize)]
pub struct StreamReport {
    /// File read.
    pub file: String,
    /// Device identity.
    pub device: String,
    /// Body position.
    pub position: BodyPosition,
    /// Samples read.
    pub samples: usize,
    /// Declared rate, Hz.
    pub declared_rate_hz: Option<f64>,
    /// Measured rate, Hz.
    pub measured_rate_hz: Option<f64>,
    /// Gaps in the packet counter.
    pub gaps: usize,
    /// Packets lost.
    pub dropped_packets: u64,
    /// Duplicated packets dropped.
    pub duplicates: usize,
    /// Rows with NaN/inf, masked.
    pub non_finite_rows: usize,
    /// Whether it was synchronized (and so is in `imu.arrow`).
    pub synchronized: bool,
    /// How its clock was found: `reference`, `motion`, or `shared clock` (a device of a
    /// file holding several, given that file's one clock model).
    pub sync_method: Option<&'static str>,
    /// Session time the stream covers, seconds.
    pub coverage_s: Option<(f64, f64)>,
    /// Clock offset: session time at device time 0, seconds.
    pub offset_s: Option<f64>,
    /// Clock drift relative to the session clock, ppm.
    pub drift_ppm: Option<f64>,
    /// Sync events used / rejected.
    pub sync_events: (usize, usize),
    /// RMS and maximum sync residual, milliseconds.
    pub residual_ms: Option<(f64, f64)>,
    /// Stated bound on its typical (median over the recording) sync error, milliseconds,
    /// from the evidence: anchor residual spread and count, the fit's leverage.
    pub uncertainty_ms: Option<f64>,
    /// Stated bound on its sync error at the recording's worst instant, milliseconds.
    pub uncertainty_max_ms: Option<f64>,
    /// Its true error (`--truth-from`, simulated sessions only).
    pub true_error_ms: Option<crate::sync::truth::TrueError>,
    /// Whether a warning names its synchronization as doubtful (or it was left out).
    pub sync_flagged: bool,
    /// Gaps as (session start, session end), seconds, for the timeline.
    #[serde(skip)]
    pub gap_spans: Vec<(f64, f64)>,
}

impl StreamReport {
    /// Summarizes a stream and its synchronization.
    #[must_use]
    pub fn new(
        raw: &RawImu,
        position: BodyPosition,
        sync: Option<&StreamSync>,
        _reference: &ClockModel,
        _duration: f64,
    ) -> Self {
        let model = sync.map(|s| s.fit.model);
        let residual_ms = sync.filter(|s| !s.fit.residuals_s.is_empty()).map(|s| {
            let r = &s.fit.residuals_s;
            let rms = (r.iter().map(|x| x * x).sum::<f64>() / r.len() as f64).sqrt();
            (
                rms * 1e3,
                r.iter().fold(0.0f64, |m, x| m.max(x.abs())) * 1e3,
            )
        });
        let gap_spans = model.map_or_else(Vec::new, |m| {
            raw.device_time_s
                .windows(2)
                .filter(|w| w[1] - w[0] > 0.1)
                .map(|w| (m.to_session(w[0]), m.to_session(w[1])))
                .collect()
        });
        Self {
            file: raw.source.display().to_string(),
            device: raw.device.clone(),
            position,
            samples: raw.len(),
            declared_rate_hz: raw.stats.declared_rate_hz,
            measured_rate_hz: raw.stats.measured_rate_hz,
            gaps: raw.stats.gaps.len(),
            dropped_packets: raw.stats.dropped_packets,
            duplicates: raw.stats.duplicates,
            non_finite_rows: raw.stats.non_finite_rows,
            synchronized: sync.is_some(),
            sync_method: None,
            coverage_s: model.map(|m| {
                (
                    m.to_session(raw.device_time_s[0]),
                    m.to_session(*raw.device_time_s.last().unwrap_or(&0.0)),
                )
            }),
            offset_s: model.map(|m| m.offset_s),
            drift_ppm: model.map(|m| m.drift_ppm()),
            sync_events: sync.map_or((0, 0), |s| (s.fit.events, s.fit.rejected)),
            residual_ms,
            uncertainty_ms: sync.map(|s| s.uncertainty_ms),
            uncertainty_max_ms: sync.map(|s| s.uncertainty_max_ms),
            true_error_ms: None,
            sync_flagged: sync.is_none_or(|s| !s.notes.is_empty()),
            gap_spans,
        }
    }
}

/// An audio or video stream's findings.
#[derive(Clone, Debug, Serialize)]
pub struct MediaReport {
    /// File read.
    pub file: String,
    /// `audio` (a recorder) or `video` (a camera, synchronized through its sound track, or
    /// through its motion when it has none).
    pub kind: &'static str,
    /// Media length, seconds.
    pub duration_s: f64,
    /// Video frames indexed (video only).
    pub frames: Option<usize>,
    /// The clock model, when synchronized.
    pub model: Option<crate::sync::model::ClockModel>,
    /// Drift relative to the session clock, ppm.
    pub drift_ppm: Option<f64>,
    /// Sync events used.
    pub sync_events: usize,
    /// RMS and maximum sync residual, milliseconds.
    pub residual_ms: Option<(f64, f64)>,
    /// How it was synchronized: `claps` (its sound) or `motion` (a silent camera).
    pub sync_method: Option<&'static str>,
    /// Stated bound on its typical sync error, milliseconds.
    pub uncertainty_ms: Option<f64>,
    /// Stated bound on its sync error at the worst instant, milliseconds.
    pub uncertainty_max_ms: Option<f64>,
    /// Its true error (`--truth-from`, simulated sessions only).
    pub true_error_ms: Option<crate::sync::truth::TrueError>,
    /// Whether a warning names its synchronization as doubtful (or it is not synchronized).
    pub sync_flagged: bool,
}

/// The whole session's report.
#[derive(Clone, Debug, Serialize)]
pub struct IngestReport {
    /// Session id.
    pub session: String,
    /// Raw folder.
    pub raw_dir: String,
    /// Device whose clock is the session clock.
    pub reference: String,
    /// Grid rate, Hz.
    pub grid_hz: f64,
    /// Session length, seconds.
    pub duration_s: f64,
    /// Per IMU stream.
    pub streams: Vec<StreamReport>,
    /// Audio and video streams.
    pub media: Vec<MediaReport>,
    /// Every recoverable oddity.
    pub warnings: Vec<Warning>,
    /// The warnings the terminal summary repeats: doubts about a stream's clock or
    /// coverage (also in `warnings`).
    #[serde(skip)]
    pub highlights: Vec<String>,
}

impl IngestReport {
    /// A short terminal summary.
    #[must_use]
    pub fn summary(&self) -> String {
        let mut s = format!(
            "{}: {:.1} s, reference {}, {} streams\n",
            self.session,
            self.duration_s,
            self.reference,
            self.streams.len()
        );
        let truth = self.streams.iter().any(|r| r.true_error_ms.is_some());
        let true_max = |e: Option<crate::sync::truth::TrueError>| {
            if truth {
                e.map_or_else(|| "  -".into(), |e| format!(" {:>6.1}", e.max_ms))
            } else {
                String::new()
            }
        };
        s += "  position     rate(Hz) gaps dropped dup  covers (s)     drift(ppm) anchors resid rms/max (ms) ±ms typ/max";
        s += if truth { "  true max (ms)\n" } else { "\n" };
        let pm = |t: Option<f64>, w: Option<f64>| match (t, w) {
            (Some(t), Some(w)) => format!("{t:.1}/{w:.0}"),
            _ => "-".into(),
        };
        for r in &self.streams {
            let _ = writeln!(
                s,
                "  {:<12} {:>7}  {:>4} {:>7} {:>3}  {:>13} {:>10} {:>7}  {:>18} {:>12}{}",
                r.position.code(),
                r.measured_rate_hz.map_or("-".into(), |v| format!("{v:.2}")),
                r.gaps,
                r.dropped_packets,
                r.duplicates,
                r.coverage_s
                    .map_or("-".into(), |(a, b)| format!("{a:.0}–{b:.0}")),
                r.drift_ppm
                    .map_or("not synced".into(), |v| format!("{v:+.1}")),
                format!("{}/{}", r.sync_events.0, r.sync_events.1),
                r.residual_ms
                    .map_or("-".into(), |(a, b)| format!("{a:.1} / {b:.1}")),
                pm(r.uncertainty_ms, r.uncertainty_max_ms),
                true_max(r.true_error_ms),
            );
        }
        for m in &self.media {
            let _ = writeln!(
                s,
                "  {:<12} {:>7.1} s {}  {:>13} {:>10} {:>7}  {:>18} {:>12}{}",
                m.kind,
                m.duration_s,
                m.frames.map_or(String::new(), |f| format!("{f} frames")),
                "",
                m.drift_ppm
                    .map_or("not synced".into(), |v| format!("{v:+.1}")),
                format!("{}/0", m.sync_events),
                m.residual_ms
                    .map_or("-".into(), |(a, b)| format!("{a:.1} / {b:.1}")),
                pm(m.uncertainty_ms, m.uncertainty_max_ms),
                true_max(m.true_error_ms),
            );
        }
        for h in &self.highlights {
            let _ = writeln!(s, "  ! {h}");
        }
        let _ = writeln!(s, "  {} warnings", self.warnings.len());
        s
    }

    /// Per-sensor availability on the session clock: bars with gaps cut out.
    #[must_use]
    pub fn availability_svg(&self) -> String {
        let (w, row, left) = (900.0, 18.0, 110.0);
        let h = row * (self.streams.len() as f64 + 2.0);
        let x = |t: f64| left + (w - left - 10.0) * (t / self.duration_s.max(1e-9)).clamp(0.0, 1.0);
        let mut svg = Svg::new(w, h, 11);
        svg.text(
            4.0,
            13.0,
            "",
            &format!(
                "{} — sensor availability ({:.0} s)",
                self.session, self.duration_s
            ),
        );
        for (i, r) in self.streams.iter().enumerate() {
            let y = row * (i as f64 + 1.2);
            svg.text(4.0, y + 12.0, "", r.position.code());
            if let Some((a, b)) = r.coverage_s {
                svg.rect((x(a), y), (x(b) - x(a), row - 4.0), "fill=\"#4a8\"", None);
                for (ga, gb) in &r.gap_spans {
                    svg.rect(
                        (x(*ga), y),
                        ((x(*gb) - x(*ga)).max(1.0), row - 4.0),
                        "fill=\"#d33\"",
                        Some(&format!("gap {ga:.2}–{gb:.2} s")),
                    );
                }
            } else {
                svg.text(left, y + 12.0, "fill=\"#d33\"", "not synchronized");
            }
        }
        svg.finish()
    }
}

/// The opening sync gestures as every stream saw them, before alignment (first samples
/// together) and after (each stream's clock model; `reference_start` shifts the session
/// clock so both panels start at the reference's first sample): one normalized motion-envelope trace
/// per stream, the two panels side by side. Misaligned streams show their spikes apart.
#[must_use]
pub fn sync_svg(
    session: &str,
    reference_start: f64,
    streams: &[(BodyPosition, &RawImu, Option<ClockModel>)],
) -> String {
    let (panel_w, row, left, span) = (430.0, 16.0, 90.0, 14.0);
    let h = row * (streams.len() as f64 + 3.0);
    let mut svg = Svg::new(left + 2.0 * panel_w + 20.0, h, 10);
    svg.text(
        4.0,
        12.0,
        "",
        &format!("{session} — opening sync gestures (motion envelope), first {span} s"),
    )
    .text(left, 28.0, "", "before: first samples aligned")
    .text(
        left + panel_w + 10.0,
        28.0,
        "",
        "after: clock models applied",
    );
    for (i, (pos, raw, model)) in streams.iter().enumerate() {
        let y0 = row * (i as f64 + 2.0) + 4.0;
        svg.text(4.0, y0 + row * 0.7, "", pos.code());
        let dev = crate::sync::events::deviation(raw);
        let peak = dev.iter().take(600).fold(1e-6f32, |m, v| m.max(*v));
        for (panel, to_session) in [
            (0, Some(ClockModel::shift(-raw.device_time_s[0]))),
            (1, *model),
        ] {
            let Some(m) = to_session else { continue };
            let x0 = left + f64::from(panel) * (panel_w + 10.0);
            let points: Vec<(f64, f64)> = raw
                .device_time_s
                .iter()
                .zip(&dev)
                .filter_map(|(t, d)| {
                    let ts = m.to_session(*t) + if panel == 0 { 0.0 } else { reference_start };
                    (0.0..span).contains(&ts).then(|| {
                        (
                            x0 + panel_w * ts / span,
                            y0 + row * (1.0 - f64::from(d / peak).min(1.0)) * 0.9,
                        )
                    })
                })
                .collect();
            svg.polyline(&points, "stroke=\"#246\" stroke-width=\"0.8\"");
        }
    }
    svg.finish()
}
