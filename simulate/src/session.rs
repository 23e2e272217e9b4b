//! Simulating whole sessions: participants, scripts, sensors, and the raw folder a lab
//! would copy off its devices.
//!
//! ```text
//! OUT/<participant>_s1/
//!   imu/<DeviceTag>.csv   Movella DOT CSV exports (format dot-csv or both)
//!   imu.mcap              ROS 2 sensor_msgs/msg/Imu, one topic per sensor (mcap or both)
//!   sensors.toml          device tag / MAC → body position
//!   session.toml          participant, session, date, consent flags
//!   truth.json            ground truth (never read by ingest)
//! ```
//! Each session folder is assembled under a temporary name and renamed into place when
//! complete, so an interrupted run leaves no half-written session.

use crate::dot_csv::{self, DotHeader, Orientation};
use crate::imu::{self, Imperfections, Recording, SensorSpec};
use crate::participant::Participant;
use crate::script::{self, Script};
use crate::truth::{self, Truth};
use crate::{Error, Result};
use narrated_dataset::rng::SplitMix64;
use narrated_dataset::{BodyPosition, Progress, SensorMap, SensorMapEntry, write_atomic};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Which IMU file formats to write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// One Movella DOT CSV per sensor.
    DotCsv,
    /// One MCAP file with a topic per sensor.
    Mcap,
    /// Both.
    Both,
}

/// What to simulate.
#[derive(Clone, Debug)]
#[allow(clippy::struct_excessive_bools)] // independent output switches
pub struct Options {
    /// Number of participants (one session each).
    pub participants: usize,
    /// Length of each session, minutes.
    pub minutes: f64,
    /// Seed; the same seed gives byte-identical output.
    pub seed: u64,
    /// Sensor positions worn.
    pub positions: Vec<BodyPosition>,
    /// IMU file formats.
    pub format: Format,
    /// Hardware imperfections.
    pub imperfections: Imperfections,
    /// Probability that one sensor of a session fails part-way.
    pub fail_probability: f64,
    /// Write `audio.wav` (speech needs espeak-ng).
    pub audio: bool,
    /// Write `video.mp4` (with its audio track when `audio` is on).
    pub video: bool,
}

/// The consent a participant gave (read by release builds).
#[derive(Clone, Debug, Serialize)]
#[allow(clippy::struct_excessive_bools)] // consent is a set of independent yes/no answers
pub struct Consent {
    /// IMU data and annotations may be released.
    pub data_release: bool,
    /// Transcripts of the participant's speech may be released.
    pub transcript_release: bool,
    /// Raw audio may leave the lab.
    pub audio_release: bool,
    /// Raw video may leave the lab.
    pub video_release: bool,
    /// The participant withdrew consent: nothing of theirs may be released.
    pub withdrawn: bool,
}

#[derive(Serialize)]
struct SessionToml<'a> {
    participant: &'a str,
    session: &'a str,
    date: String,
    consent: Consent,
}

/// Everything simulated for one session, before it is written.
pub struct SimulatedSession {
    /// Session id (folder name).
    pub id: String,
    /// Who.
    pub participant: Participant,
    /// What they did.
    pub script: Script,
    /// The sensors and what each recorded.
    pub sensors: Vec<(SensorSpec, Recording)>,
    /// Consent flags.
    pub consent: Consent,
    /// Recording date.
    pub date: String,
    /// The session's seed stream.
    pub rng: SplitMix64,
}

/// Simulates participant `n` (1-based) without writing anything.
#[must_use]
pub fn simulate_session(opts: &Options, n: usize) -> SimulatedSession {
    let rng = SplitMix64::new(opts.seed).fork(n as u64);
    let participant = Participant::draw(n, &mut rng.fork(1));
    let style = participant.style();
    let body = participant.body();
    let script = script::generate(rng.fork(2).next_u64(), &style, &body, opts.minutes);
    let mut srng = rng.fork(3);
    let mut specs: Vec<SensorSpec> = opts
        .positions
        .iter()
        .enumerate()
        .map(|(i, &p)| {
            imu::draw_spec(
                &mut srng.fork(i as u64),
                p,
                i,
                script.duration,
                &opts.imperfections,
            )
        })
        .collect();
    if !specs.is_empty() && srng.chance(opts.fail_probability) {
        let i = srng.below(specs.len());
        specs[i].end_s = script.duration * srng.range(0.3, 0.8);
        specs[i].failed = true;
    }
    // Sensors are independent: record them in parallel, each with its own RNG stream.
    let threads = std::thread::available_parallelism()
        .map_or(1, std::num::NonZero::get)
        .min(specs.len().max(1));
    let mut recordings: Vec<Option<Recording>> = vec![None; specs.len()];
    std::thread::scope(|scope| {
        for (chunk_i, chunk) in recordings
            .chunks_mut(specs.len().div_ceil(threads).max(1))
            .enumerate()
        {
            let (specs, script, style, body, imp, rng) =
                (&specs, &script, &style, &body, &opts.imperfections, &rng);
            let base = chunk_i * specs.len().div_ceil(threads).max(1);
            scope.spawn(move || {
                for (j, slot) in chunk.iter_mut().enumerate() {
                    let i = base + j;
                    let mut r = rng.fork(1000 + i as u64);
                    *slot = Some(imu::record(script, style, body, &specs[i], imp, &mut r));
                }
            });
        }
    });
    let sensors = specs
        .into_iter()
        .zip(recordings.into_iter().map(Option::unwrap_or_default))
        .collect();
    let mut crng = rng.fork(4);
    let consent = Consent {
        data_release: true,
        transcript_release: crng.chance(0.85),
        audio_release: false,
        video_release: false,
        withdrawn: crng.chance(0.05),
    };
    let date = format!("2026-03-{:02}", 2 + (n - 1) % 27);
    SimulatedSession {
        id: format!("{}_s1", participant.id),
        participant,
        script,
        sensors,
        consent,
        date,
        rng,
    }
}

/// Simulates and writes every session into `out`; returns the session folders.
pub fn simulate(opts: &Options, out: &Path, progress: &dyn Progress) -> Result<Vec<PathBuf>> {
    if opts.participants == 0
        || opts.positions.is_empty()
        || opts.minutes.is_nan()
        || opts.minutes <= 0.0
    {
        return Err(Error::Invalid(
            "need at least one participant, one position and a positive length".into(),
        ));
    }
    fs_err::create_dir_all(out)?;
    progress.start("simulate", Some(opts.participants as u64));
    let mut dirs = Vec::new();
    for n in 1..=opts.participants {
        let session = simulate_session(opts, n);
        dirs.push(write_session(&session, opts, out)?);
        progress.advance(1);
    }
    progress.finish();
    Ok(dirs)
}

/// Writes one simulated session folder (atomically, as a whole).
pub fn write_session(s: &SimulatedSession, opts: &Options, out: &Path) -> Result<PathBuf> {
    let target = out.join(&s.id);
    if target.exists() {
        return Err(Error::Output {
            path: target,
            message: "already exists; choose another --out or remove it".into(),
        });
    }
    let staged = narrated_dataset::StagedDir::new(&target)?;
    write_contents(s, opts, staged.path())?;
    staged.commit()?;
    Ok(target)
}

#[allow(clippy::too_many_lines)] // every file of the folder, in the order a lab writes them
fn write_contents(s: &SimulatedSession, opts: &Options, dir: &Path) -> Result<()> {
    let mut frng = s.rng.fork(5);
    let mut files: Vec<(Option<String>, Orientation, bool)> = Vec::new();
    if matches!(opts.format, Format::DotCsv | Format::Both) {
        fs_err::create_dir_all(dir.join("imu"))?;
    }
    for (spec, rec) in &s.sensors {
        let orientation = if frng.chance(0.15) {
            Orientation::Euler
        } else {
            Orientation::Quaternion
        };
        let zero_first_row = frng.chance(0.3);
        let file = if matches!(opts.format, Format::DotCsv | Format::Both) {
            let header = DotHeader {
                tag: spec.tag.clone(),
                firmware: if orientation == Orientation::Euler {
                    "2.4.1".into()
                } else {
                    "2.6.0".into()
                },
                start_time: format!("{} 09:00:00.000 (UTC)", s.date),
                orientation,
                zero_first_row,
            };
            let rel = format!("imu/{}.csv", spec.tag);
            write_atomic(dir.join(&rel), dot_csv::render(&header, rec).as_bytes())?;
            Some(rel)
        } else {
            None
        };
        files.push((file, orientation, zero_first_row));
    }
    if matches!(opts.format, Format::Mcap | Format::Both) {
        crate::mcap_writer::write(&dir.join("imu.mcap"), &s.sensors)?;
    }

    let map = SensorMap::new(
        s.sensors
            .iter()
            .map(|(spec, _)| SensorMapEntry {
                tag: spec.tag.clone(),
                mac: Some(spec.mac.clone()),
                position: spec.position,
            })
            .collect(),
        &dir.join("sensors.toml"),
    )?;
    write_atomic(
        dir.join("sensors.toml"),
        format!(
            "# Which device was worn where (written by the lab before the session).\n{}",
            map.to_toml_string()
        )
        .as_bytes(),
    )?;
    let session_toml = SessionToml {
        participant: &s.participant.id,
        session: &s.id,
        date: s.date.clone(),
        consent: s.consent.clone(),
    };
    let text = toml::to_string(&session_toml).map_err(|e| Error::Invalid(e.to_string()))?;
    write_atomic(dir.join("session.toml"), text.as_bytes())?;

    let mut narrations: Vec<truth::SpokenNarration> = s
        .script
        .utterances
        .iter()
        .map(|u| truth::SpokenNarration {
            start: u.start,
            end: u.start,
            text: u.text.clone(),
            words: Vec::new(),
        })
        .collect();
    let mut audio_truth = None;
    let mut video_truth = None;
    let scene = if opts.audio || opts.video {
        Some(sound_scene(s, opts.audio)?)
    } else {
        None
    };
    if let Some(scene) = &scene {
        for (n, sp) in narrations.iter_mut().zip(&scene.speech) {
            n.start = sp.start;
            n.end = sp.end();
            n.words = sp
                .words
                .iter()
                .map(|(a, b, w)| truth::SpokenWord {
                    start: sp.start + a,
                    end: sp.start + b,
                    text: w.clone(),
                })
                .collect();
        }
    }
    if opts.audio
        && let Some(scene) = &scene
    {
        let mut arng = s.rng.fork(6);
        let clock = imu::Clock {
            offset_s: arng.range(1.0, 10.0),
            drift_ppm: arng.range(-60.0, 60.0),
        };
        let pcm = scene.record(&clock, s.script.duration + 1.0, &mut arng);
        write_atomic(
            dir.join("audio.wav"),
            &crate::audio::wav_bytes(&pcm, crate::audio::AUDIO_RATE),
        )?;
        audio_truth = Some(truth::MediaTruth {
            file: "audio.wav".into(),
            clock,
            rate: f64::from(crate::audio::AUDIO_RATE),
        });
    }
    if opts.video {
        let mut vrng = s.rng.fork(7);
        let clock = imu::Clock {
            offset_s: vrng.range(2.0, 20.0),
            drift_ppm: vrng.range(-40.0, 40.0),
        };
        crate::video::write(
            &dir.join("video.mp4"),
            s,
            &clock,
            scene.as_ref().filter(|_| opts.audio),
            &mut vrng,
        )?;
        video_truth = Some(truth::MediaTruth {
            file: "video.mp4".into(),
            clock,
            rate: crate::video::FPS,
        });
    }
    let imu_truth = s
        .sensors
        .iter()
        .zip(&files)
        .map(|((spec, rec), (file, orientation, zero))| {
            truth::imu(spec, rec, file.clone(), *orientation, *zero)
        })
        .collect();
    let truth = Truth {
        format: truth::TRUTH_FORMAT,
        session: s.id.clone(),
        participant: &s.participant,
        seed: opts.seed,
        duration_s: s.script.duration,
        streams: truth::Streams {
            imu: imu_truth,
            video: video_truth,
            audio_recorder: audio_truth,
        },
        events: truth::events(&s.script),
        stories: &s.script.stories,
        narrations,
        sync: truth::Sync {
            claps: &s.script.claps,
            jumps: &s.script.jumps,
        },
    };
    let mut json = serde_json::to_vec_pretty(&truth).map_err(|e| Error::Invalid(e.to_string()))?;
    json.push(b'\n');
    write_atomic(dir.join("truth.json"), &json)?;
    Ok(())
}

/// The participant's voice.
fn voice(s: &SimulatedSession) -> crate::audio::Voice {
    let mut r = s.rng.fork(8);
    let variants = [
        "en-us", "en-us+m3", "en-us+f3", "en-us+m7", "en-us+f2", "en",
    ];
    crate::audio::Voice {
        name: variants[r.below(variants.len())].to_owned(),
        speed_wpm: 140 + r.below(30) as u32,
        pitch: 35 + r.below(30) as u32,
    }
}

/// Synthesizes the narration (when `speech`) and places the claps: the sound field that
/// both the recorder and the camera's microphone hear.
fn sound_scene(s: &SimulatedSession, speech: bool) -> Result<crate::audio::SoundScene> {
    let mut out = Vec::new();
    if speech {
        let v = voice(s);
        let mut pauses = s.rng.fork(9);
        let mut not_before = f64::NEG_INFINITY;
        for u in &s.script.utterances {
            let spoken = crate::audio::speak_words(&u.text, &v, &mut pauses)?;
            let start = u.start.max(not_before);
            let sp = crate::audio::Speech {
                start,
                text: u.text.clone(),
                words: spoken.words,
                samples: spoken.samples,
                rate: spoken.rate,
            };
            not_before = sp.end() + 0.5;
            out.push(sp);
        }
    }
    Ok(crate::audio::SoundScene {
        speech: out,
        claps: s.script.claps.clone(),
    })
}
