//! `manifest-sha256.txt`: `sha256  relative/path` for every other file, sorted — the
//! format `sha256sum -c` reads.

use crate::Result;
use crate::export::sha256_hex;
use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The manifest's file name.
pub const MANIFEST: &str = "manifest-sha256.txt";

/// Every file under `root` except the manifest, relative, sorted.
pub(crate) fn files(root: &Path) -> Result<Vec<PathBuf>> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
        for e in fs_err::read_dir(dir)? {
            let p = e?.path();
            if p.is_dir() {
                walk(root, &p, out)?;
            } else if p.file_name().is_some_and(|n| n != MANIFEST) {
                out.push(p.strip_prefix(root).unwrap_or(&p).to_owned());
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    walk(root, root, &mut out)?;
    out.sort();
    Ok(out)
}

/// The manifest text of the folder.
pub(crate) fn build(root: &Path) -> Result<String> {
    let mut out = String::new();
    for f in files(root)? {
        let _ = writeln!(
            out,
            "{}  {}",
            sha256_hex(&fs_err::read(root.join(&f))?),
            f.display()
        );
    }
    Ok(out)
}

/// Files whose checksum matched: relative path and contents.
pub(crate) type SoundFiles = Vec<(String, Vec<u8>)>;

/// Checks every listed checksum and that no file is unlisted; returns the problems and
/// the contents of the sound files (so later checks need not read them again).
pub(crate) fn check(release: &Path) -> Result<(Vec<String>, SoundFiles)> {
    let listed = fs_err::read_to_string(release.join(MANIFEST))?;
    let mut problems = Vec::new();
    let mut sound = Vec::new();
    let mut seen = BTreeSet::new();
    for (n, line) in listed.lines().enumerate() {
        let Some((sha, file)) = line.split_once("  ") else {
            problems.push(format!("{MANIFEST} line {}: not `sha256  path`", n + 1));
            continue;
        };
        seen.insert(PathBuf::from(file));
        match fs_err::read(release.join(file)) {
            Ok(bytes) if sha256_hex(&bytes) == sha => sound.push((file.to_owned(), bytes)),
            Ok(_) => problems.push(format!("{file}: checksum mismatch")),
            Err(e) => problems.push(format!("{file}: {e}")),
        }
    }
    for f in files(release)? {
        if !seen.contains(&f) {
            problems.push(format!("{}: not in the manifest", f.display()));
        }
    }
    Ok((problems, sound))
}
