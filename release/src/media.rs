//! Private builds: the participants' raw audio and video, copied from folders the lab
//! names (`--media-from`, raw session folders or stores, each holding `<session id>/`).
//! Public releases never carry media; a private build says so on every page.

use crate::{Error, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// File extensions taken as media.
const MEDIA_EXTENSIONS: [&str; 9] = [
    "wav", "flac", "m4a", "mp3", "mp4", "mkv", "mov", "webm", "avi",
];

/// The media files of the released sessions: `(source, path in the release)`, the latter
/// `media/<session pseudonym>/<file name>`. Two folders offering the same file name for one
/// session is an error (which one is meant cannot be guessed).
pub(crate) fn collect(
    from: &[PathBuf],
    sessions: &[(String, String)],
) -> Result<Vec<(PathBuf, String)>> {
    let mut out = Vec::new();
    for (id, pseudo) in sessions {
        let mut seen: BTreeMap<String, PathBuf> = BTreeMap::new();
        for dir in from {
            let folder = dir.join(id);
            if !folder.is_dir() {
                continue;
            }
            let mut entries: Vec<PathBuf> = fs_err::read_dir(&folder)?
                .filter_map(std::result::Result::ok)
                .map(|e| e.path())
                .filter(|p| {
                    p.is_file()
                        && p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                            MEDIA_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str())
                        })
                })
                .collect();
            entries.sort();
            for p in entries {
                let name = p
                    .file_name()
                    .and_then(|n| n.to_str())
                    .unwrap_or_default()
                    .to_owned();
                if let Some(first) = seen.get(&name) {
                    return Err(Error::invalid(
                        &p,
                        "media",
                        format!(
                            "{} also offers `{name}` for session {id}; name one folder",
                            first.display()
                        ),
                    ));
                }
                seen.insert(name.clone(), p.clone());
                out.push((p, format!("media/{pseudo}/{name}")));
            }
        }
    }
    Ok(out)
}

/// The MIME type of a media file, by extension.
pub(crate) fn mime(path: &Path) -> &'static str {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or_default()
    {
        "wav" => "audio/wav",
        "flac" => "audio/flac",
        "m4a" => "audio/mp4",
        "mp3" => "audio/mpeg",
        "mkv" => "video/x-matroska",
        "mov" => "video/quicktime",
        "webm" => "video/webm",
        "avi" => "video/x-msvideo",
        _ => "video/mp4",
    }
}
