//! Playing a span of the session audio with whatever player the machine has.

use narrated_dataset::{Interval, Timestamp};
use std::path::Path;
use std::process::{Command, Stdio};

/// Plays `span` of `audio` (the session's WAV on the session clock) with the first
/// player found (ffplay, aplay), in the background; returns the status-line message.
#[must_use]
pub fn play(audio: Option<&Path>, span: Interval) -> String {
    let Some(audio) = audio.filter(|p| p.is_file()) else {
        return "this session has no audio".into();
    };
    let Some(player) = ["ffplay", "aplay"].into_iter().find(|p| on_path(p)) else {
        return "no audio player found (install ffplay or aplay)".into();
    };
    let clip = std::env::temp_dir().join(format!("narrated-play-{}.wav", std::process::id()));
    let written = fs_err::read(audio).ok().and_then(|bytes| {
        let (x, rate) = narrated_dataset::wav::decode_pcm16_mono(&bytes)?;
        let at = |t: Timestamp| ((t.as_secs_f64() * rate).max(0.0) as usize).min(x.len());
        let pcm: Vec<i16> = x[at(span.start)..at(span.end)]
            .iter()
            .map(|v| (v.clamp(-1.0, 1.0) * 32767.0) as i16)
            .collect();
        narrated_dataset::write_atomic(
            &clip,
            &narrated_dataset::wav::encode_pcm16(&pcm, rate as u32),
        )
        .ok()
    });
    if written.is_none() {
        return "cannot read the session audio".into();
    }
    let mut cmd = Command::new(player);
    if player == "ffplay" {
        cmd.args(["-nodisp", "-autoexit", "-loglevel", "quiet"]);
    } else {
        cmd.arg("-q");
    }
    let spawned = cmd
        .arg(&clip)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn();
    match spawned {
        Ok(_) => format!("playing with {player}"),
        Err(e) => format!("{player} failed: {e}"),
    }
}

fn on_path(program: &str) -> bool {
    std::env::var_os("PATH")
        .is_some_and(|paths| std::env::split_paths(&paths).any(|d| d.join(program).is_file()))
}
