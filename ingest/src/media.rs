//! Audio from any container ffmpeg reads (the recorder's WAV, the camera's MP4 track):
//! decoded and resampled to 16 kHz mono f32, with the media time of its first sample.

use crate::{Error, Result};
use ffmpeg_next as ff;
use std::path::{Path, PathBuf};

/// The rate audio is decoded and kept at: the store's.
pub use narrated_dataset::wav::SESSION_AUDIO_RATE as AUDIO_RATE;

/// A decoded audio stream on its own (media) clock.
#[derive(Clone, Debug)]
pub struct Audio {
    /// The file.
    pub source: PathBuf,
    /// Media time of the first sample, seconds.
    pub start_s: f64,
    /// Mono samples at [`AUDIO_RATE`].
    pub samples: Vec<f32>,
}

impl Audio {
    /// Media time of sample `k`.
    #[must_use]
    pub fn time(&self, k: usize) -> f64 {
        self.start_s + k as f64 / f64::from(AUDIO_RATE)
    }
}

/// Decodes the best audio stream of `path`; `Ok(None)` when the file has none.
pub fn decode_audio(path: &Path) -> Result<Option<Audio>> {
    let err = |e: ff::Error| Error::File {
        path: path.to_owned(),
        message: format!("ffmpeg: {e}"),
    };
    ff::init().map_err(err)?;
    ff::util::log::set_level(ff::util::log::Level::Fatal);
    let mut input = ff::format::input(&path).map_err(err)?;
    let Some(stream) = input.streams().best(ff::media::Type::Audio) else {
        return Ok(None);
    };
    let index = stream.index();
    let tb = stream.time_base();
    let ctx = ff::codec::context::Context::from_parameters(stream.parameters()).map_err(err)?;
    let mut decoder = ctx.decoder().audio().map_err(err)?;
    let mut resampler: Option<ff::software::resampling::Context> = None;
    let mut samples: Vec<f32> = Vec::new();
    let mut start_s: Option<f64> = None;
    let mut frame = ff::frame::Audio::empty();
    let mut out = ff::frame::Audio::empty();
    let mut receive = |decoder: &mut ff::decoder::Audio,
                       resampler: &mut Option<ff::software::resampling::Context>,
                       samples: &mut Vec<f32>,
                       start_s: &mut Option<f64>|
     -> Result<()> {
        while decoder.receive_frame(&mut frame).is_ok() {
            if start_s.is_none() {
                *start_s = Some(frame.pts().map_or(0.0, |p| p as f64 * f64::from(tb)));
            }
            // Raw PCM (WAV) frames may carry no layout: give them the default for their
            // channel count, on every frame, so the resampler sees one consistent input.
            if frame.channel_layout().is_empty() {
                frame.set_channel_layout(ff::ChannelLayout::default(i32::from(frame.channels())));
            }
            if resampler.is_none() {
                let layout = frame.channel_layout();
                *resampler = Some(
                    ff::software::resampling::Context::get(
                        frame.format(),
                        layout,
                        frame.rate(),
                        ff::format::Sample::F32(ff::format::sample::Type::Packed),
                        ff::ChannelLayout::MONO,
                        AUDIO_RATE,
                    )
                    .map_err(err)?,
                );
            }
            if let Some(r) = resampler.as_mut() {
                r.run(&frame, &mut out).map_err(err)?;
                samples.extend_from_slice(&out.plane::<f32>(0)[..out.samples()]);
            }
        }
        Ok(())
    };
    for (s, packet) in input.packets() {
        if s.index() == index {
            decoder.send_packet(&packet).map_err(err)?;
            receive(&mut decoder, &mut resampler, &mut samples, &mut start_s)?;
        }
    }
    decoder.send_eof().map_err(err)?;
    receive(&mut decoder, &mut resampler, &mut samples, &mut start_s)?;
    if let Some(r) = resampler.as_mut() {
        while let Ok(Some(_)) = r.flush(&mut out) {
            samples.extend_from_slice(&out.plane::<f32>(0)[..out.samples()]);
            if out.samples() == 0 {
                break;
            }
        }
    }
    if samples.is_empty() {
        return Err(Error::File {
            path: path.to_owned(),
            message: "the audio track is empty".into(),
        });
    }
    Ok(Some(Audio {
        source: path.to_owned(),
        start_s: start_s.unwrap_or(0.0),
        samples,
    }))
}

/// Sharp onsets (claps): instants where the signal jumps from quiet to loud, at least
/// 0.1 s apart. Returns media times.
///
/// The envelope is the peak per millisecond. An onset is a millisecond at least
/// [`ONSET_LEVEL`] loud and [`ONSET_JUMP`] times louder than anything 20–50 ms before it:
/// the 20 ms gap admits an attack smeared backwards, as AAC's pre-echo smears a clap
/// over up to a frame's transform window (with a 3 ms gap, a third of the simulated
/// cameras with sound missed a clap and fell back to their motion, and a tenth of the rest
/// to offset only: `docs/notes/experiments.md`). Its time is the first
/// sample at half the peak of the 10 ms that follow, looked for from 20 ms before: the
/// steep front of the clap, not the pre-echo's ramp nor the first loud bin.
#[must_use]
pub fn onsets(audio: &Audio, from_s: f64, to_s: f64) -> Vec<f64> {
    const GAP: usize = 20;
    const QUIET: usize = 50;
    let bin = (AUDIO_RATE / 1000) as usize; // 1 ms
    let env: Vec<f32> = audio
        .samples
        .chunks(bin)
        .map(|c| c.iter().fold(0.0f32, |m, v| m.max(v.abs())))
        .collect();
    let mut out: Vec<f64> = Vec::new();
    for k in QUIET..env.len() {
        let t = audio.time(k * bin);
        if t < from_s || t > to_s || env[k] < ONSET_LEVEL {
            continue;
        }
        let before = env[k - QUIET..k - GAP]
            .iter()
            .fold(0.0f32, |m, v| m.max(*v));
        if env[k] <= ONSET_JUMP * before || out.last().is_some_and(|l| t - l <= 0.1) {
            continue;
        }
        let peak = env[k..(k + 10).min(env.len())]
            .iter()
            .fold(0.0f32, |m, v| m.max(*v));
        let from = (k - GAP) * bin;
        let to = ((k + 10) * bin).min(audio.samples.len());
        let i = audio.samples[from..to]
            .iter()
            .position(|v| v.abs() >= 0.5 * peak)
            .unwrap_or(0);
        out.push(audio.time(from + i));
    }
    out
}

/// An onset is at least this loud (full scale 1)…
const ONSET_LEVEL: f32 = 0.2;
/// …and this many times louder than the quiet before it.
const ONSET_JUMP: f32 = 6.0;

/// Every video frame's presentation time (media seconds) and its motion energy: the mean
/// absolute difference, in [0, 1], between the frame's luma and the previous frame's, at a
/// reduced resolution (4 × 4 block means). Decodes frame by frame, keeping only the
/// previous small frame: memory does not grow with the video.
pub fn video_motion(path: &Path) -> Result<(Vec<f64>, Vec<f32>)> {
    let err = |e: ff::Error| Error::File {
        path: path.to_owned(),
        message: format!("ffmpeg: {e}"),
    };
    ff::init().map_err(err)?;
    let mut input = ff::format::input(&path).map_err(err)?;
    let Some(stream) = input.streams().best(ff::media::Type::Video) else {
        return Err(Error::File {
            path: path.to_owned(),
            message: "no video stream".into(),
        });
    };
    let (index, tb) = (stream.index(), f64::from(stream.time_base()));
    let ctx = ff::codec::context::Context::from_parameters(stream.parameters()).map_err(err)?;
    let mut decoder = ctx.decoder().video().map_err(err)?;
    let mut frame = ff::frame::Video::empty();
    let (mut times, mut energy) = (Vec::new(), Vec::new());
    let mut prev: Option<Vec<f32>> = None;
    let mut take = |decoder: &mut ff::decoder::Video,
                    times: &mut Vec<f64>,
                    energy: &mut Vec<f32>,
                    prev: &mut Option<Vec<f32>>| {
        while decoder.receive_frame(&mut frame).is_ok() {
            let (w, h) = (frame.width() as usize, frame.height() as usize);
            let stride = frame.stride(0);
            let y = frame.data(0);
            let (bw, bh) = (w / 4, h / 4);
            let mut small = vec![0.0f32; bw * bh];
            for by in 0..bh {
                for bx in 0..bw {
                    let mut sum = 0u32;
                    for dy in 0..4 {
                        let row = &y
                            [(by * 4 + dy) * stride + bx * 4..(by * 4 + dy) * stride + bx * 4 + 4];
                        sum += row.iter().map(|v| u32::from(*v)).sum::<u32>();
                    }
                    small[by * bw + bx] = sum as f32 / (16.0 * 255.0);
                }
            }
            let e = prev
                .as_ref()
                .filter(|p| p.len() == small.len())
                .map_or(0.0, |p| {
                    p.iter()
                        .zip(&small)
                        .map(|(a, b)| (a - b).abs())
                        .sum::<f32>()
                        / small.len() as f32
                });
            times.push(frame.pts().map_or(times.len() as f64, |p| p as f64 * tb));
            energy.push(e);
            *prev = Some(small);
        }
    };
    for (s, packet) in input.packets() {
        if s.index() == index {
            decoder.send_packet(&packet).map_err(err)?;
            take(&mut decoder, &mut times, &mut energy, &mut prev);
        }
    }
    decoder.send_eof().map_err(err)?;
    take(&mut decoder, &mut times, &mut energy, &mut prev);
    Ok((times, energy))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three seconds of faint noise with sounds added: `(start s, rise s, peak)`, each
    /// rising linearly to its peak and decaying over 30 ms.
    fn audio(sounds: &[(f64, f64, f32)]) -> Audio {
        let rate = f64::from(AUDIO_RATE);
        let n = (3.0 * rate) as usize;
        let samples = (0..n)
            .map(|k| {
                let t = k as f64 / rate;
                let noise = 0.01 * ((k * 7919 % 97) as f32 / 97.0 - 0.5);
                let sound: f32 = sounds
                    .iter()
                    .map(|&(at, rise, peak)| {
                        let top = at + rise;
                        let gain = if t < at {
                            0.0
                        } else if t < top {
                            (t - at) / rise.max(1e-9)
                        } else {
                            (-(t - top) / 0.03).exp()
                        };
                        peak * gain as f32
                    })
                    .sum();
                // A tone under the envelope, as a clap's sound is not a DC step.
                noise + sound * if k % 2 == 0 { 1.0 } else { -1.0 }
            })
            .collect();
        Audio {
            source: "test.wav".into(),
            start_s: 10.0,
            samples,
        }
    }

    #[test]
    fn sharp_and_pre_echoed_claps_are_onsets_and_a_slow_swell_is_not() {
        // A sharp clap, one whose attack the codec smeared over 12 ms, a swelling vowel.
        let a = audio(&[(0.5, 0.0005, 0.6), (0.9, 0.012, 0.6), (1.8, 0.2, 0.6)]);
        let found = onsets(&a, 10.0, 13.0);
        assert_eq!(found.len(), 2, "{found:?}");
        // Each at its steep front: the sharp one where it starts, the smeared one where
        // it passes half its peak.
        assert!((found[0] - 10.5).abs() < 0.001, "{found:?}");
        assert!((found[1] - 10.906).abs() < 0.001, "{found:?}");
        // The window is honoured.
        assert_eq!(onsets(&a, 10.7, 13.0).len(), 1);
    }
}
