//! The recorder and the camera of a session: synchronized by the claps the arm IMUs felt,
//! a camera without sound by its motion, then their reports and warnings.

use super::IngestOptions;
use crate::Result;
use crate::raw::{RawImu, Warning};
use crate::sync::imu::{StreamSync, SyncOptions};
use narrated_dataset::BodyPosition;
use narrated_dataset::sync::VideoIndex;
use std::path::{Path, PathBuf};

/// What the recorder and the camera gave: their reports, the recorder's audio on its
/// clock, the camera's frame index.
pub(super) struct Media {
    pub(super) reports: Vec<crate::report::MediaReport>,
    pub(super) recorder: Option<(crate::media::Audio, crate::sync::model::ClockModel)>,
    pub(super) video_index: Option<VideoIndex>,
}

/// Synchronizes every audio and video file of `raw_dir`: by the claps the arm IMUs felt,
/// a camera without sound by its motion.
pub(super) fn sync_media(
    raw_dir: &Path,
    streams: &[(BodyPosition, RawImu)],
    syncs: &[Option<StreamSync>],
    duration: f64,
    opts: &IngestOptions,
    warnings: &mut Vec<Warning>,
) -> Result<Media> {
    // Audio and video, synchronized through the claps the arm IMUs felt.
    let arms: Vec<(&RawImu, crate::sync::model::ClockModel, f64)> = streams
        .iter()
        .zip(syncs)
        .filter(|((p, _), _)| crate::sync::gestures::ARMS.contains(p))
        .filter_map(|((_, r), s)| s.as_ref().map(|s| (r, s.fit.model, s.uncertainty_ms)))
        .collect();
    let claps = crate::sync::audio::imu_claps(&arms, duration);
    let mut media = Vec::new();
    let mut recorder: Option<(crate::media::Audio, crate::sync::model::ClockModel)> = None;
    let mut video_index: Option<VideoIndex> = None;
    let synced: Vec<(&RawImu, crate::sync::model::ClockModel)> = streams
        .iter()
        .zip(syncs)
        .filter_map(|((_, r), s)| s.as_ref().map(|s| (r, s.fit.model)))
        .collect();
    let mut body: Option<crate::sync::xcorr::Envelope<'static>> = None;
    for (file, kind) in media_files(raw_dir)? {
        match media_stream(&file, kind, &claps, opts.sync.drift_bound_ppm) {
            Ok((mut report, audio, frames)) => {
                // A camera without sound (or whose claps were not heard): by its motion.
                if report.model.is_none()
                    && let Some((times, energy)) = &frames
                {
                    let env = body.get_or_insert_with(|| {
                        crate::sync::video::session_envelope(&synced, duration)
                    });
                    match crate::sync::video::align(
                        env,
                        times,
                        energy,
                        duration,
                        opts.sync.drift_bound_ppm,
                    ) {
                        Ok((f, u)) => {
                            report.uncertainty_ms = Some(u.typical_s * 1e3);
                            report.uncertainty_max_ms = Some(u.worst_s * 1e3);
                            report.model = Some(f.model);
                            report.drift_ppm = Some(f.model.drift_ppm());
                            report.sync_events = f.events;
                            report.residual_ms = residual_ms(&f);
                            report.sync_method = Some("motion");
                        }
                        Err(e) => warnings.push(Warning {
                            file: file.display().to_string(),
                            line: None,
                            message: format!("video not synchronized by motion either: {e}"),
                        }),
                    }
                }
                if let (Some(a), Some(m)) = (audio, report.model)
                    && kind == "audio"
                    && recorder.is_none()
                {
                    recorder = Some((a, m));
                }
                if let (Some(frames), Some(m)) = (frames, report.model) {
                    video_index = Some(VideoIndex {
                        file: file.strip_prefix(raw_dir).unwrap_or(&file).to_owned(),
                        clock: m,
                        frame_times_s: frames.0.iter().map(|t| m.to_session(*t)).collect(),
                        motion_energy: frames.1.iter().map(|&e| f64::from(e)).collect(),
                    });
                }
                if report.model.is_none() {
                    warnings.push(Warning {
                        file: file.display().to_string(),
                        line: None,
                        message: format!("{kind} not synchronized: no sync claps matched"),
                    });
                }
                media.push(report);
            }
            Err(e) => warnings.push(Warning {
                file: file.display().to_string(),
                line: None,
                message: format!("{kind} left out: {e}"),
            }),
        }
    }
    media_warnings(&mut media, &opts.sync, warnings);
    Ok(Media {
        reports: media,
        recorder,
        video_index,
    })
}

/// Warnings for media whose synchronization is less certain than the threshold or whose
/// drift is not physical.
fn media_warnings(
    media: &mut [crate::report::MediaReport],
    sync: &SyncOptions,
    warnings: &mut Vec<Warning>,
) {
    for m in media {
        let before = warnings.len();
        let warn = |message: String| Warning {
            file: m.file.clone(),
            line: None,
            message,
        };
        if let Some(d) = m.drift_ppm
            && d.abs() > sync.drift_bound_ppm
        {
            warnings.push(warn(format!(
                "{}: clock drift {d:+.0} ppm is outside ±{:.0} ppm",
                m.kind, sync.drift_bound_ppm
            )));
        }
        if let (Some(t), Some(w)) = (m.uncertainty_ms, m.uncertainty_max_ms)
            && let Some(note) = crate::sync::imu::uncertainty_note(m.kind, t, w, sync)
        {
            warnings.push(warn(note));
        }
        m.sync_flagged = m.model.is_none() || warnings.len() > before;
    }
}

/// Audio and video files of a raw session, by extension.
fn media_files(raw_dir: &Path) -> Result<Vec<(PathBuf, &'static str)>> {
    let mut out: Vec<(PathBuf, &'static str)> = fs_err::read_dir(raw_dir)?
        .filter_map(std::result::Result::ok)
        .map(|e| e.path())
        .filter_map(|p| {
            let ext = p.extension()?.to_string_lossy().to_ascii_lowercase();
            let kind = match ext.as_str() {
                "wav" | "flac" | "m4a" | "mp3" | "ogg" => "audio",
                "mp4" | "mov" | "mkv" | "avi" | "webm" => "video",
                _ => return None,
            };
            Some((p, kind))
        })
        .collect();
    out.sort();
    Ok(out)
}

/// Decodes one media file's sound, synchronizes it through the claps, and (video) indexes
/// its frame times and motion energy.
fn media_stream(
    file: &Path,
    kind: &'static str,
    claps: &crate::sync::audio::SessionClaps,
    drift_bound_ppm: f64,
) -> Result<MediaOutcome> {
    let audio = crate::media::decode_audio(file)?;
    let frames = if kind == "video" {
        Some(crate::media::video_motion(file)?)
    } else {
        None
    };
    let fit = audio
        .as_ref()
        .and_then(|a| crate::sync::audio::align(a, claps, drift_bound_ppm).ok());
    let (fit, uncertainty) = fit.unzip();
    let duration_s = audio.as_ref().map_or(0.0, |a| {
        a.samples.len() as f64 / f64::from(crate::media::AUDIO_RATE)
    });
    let report = crate::report::MediaReport {
        file: file.display().to_string(),
        kind,
        duration_s,
        frames: frames.as_ref().map(|f| f.0.len()),
        model: fit.as_ref().map(|f| f.model),
        drift_ppm: fit.as_ref().map(|f| f.model.drift_ppm()),
        sync_events: fit.as_ref().map_or(0, |f| f.events),
        residual_ms: fit.as_ref().and_then(residual_ms),
        sync_method: fit.as_ref().map(|_| "claps"),
        uncertainty_ms: uncertainty.map(|u| u.typical_s * 1e3),
        uncertainty_max_ms: uncertainty.map(|u| u.worst_s * 1e3),
        true_error_ms: None,
        sync_flagged: false,
    };
    Ok((report, audio, frames))
}

/// RMS and maximum residual of a fit, milliseconds.
fn residual_ms(f: &crate::sync::model::Fit) -> Option<(f64, f64)> {
    let r = &f.residuals_s;
    (!r.is_empty()).then(|| {
        (
            (r.iter().map(|x| x * x).sum::<f64>() / r.len() as f64).sqrt() * 1e3,
            r.iter().fold(0.0f64, |m, x| m.max(x.abs())) * 1e3,
        )
    })
}

/// The recorder's sound on the session clock: 16 kHz mono 16-bit PCM from session time 0.
pub(super) fn session_wav(
    audio: &crate::media::Audio,
    model: &crate::sync::model::ClockModel,
    duration: f64,
) -> Vec<u8> {
    let rate = f64::from(crate::media::AUDIO_RATE);
    let n = (duration * rate) as usize;
    let pcm: Vec<i16> = (0..n)
        .map(|k| {
            let media = model.to_device(k as f64 / rate);
            let x = (media - audio.start_s) * rate;
            let i = x.floor();
            if i < 0.0 || i as usize + 1 >= audio.samples.len() {
                return 0;
            }
            let (i, w) = (i as usize, (x - i) as f32);
            let v = audio.samples[i] * (1.0 - w) + audio.samples[i + 1] * w;
            (v.clamp(-1.0, 1.0) * 32767.0).round() as i16
        })
        .collect();
    narrated_dataset::wav::encode_pcm16(&pcm, crate::media::AUDIO_RATE)
}

/// One media file's report, its decoded audio, and (video) its frame times and motion
/// energy.
type MediaOutcome = (
    crate::report::MediaReport,
    Option<crate::media::Audio>,
    Option<(Vec<f64>, Vec<f32>)>,
);
