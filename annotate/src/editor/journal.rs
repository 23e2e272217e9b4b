//! The edit journal: every acknowledged edit is on disk before the editor says so.
//!
//! `annotations/journal.jsonl` holds one JSON object per line:
//!
//! ```text
//! {"type":"header","format":"narrated.journal/1","base":"<digest>"}
//! {"type":"change","seq":1,"author":"ana","at":"2026-12-13T18:20:01Z","label":"create","kind":"edit","ops":[…]}
//! {"type":"snapshot","digest":"<digest>"}
//! ```
//!
//! A change is a list of [`Put`]s (an interval's state before and after: create, delete
//! and modify are the same operation), appended and `fsync`ed before the edit is
//! acknowledged. On open the journal is replayed over the snapshot
//! (`annotations/intervals.arrow`): from the header when the snapshot's digest is the
//! header's `base`, or from the last `snapshot` marker whose digest the snapshot has.
//!
//! Saving (compaction) is crash-safe in every step without cross-file atomicity:
//! 1. append a `snapshot` marker with the digest of the state about to be written;
//! 2. write `intervals.arrow` atomically (temp, fsync, rename);
//! 3. replace the journal atomically with a fresh header whose `base` is that digest.
//!
//! A crash before 2 replays from the header (the old snapshot); between 2 and 3 the new
//! snapshot matches the marker and only later changes are replayed. The digest is
//! sha256 of the intervals' canonical JSON, so it can be computed before the file exists.
//! The header and every marker also carry the session taxonomy (TOML) of their state, so
//! mapping edits replay and compact with the same guarantees; a change that edits the
//! taxonomy carries its TOML before and after.
//! A torn last line (the process died inside `write`) was never acknowledged: it is
//! dropped with a warning and the file truncated to the last complete line.

use crate::editor::{EditError, Result};
use narrated_dataset::AnnotatedInterval;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Journal file inside a session directory.
pub const JOURNAL_FILE: &str = "annotations/journal.jsonl";

/// Format tag of the header line.
pub const FORMAT: &str = "narrated.journal/1";

/// One interval's state before and after an operation (`None` = absent).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Put {
    /// The interval before (absent for a creation).
    pub before: Option<AnnotatedInterval>,
    /// The interval after (absent for a deletion).
    pub after: Option<AnnotatedInterval>,
}

impl Put {
    /// The operation that undoes this one.
    #[must_use]
    pub fn inverse(&self) -> Self {
        Self {
            before: self.after.clone(),
            after: self.before.clone(),
        }
    }
}

/// A change of the session's taxonomy (the mapping editor): TOML before and after.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TaxonomySwap {
    /// The taxonomy before, as TOML.
    pub before: String,
    /// The taxonomy after, as TOML.
    pub after: String,
}

impl TaxonomySwap {
    /// The swap that undoes this one.
    #[must_use]
    pub fn inverse(&self) -> Self {
        Self {
            before: self.after.clone(),
            after: self.before.clone(),
        }
    }
}

/// What a change does to the history.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// A new edit.
    Edit,
    /// Undoes change `target`.
    Undo,
    /// Redoes change `target`.
    Redo,
}

/// One journaled change: who, when, what.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Change {
    /// Sequence number, increasing through the journal's life.
    pub seq: u64,
    /// The annotator.
    pub author: String,
    /// Wall-clock time, RFC 3339 UTC.
    pub at: String,
    /// Human-readable summary (`create`, `set class`, …).
    pub label: String,
    /// Edit, undo or redo.
    pub kind: Kind,
    /// The change undone or redone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<u64>,
    /// The operations, applied in order.
    pub ops: Vec<Put>,
    /// A taxonomy change made with the operations (a mapping edit and the class changes
    /// it implies are one undoable step).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub taxonomy: Option<TaxonomySwap>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum Line {
    Header {
        format: String,
        base: String,
        /// Sequence numbers continue across compactions.
        #[serde(default)]
        next_seq: u64,
        /// The session taxonomy (TOML) at this point.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        taxonomy: Option<String>,
    },
    Change(Change),
    Snapshot {
        digest: String,
        /// The session taxonomy (TOML) of the snapshot.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        taxonomy: Option<String>,
    },
}

/// Digest of a set of intervals: sha256 of their canonical JSON.
#[must_use]
pub fn digest(intervals: &[AnnotatedInterval]) -> String {
    let json = serde_json::to_vec(intervals).unwrap_or_default();
    Sha256::digest(&json)
        .iter()
        .fold(String::with_capacity(64), |mut s, b| {
            use std::fmt::Write as _;
            let _ = write!(s, "{b:02x}");
            s
        })
}

/// An open journal, ready to append.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: fs_err::File,
    next_seq: u64,
}

/// What replaying found.
#[derive(Debug)]
pub struct Replay {
    /// The journal, positioned for appends.
    pub journal: Journal,
    /// The changes replayed over the snapshot, in order.
    pub changes: Vec<Change>,
    /// Recoverable oddities (a torn last line).
    pub warnings: Vec<String>,
    /// The session taxonomy (TOML) where the replay starts, when the journal records it.
    pub taxonomy: Option<String>,
}

impl Journal {
    /// Opens (or creates) the journal of `session` whose snapshot holds `snapshot`, and
    /// returns the changes to replay over it.
    pub fn open(session: &Path, snapshot: &[AnnotatedInterval], taxonomy: &str) -> Result<Replay> {
        let path = session.join(JOURNAL_FILE);
        let base = digest(snapshot);
        if !path.is_file() {
            write_fresh(&path, &base, 1, taxonomy)?;
            return Ok(Replay {
                journal: Self::append_to(&path, 1)?,
                changes: Vec::new(),
                warnings: Vec::new(),
                taxonomy: Some(taxonomy.to_owned()),
            });
        }
        let (lines, warnings) = read_lines(&path)?;
        let Some((
            _,
            Line::Header {
                format,
                base: header_base,
                next_seq: header_seq,
                ..
            },
        )) = lines.first()
        else {
            return Err(EditError::Journal {
                path,
                line: 1,
                message: "the first line is not a journal header".into(),
            });
        };
        if format != FORMAT {
            return Err(EditError::Journal {
                path,
                line: 1,
                message: format!("format `{format}`, this editor reads {FORMAT}"),
            });
        }
        // Replay from the last point whose state is the snapshot.
        let start = lines
            .iter()
            .enumerate()
            .rev()
            .find(|(i, (_, l))| match l {
                Line::Snapshot { digest, .. } => *digest == base,
                Line::Header { .. } => *i == 0 && *header_base == base,
                Line::Change(_) => false,
            })
            .map(|(i, _)| i);
        let changes_after = |from: usize| -> Vec<Change> {
            lines[from + 1..]
                .iter()
                .filter_map(|(_, l)| match l {
                    Line::Change(c) => Some(c.clone()),
                    _ => None,
                })
                .collect()
        };
        let next_seq = lines
            .iter()
            .filter_map(|(_, l)| match l {
                Line::Change(c) => Some(c.seq + 1),
                _ => None,
            })
            .max()
            .unwrap_or(1)
            .max(*header_seq);
        let taxonomy_at = |i: usize| match &lines[i].1 {
            Line::Header { taxonomy, .. } | Line::Snapshot { taxonomy, .. } => taxonomy.clone(),
            Line::Change(_) => None,
        };
        let (changes, start_taxonomy) = match start {
            Some(i) => (changes_after(i), taxonomy_at(i)),
            None if changes_after(0).is_empty() => {
                // The snapshot was replaced by another tool (an import) while the journal
                // held no edits: start a fresh journal on it.
                write_fresh(&path, &base, next_seq, taxonomy)?;
                (Vec::new(), Some(taxonomy.to_owned()))
            }
            None => {
                return Err(EditError::Journal {
                    path,
                    line: 1,
                    message: format!(
                        "annotations/intervals.arrow was changed outside the editor while the journal holds {} edit(s) not in it; nothing was modified — move the journal aside to keep the file, or restore the file to keep the edits",
                        changes_after(0).len()
                    ),
                });
            }
        };
        Ok(Replay {
            journal: Self::append_to(&path, next_seq)?,
            changes,
            warnings,
            taxonomy: start_taxonomy,
        })
    }

    fn append_to(path: &Path, next_seq: u64) -> Result<Self> {
        let file = fs_err::OpenOptions::new().append(true).open(path)?;
        Ok(Self {
            path: path.to_owned(),
            file,
            next_seq,
        })
    }

    /// The sequence number the next change gets.
    #[must_use]
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }

    /// Appends `change` and waits until it is on disk.
    pub fn append(&mut self, change: &Change) -> Result<()> {
        self.write_line(&Line::Change(change.clone()))?;
        self.next_seq = self.next_seq.max(change.seq + 1);
        Ok(())
    }

    fn write_line(&mut self, line: &Line) -> Result<()> {
        let mut text = serde_json::to_vec(line).map_err(|e| EditError::Journal {
            path: self.path.clone(),
            line: 0,
            message: e.to_string(),
        })?;
        text.push(b'\n');
        self.file.write_all(&text)?;
        self.file.sync_data()?;
        Ok(())
    }

    /// Compaction, steps 1 and 3 around the caller's snapshot write (step 2).
    pub fn compact(
        &mut self,
        state: &[AnnotatedInterval],
        taxonomy: &str,
        write_snapshot: impl FnOnce() -> Result<()>,
    ) -> Result<()> {
        let d = digest(state);
        self.write_line(&Line::Snapshot {
            digest: d.clone(),
            taxonomy: Some(taxonomy.to_owned()),
        })?;
        write_snapshot()?;
        write_fresh(&self.path, &d, self.next_seq, taxonomy)?;
        *self = Self::append_to(&self.path, self.next_seq)?;
        Ok(())
    }
}

/// Journal lines with their 1-based numbers.
type Numbered = Vec<(usize, Line)>;

/// The complete lines of the journal at `path`; a torn last line is dropped (with a
/// warning) and the file truncated to the last complete line.
fn read_lines(path: &Path) -> Result<(Numbered, Vec<String>)> {
    let path = path.to_owned();
    let bytes = fs_err::read(&path)?;
    let mut warnings = Vec::new();
    let mut lines: Vec<(usize, Line)> = Vec::new();
    let mut good_len = 0usize;
    let mut offset = 0usize;
    for (n, raw) in bytes.split_inclusive(|&b| b == b'\n').enumerate() {
        let complete = raw.ends_with(b"\n");
        let parsed = serde_json::from_slice::<Line>(raw);
        match (parsed, complete) {
            (Ok(line), true) => {
                lines.push((n + 1, line));
                offset += raw.len();
                good_len = offset;
            }
            (_, false) => {
                warnings.push(format!(
            "{}:{}: an incomplete last line (the editor was killed while writing it; that edit was never acknowledged) was dropped",
            path.display(),
            n + 1
            ));
                break;
            }
            (Err(e), true) => {
                return Err(EditError::Journal {
                    path: path.clone(),
                    line: n + 1,
                    message: e.to_string(),
                });
            }
        }
    }
    if good_len < bytes.len() {
        let f = fs_err::OpenOptions::new().write(true).open(&path)?;
        f.set_len(good_len as u64)?;
        f.sync_all()?;
    }
    Ok((lines, warnings))
}

/// Writes a journal holding only a header, atomically.
fn write_fresh(path: &Path, base: &str, next_seq: u64, taxonomy: &str) -> Result<()> {
    if let Some(dir) = path.parent() {
        fs_err::create_dir_all(dir)?;
    }
    let mut text = serde_json::to_vec(&Line::Header {
        format: FORMAT.into(),
        base: base.into(),
        next_seq,
        taxonomy: Some(taxonomy.to_owned()),
    })
    .unwrap_or_default();
    text.push(b'\n');
    narrated_dataset::write_atomic(path, &text)?;
    Ok(())
}
