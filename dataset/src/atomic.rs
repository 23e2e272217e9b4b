//! Crash-safe file replacement: write a temporary sibling, fsync it, rename it over the
//! target, fsync the directory. A reader sees the old file or the new one, never half.

use crate::Result;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// A file being written in place of `target`; nothing is visible until [`commit`].
///
/// Dropping it without committing removes the temporary file.
///
/// [`commit`]: AtomicFile::commit
#[derive(Debug)]
pub struct AtomicFile {
    target: PathBuf,
    tmp: PathBuf,
    file: Option<io::BufWriter<fs_err::File>>,
}

impl AtomicFile {
    /// Starts writing a replacement for `target` (its folder must exist).
    pub fn create(target: impl AsRef<Path>) -> Result<Self> {
        let target = target.as_ref().to_owned();
        let name = target
            .file_name()
            .map_or_else(|| "file".into(), |n| n.to_string_lossy());
        let tmp = target.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
        let file = fs_err::File::create(&tmp)?;
        Ok(Self {
            target,
            tmp,
            file: Some(io::BufWriter::with_capacity(1 << 20, file)),
        })
    }

    /// Flushes, fsyncs and renames the file into place, then fsyncs the folder so the
    /// rename itself survives a power cut.
    pub fn commit(mut self) -> Result<()> {
        let Some(writer) = self.file.take() else {
            return Ok(());
        };
        let file = writer
            .into_inner()
            .map_err(io::IntoInnerError::into_error)?;
        file.sync_all()?;
        drop(file);
        fs_err::rename(&self.tmp, &self.target)?;
        sync_dir(&self.target)?;
        Ok(())
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        match &mut self.file {
            Some(f) => f.write(buf),
            None => Err(io::Error::other("atomic file already committed")),
        }
    }

    fn flush(&mut self) -> io::Result<()> {
        match &mut self.file {
            Some(f) => f.flush(),
            None => Ok(()),
        }
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            // Best effort: an uncommitted temp file is garbage, never data.
            let _ = fs_err::remove_file(&self.tmp);
        }
    }
}

/// Fsyncs the folder holding `path` (a no-op where folders cannot be opened).
fn sync_dir(path: &Path) -> io::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    match fs_err::File::open(dir) {
        Ok(d) => d.sync_all(),
        Err(_) => Ok(()),
    }
}

/// Atomically replaces `target` with `bytes`.
pub fn write_atomic(target: impl AsRef<Path>, bytes: &[u8]) -> Result<()> {
    let mut f = AtomicFile::create(target)?;
    f.write_all(bytes)?;
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uncommitted_writes_leave_no_trace() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("a.txt");
        write_atomic(&target, b"old").unwrap();
        {
            let mut f = AtomicFile::create(&target).unwrap();
            f.write_all(b"new but abandoned").unwrap();
        }
        assert_eq!(fs_err::read(&target).unwrap(), b"old");
        let names: Vec<_> = fs_err::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("a.txt")]);
        write_atomic(&target, b"new").unwrap();
        assert_eq!(fs_err::read(&target).unwrap(), b"new");
    }
}

/// A folder built under a temporary sibling name and renamed into place when complete:
/// readers see no folder or the whole folder, never a half-written one. Dropping it
/// without [`commit`](StagedDir::commit) removes the partial work.
#[derive(Debug)]
pub struct StagedDir {
    target: PathBuf,
    staging: PathBuf,
    committed: bool,
}

impl StagedDir {
    /// Starts building `target`, which must not exist or be an empty folder.
    pub fn new(target: &Path) -> Result<Self> {
        if target.exists() && fs_err::read_dir(target)?.next().is_some() {
            return Err(crate::Error::invalid(
                target,
                "out",
                "exists and is not empty; choose a new folder",
            ));
        }
        let name = target
            .file_name()
            .map_or_else(|| "out".into(), |n| n.to_string_lossy());
        let staging = target.with_file_name(format!(".{name}.partial-{}", std::process::id()));
        if staging.exists() {
            fs_err::remove_dir_all(&staging)?;
        }
        fs_err::create_dir_all(&staging)?;
        Ok(Self {
            target: target.to_owned(),
            staging,
            committed: false,
        })
    }

    /// Where to write meanwhile.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// Moves the finished folder into place.
    pub fn commit(mut self) -> Result<()> {
        if self.target.exists() {
            fs_err::remove_dir(&self.target)?;
        }
        fs_err::rename(&self.staging, &self.target)?;
        sync_dir(&self.target)?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs_err::remove_dir_all(&self.staging);
        }
    }
}
