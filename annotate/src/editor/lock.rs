//! One editor per session: an OS file lock on `annotations/.lock`.
//!
//! The lock is the kernel's (`flock` through [`std::fs::File::try_lock`]), held for as
//! long as the editor keeps the file open, and released by the kernel when the process
//! ends however it ends (a crash, `kill -9`, a power cut): no staleness guess from process
//! ids, which are reused, and no race between two editors taking over the same stale lock
//! — exactly one `try_lock` succeeds. The file's content only *names* the holder
//! (annotator, process id, host, since when) so that a second editor can say who has the
//! session. A holder that did not release cleanly leaves its name behind; the next editor
//! takes the lock and tells its caller whom it replaced.
//!
//! Releasing removes the file (so a session without an editor has none). Because a second
//! editor may have opened the file just before it was removed, a lock is only taken on
//! the file that is still at the path (same device and inode), else the attempt repeats.

use crate::editor::{EditError, Result};
use serde::{Deserialize, Serialize};
use std::io::{Read as _, Seek as _, Write as _};
use std::os::unix::fs::MetadataExt as _;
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
    /// The open, locked file: the lock lives as long as it.
    file: fs_err::File,
    /// The holder that ended without releasing (whose name the file still held), if any.
    pub replaced: Option<Holder>,
}

fn host() -> String {
    fs_err::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| fs_err::read_to_string("/etc/hostname"))
        .map_or_else(|_| "unknown".into(), |h| h.trim().to_owned())
}

/// Whether `file` is still the file at `path` (not removed by a releasing holder).
fn still_at(file: &fs_err::File, path: &Path) -> std::io::Result<bool> {
    let (open, now) = (file.metadata()?, fs_err::symlink_metadata(path));
    Ok(now.is_ok_and(|m| m.dev() == open.dev() && m.ino() == open.ino()))
}

/// Attempts before giving up on a lock file that keeps being replaced under us.
const ATTEMPTS: usize = 8;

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
        for _ in 0..ATTEMPTS {
            let mut file = fs_err::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)?;
            match file.file().try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    let text = fs_err::read_to_string(&path).unwrap_or_default();
                    return Err(EditError::Locked {
                        path,
                        holder: serde_json::from_str::<Holder>(&text).map_or_else(
                            |_| "another editor (starting up or unnamed)".into(),
                            |h| {
                                format!(
                                    "{} (pid {} on {}, since {})",
                                    h.annotator, h.pid, h.host, h.since
                                )
                            },
                        ),
                    });
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(e.into()),
            }
            if !still_at(&file, &path)? {
                continue; // released and removed between our open and our lock
            }
            let mut left = String::new();
            file.read_to_string(&mut left)?;
            let replaced = serde_json::from_str::<Holder>(&left).ok();
            file.set_len(0)?;
            file.rewind()?;
            file.write_all(&serde_json::to_vec(&me).unwrap_or_default())?;
            file.sync_all()?;
            return Ok(Self {
                path,
                file,
                replaced,
            });
        }
        Err(EditError::Locked {
            path,
            holder: "other editors that keep taking and releasing it".into(),
        })
    }
}

impl Drop for SessionLock {
    fn drop(&mut self) {
        // Removed while still locked; the kernel releases the lock when `file` closes.
        let _ = fs_err::remove_file(&self.path);
        let _ = self.file.file().unlock();
    }
}
