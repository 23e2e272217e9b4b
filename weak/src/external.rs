//! External captioners: the paper's vision-language weak labels, from any model the lab
//! has, behind a small process protocol.
//!
//! The command (run through `sh -c`) receives on **stdin** one JSON object per line, one
//! per window of the session (default 10 s, hop 10 s):
//!
//! ```json
//! {"session": "P01_s1", "start_s": 20.0, "end_s": 30.0, "video": "/abs/video.mp4",
//!  "video_start_s": 26.7, "video_end_s": 36.7}
//! ```
//! (`start_s`/`end_s` on the session clock; `video_*` on the video file's own timeline,
//! through the camera's sync model, so the tool can seek or cut the clip itself; `video`
//! is null when the session has none). It answers on **stdout** with JSON lines
//!
//! ```json
//! {"start_s": 20.0, "end_s": 30.0, "caption": "a person pours water", "confidence": 0.7}
//! ```
//! (session clock; `confidence` optional, default 0.5). Each caption becomes an
//! `external:<name>` weak label classed by the taxonomy's head-verb mapping. A non-zero
//! exit, or a line that does not parse, is an error naming the line.

use crate::{Error, Result};
use narrated_dataset::{Interval, Taxonomy, WeakLabel};
use serde::{Deserialize, Serialize};
use std::io::Write as _;
use std::process::{Command, Stdio};

/// One window sent to the captioner.
#[derive(Clone, Debug, Serialize)]
pub struct Request {
    /// Session id.
    pub session: String,
    /// Window on the session clock, s.
    pub start_s: f64,
    /// Window end on the session clock, s.
    pub end_s: f64,
    /// The video file, if any.
    pub video: Option<String>,
    /// Window on the video's timeline, s.
    pub video_start_s: Option<f64>,
    /// Window end on the video's timeline, s.
    pub video_end_s: Option<f64>,
}

#[derive(Deserialize)]
struct Reply {
    start_s: f64,
    end_s: f64,
    caption: String,
    confidence: Option<f32>,
}

/// Runs `command` on `requests` and turns its captions into `external:<name>` labels.
///
/// # Errors
/// The command cannot start, exits non-zero, or prints a line that is not a caption.
pub fn run(
    command: &str,
    name: &str,
    requests: &[Request],
    taxonomy: &Taxonomy,
) -> Result<Vec<WeakLabel>> {
    let io = |source: std::io::Error| Error::CaptionerIo {
        command: command.to_owned(),
        source,
    };
    let bad_line = |line: usize, message: String| Error::CaptionerOutput {
        command: command.to_owned(),
        line,
        message,
    };
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(command)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(io)?;
    let mut input = String::new();
    for r in requests {
        input.push_str(
            &serde_json::to_string(r)
                .map_err(std::io::Error::other)
                .map_err(io)?,
        );
        input.push('\n');
    }
    let mut stdin = child
        .stdin
        .take()
        .ok_or_else(|| io(std::io::Error::other("no standard input to write to")))?;
    // Written from a thread: a captioner that answers while reading must not deadlock.
    let writer = std::thread::spawn(move || stdin.write_all(input.as_bytes()));
    let output = child.wait_with_output().map_err(io)?;
    let _ = writer.join();
    if !output.status.success() {
        return Err(Error::CaptionerFailed {
            command: command.to_owned(),
            status: output.status,
        });
    }
    let text = String::from_utf8_lossy(&output.stdout);
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let r: Reply = serde_json::from_str(line).map_err(|e| bad_line(n + 1, e.to_string()))?;
        if r.end_s.partial_cmp(&r.start_s) != Some(std::cmp::Ordering::Greater) {
            return Err(bad_line(
                n + 1,
                format!("end_s {} is not after start_s {}", r.end_s, r.start_s),
            ));
        }
        let m = taxonomy.map_narration(&r.caption);
        out.push(WeakLabel {
            source: format!("external:{name}"),
            interval: Interval::from_secs(r.start_s, r.end_s),
            label: r.caption,
            class_key: m.root,
            confidence: r.confidence.unwrap_or(0.5).clamp(0.0, 1.0),
        });
    }
    Ok(out)
}
