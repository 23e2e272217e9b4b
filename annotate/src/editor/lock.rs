//! One editor per session: `annotations/.lock`, created exclusively.
//!
//! The lock file names the holder (annotator, process id, host, since when). A second
//! editor is refused with that information. A lock left by a process that no longer
//! exists on this host (a crash, `kill -9`, a power cut) is stale: it is taken over, and
//! the caller is told. A lock from another host cannot be checked and is never broken
//! automatically.

use crate::editor::{EditError, Result};
use serde::{Deserialize, Serialize};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Lock file inside a session directory.
pub const LOCK_FILE: &str = "annotations/.lock";

/// Who holds a lock.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Holder {
    /// The annotator's name.
    pub annotator: String,
    /// Process id.
    pub pid: u32,
    /// Host name.
    pub host: String,
    /// RFC 3339 UTC.
    pub since: String,
}

/// A held session lock, released on drop.
#[derive(Debug)]
pub struct SessionLock {
    path: PathBuf,
    /// The stale holder this lock replaced, if any.
    pub replaced: Option<Holder>,
}

fn host() -> String {
    fs_err::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| fs_err::read_to_string("/etc/hostname"))
        .map_or_else(|_| "unknown".into(), |h| h.trim().to_owned())
}

fn alive(pid: u32) -> bool {
    Path::new("/proc").join(pid.to_string()).exists()
}

impl SessionLock {
    /// Takes the lock of the session at `session` for `annotator`.
    pub fn acquire(session: &Path, annotator: &str) -> Result<Self> {
        let path = session.join(LOCK_FILE);
        if let Some(dir) = path.parent() {
            fs_err::create_dir_all(dir)?;
        }
        let me = Holder {
            annotator: annotator.into(),
            pid: std::process::id(),
            host: host(),
            since: narrated_dataset::clock::now_rfc3339(),
        };
        let mut replaced = None;
        for _ in 0..2 {
            match fs_err::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    let text = serde_json::to_vec(&me).unwrap_or_default();
                    f.write_all(&text)?;
                    f.sync_all()?;
                    return Ok(Self { path, replaced });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let text = fs_err::read_to_string(&path).unwrap_or_default();
                    let holder: Option<Holder> = serde_json::from_str(&text).ok();
                    match holder {
                        Some(h) if h.host == me.host && !alive(h.pid) => {
                            fs_err::remove_file(&path)?;
                            replaced = Some(h);
                        }
                        Some(h) => {
                            return Err(EditError::Locked {
                                path,
                                holder: format!(
                                    "{} (pid {} on {}, since {})",
                                    h.annotator, h.pid, h.host, h.since
                                ),
                            });
                        }
                        None => {
                            return Err(EditError::Locked {
                                path,
                                holder:
                                    "an unreadable lock file (remove it if no editor is running)"
                                        .into(),
                            });
                        }
                    }
                }
                Err(e) => return Err(e.into()),
            }
        }
        Err(EditError::Locked {
            path,
            holder: "another editor that took the lock at the same moment".into(),
        })
    }
}

impl Drop for SessionLock {
    fn drop(&mut self) {
        let _ = fs_err::remove_file(&self.path);
    }
}
