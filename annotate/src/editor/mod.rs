//! The editing core behind the annotation UI (and its headless script mode): intervals in
//! memory, every edit journaled and `fsync`ed before it is acknowledged, unlimited
//! undo/redo that is itself journaled, one editor per session.
//!
//! Every edit is a list of [`journal::Put`]s — an interval's state before and after — so
//! applying, undoing, redoing and replaying are one operation. Each carries the annotator
//! and the time, so the journal is also the review trail of who changed what.

pub mod journal;
pub mod lock;
mod mapping;
pub mod script;

use journal::{Change, Journal, Kind, Put, TaxonomySwap};
pub use mapping::MappingPreview;
use narrated_dataset::{AnnotatedInterval, Interval, Narration, SessionDir, Taxonomy, Timestamp};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Result alias of the editor.
pub type Result<T, E = EditError> = std::result::Result<T, E>;

/// Why an edit or an open failed.
#[derive(Debug, thiserror::Error)]
pub enum EditError {
    /// I/O (fs-err names the path).
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// The store.
    #[error(transparent)]
    Dataset(#[from] narrated_dataset::Error),
    /// A journal line that cannot be read or applied.
    #[error("{}:{line}: {message}", path.display())]
    Journal {
        /// The journal.
        path: PathBuf,
        /// 1-based line (0 when not about a line).
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// Another editor holds the session.
    #[error("{}: the session is being edited by {holder}", path.display())]
    Locked {
        /// The lock file.
        path: PathBuf,
        /// Who holds it.
        holder: String,
    },
    /// An edit that makes no sense (unknown interval, end before start, class outside the
    /// taxonomy). Nothing was changed.
    #[error("{0}")]
    Invalid(String),
}

/// The session's own taxonomy, written by `save` (the mapping editor's result).
pub const TAXONOMY_FILE: &str = "annotations/taxonomy.toml";

/// An open session being edited.
#[derive(Debug)]
pub struct Editor {
    dir: SessionDir,
    intervals: Vec<AnnotatedInterval>,
    journal: Journal,
    author: String,
    taxonomy: Taxonomy,
    /// Ops (and taxonomy swap) of every edit in this journal, by seq (for undo/redo).
    history: BTreeMap<u64, (Vec<Put>, Option<TaxonomySwap>)>,
    undo: Vec<u64>,
    redo: Vec<u64>,
    unsaved: usize,
    _lock: lock::SessionLock,
    /// Recoverable oddities found on open (stale lock, torn journal line).
    pub warnings: Vec<String>,
}

impl Editor {
    /// Opens `session` for `author`: takes the lock, reads the snapshot, replays the
    /// journal.
    pub fn open(session: &Path, author: &str, taxonomy: Taxonomy) -> Result<Self> {
        let dir = SessionDir::open(session)?;
        let lock = lock::SessionLock::acquire(session, author)?;
        let mut warnings = Vec::new();
        if let Some(h) = &lock.replaced {
            warnings.push(format!(
                "took over a stale lock of {} (pid {} ended without releasing it)",
                h.annotator, h.pid
            ));
        }
        let snapshot = dir.read_intervals()?;
        // The session's own taxonomy (written by `save` after mapping edits) wins over the
        // one the caller offers; the journal's record of it wins over both.
        let taxonomy_file = session.join(TAXONOMY_FILE);
        let taxonomy = if taxonomy_file.is_file() {
            Taxonomy::load(&taxonomy_file)?
        } else {
            taxonomy
        };
        let replay = Journal::open(session, &snapshot, &taxonomy.to_toml_string())?;
        warnings.extend(replay.warnings);
        let path = session.join(journal::JOURNAL_FILE);
        let taxonomy = match &replay.taxonomy {
            Some(text) if *text != taxonomy.to_toml_string() => {
                Taxonomy::from_toml_str(text, &path)?
            }
            _ => taxonomy,
        };
        let mut editor = Self {
            dir,
            intervals: snapshot,
            journal: replay.journal,
            author: author.into(),
            taxonomy,
            history: BTreeMap::new(),
            undo: Vec::new(),
            redo: Vec::new(),
            unsaved: 0,
            _lock: lock,
            warnings,
        };
        for c in replay.changes {
            editor
                .apply(&c.ops, c.taxonomy.as_ref())
                .map_err(|e| EditError::Journal {
                    path: path.clone(),
                    line: 0,
                    message: format!("change {} ({}) does not apply: {e}", c.seq, c.label),
                })?;
            editor.track(&c);
            editor.unsaved += 1;
        }
        Ok(editor)
    }

    /// The session being edited (opened and validated once, by [`Editor::open`]).
    #[must_use]
    pub fn session(&self) -> &SessionDir {
        &self.dir
    }

    /// The intervals, by start time.
    #[must_use]
    pub fn intervals(&self) -> &[AnnotatedInterval] {
        &self.intervals
    }

    /// The interval with `id`.
    #[must_use]
    pub fn get(&self, id: u64) -> Option<&AnnotatedInterval> {
        self.intervals.iter().find(|i| i.id == id)
    }

    /// Journaled changes not yet in the snapshot.
    #[must_use]
    pub fn unsaved(&self) -> usize {
        self.unsaved
    }

    /// The annotator.
    #[must_use]
    pub fn author(&self) -> &str {
        &self.author
    }

    /// The taxonomy classes are checked against.
    #[must_use]
    pub fn taxonomy(&self) -> &Taxonomy {
        &self.taxonomy
    }

    /// Whether there is something to undo / redo.
    #[must_use]
    pub fn can_undo(&self) -> (bool, bool) {
        (!self.undo.is_empty(), !self.redo.is_empty())
    }

    fn track(&mut self, c: &Change) {
        match c.kind {
            Kind::Edit => {
                self.history
                    .insert(c.seq, (c.ops.clone(), c.taxonomy.clone()));
                self.undo.push(c.seq);
                self.redo.clear();
            }
            Kind::Undo => {
                if let Some(t) = c.target {
                    self.undo.retain(|&s| s != t);
                    self.redo.push(t);
                }
            }
            Kind::Redo => {
                if let Some(t) = c.target {
                    self.redo.retain(|&s| s != t);
                    self.undo.push(t);
                }
            }
        }
    }

    /// Applies `ops` (and a taxonomy swap) to the in-memory state, checking each `before`.
    fn apply(&mut self, ops: &[Put], swap: Option<&TaxonomySwap>) -> Result<()> {
        let taxonomy = match swap {
            Some(s) => {
                if s.before != self.taxonomy.to_toml_string() {
                    return Err(EditError::Invalid(
                        "the taxonomy is not in the state the edit expects".into(),
                    ));
                }
                Some(Taxonomy::from_toml_str(&s.after, Path::new("<journal>"))?)
            }
            None => None,
        };
        let mut next = self.intervals.clone();
        for op in ops {
            let id = op
                .before
                .as_ref()
                .or(op.after.as_ref())
                .map(|i| i.id)
                .ok_or_else(|| EditError::Invalid("an operation without an interval".into()))?;
            let at = next.iter().position(|i| i.id == id);
            match (&op.before, at) {
                (Some(b), Some(k)) if next[k] == *b => {
                    next.remove(k);
                }
                (None, None) => {}
                (Some(_), Some(_)) => {
                    return Err(EditError::Invalid(format!(
                        "interval {id} is not in the state the edit expects"
                    )));
                }
                (Some(_), None) => {
                    return Err(EditError::Invalid(format!("interval {id} does not exist")));
                }
                (None, Some(_)) => {
                    return Err(EditError::Invalid(format!("interval {id} exists already")));
                }
            }
            if let Some(a) = &op.after {
                if a.interval.end <= a.interval.start {
                    return Err(EditError::Invalid(format!(
                        "interval {id} would end at or before its start"
                    )));
                }
                next.push(a.clone());
            }
        }
        next.sort_by_key(|i| (i.interval.start, i.id));
        self.intervals = next;
        if let Some(t) = taxonomy {
            self.taxonomy = t;
        }
        Ok(())
    }

    /// Applies, journals (fsync) and records an edit; returns its sequence number.
    fn commit(
        &mut self,
        label: &str,
        (kind, target): (Kind, Option<u64>),
        ops: Vec<Put>,
        taxonomy: Option<TaxonomySwap>,
    ) -> Result<u64> {
        let before = (self.intervals.clone(), self.taxonomy.clone());
        self.apply(&ops, taxonomy.as_ref())?;
        let change = Change {
            seq: self.journal.next_seq(),
            author: self.author.clone(),
            at: narrated_dataset::clock::now_rfc3339(),
            label: label.into(),
            kind,
            target,
            ops,
            taxonomy,
        };
        if let Err(e) = self.journal.append(&change) {
            (self.intervals, self.taxonomy) = before; // not acknowledged: not applied
            return Err(e);
        }
        self.track(&change);
        self.unsaved += 1;
        Ok(change.seq)
    }

    fn edit(&mut self, label: &str, ops: Vec<Put>) -> Result<u64> {
        self.commit(label, (Kind::Edit, None), ops, None)
    }

    fn require(&self, id: u64) -> Result<AnnotatedInterval> {
        self.get(id)
            .cloned()
            .ok_or_else(|| EditError::Invalid(format!("no interval {id}")))
    }

    fn modify(
        &mut self,
        label: &str,
        id: u64,
        f: impl FnOnce(&mut AnnotatedInterval),
    ) -> Result<u64> {
        let before = self.require(id)?;
        let mut after = before.clone();
        f(&mut after);
        self.edit(
            label,
            vec![Put {
                before: Some(before),
                after: Some(after),
            }],
        )
    }

    fn next_id(&self) -> u64 {
        let journaled = self
            .history
            .values()
            .flat_map(|(ops, _)| ops)
            .filter_map(|p| p.after.as_ref().or(p.before.as_ref()))
            .map(|i| i.id);
        self.intervals
            .iter()
            .map(|i| i.id)
            .chain(journaled)
            .max()
            .unwrap_or(0)
            + 1
    }

    /// Creates an empty interval `[start, end)`; returns its id.
    pub fn create(&mut self, start: Timestamp, end: Timestamp) -> Result<u64> {
        self.create_draft(start, end, None, None)
    }

    /// Creates an interval from a draft (a transcript segment, a weak label): its text as
    /// the first narration (root and class proposed from it), or a class given directly.
    pub fn create_draft(
        &mut self,
        start: Timestamp,
        end: Timestamp,
        narration: Option<Narration>,
        class_key: Option<String>,
    ) -> Result<u64> {
        let id = self.next_id();
        let mapping = narration
            .as_ref()
            .map(|n| self.taxonomy.map_narration(&n.text));
        let class_key = class_key
            .filter(|k| self.taxonomy.id_of(k).is_some())
            .or_else(|| {
                mapping
                    .as_ref()
                    .and_then(|m| self.taxonomy.class(m.class_id))
                    .map(|c| c.key.clone())
            });
        let iv = AnnotatedInterval {
            id,
            interval: Interval::new(start, end),
            narrations: narration.into_iter().collect(),
            root: mapping.and_then(|m| m.root),
            class_key,
            class_override: false,
            review: narrated_dataset::ReviewState::None,
            note: None,
        };
        self.edit(
            "create",
            vec![Put {
                before: None,
                after: Some(iv),
            }],
        )?;
        Ok(id)
    }

    /// Deletes an interval.
    pub fn delete(&mut self, id: u64) -> Result<u64> {
        let before = self.require(id)?;
        self.edit(
            "delete",
            vec![Put {
                before: Some(before),
                after: None,
            }],
        )
    }

    /// Moves an interval's boundaries.
    pub fn set_bounds(&mut self, id: u64, start: Timestamp, end: Timestamp) -> Result<u64> {
        self.modify("move boundaries", id, |i| {
            i.interval = Interval::new(start, end);
        })
    }

    /// Sets narration `index` (appends when `index` is the count). The root and, unless an
    /// expert set it by hand, the class follow the primary narration's head verb.
    pub fn set_narration(&mut self, id: u64, index: usize, text: &str) -> Result<u64> {
        let current = self.require(id)?;
        if index > current.narrations.len() {
            return Err(EditError::Invalid(format!(
                "interval {id} has {} narrations; cannot set number {}",
                current.narrations.len(),
                index + 1
            )));
        }
        let author = self.author.clone();
        let mapping = (index == 0).then(|| self.taxonomy.map_narration(text));
        let class_of = |m: &narrated_dataset::NarrationMapping| {
            self.taxonomy.class(m.class_id).map(|c| c.key.clone())
        };
        let class = mapping.as_ref().and_then(class_of);
        self.modify("edit narration", id, |i| {
            let n = Narration::expert(text, author);
            if index == i.narrations.len() {
                i.narrations.push(n);
            } else {
                i.narrations[index] = n;
            }
            if let Some(m) = &mapping {
                i.root.clone_from(&m.root);
                if !i.class_override {
                    i.class_key = class;
                }
            }
        })
    }

    /// Moves narration `from` to position `to` (`to = 0` makes it the primary; root and
    /// class then follow it unless the class was set by hand).
    pub fn reorder_narration(&mut self, id: u64, from: usize, to: usize) -> Result<u64> {
        let n = self.require(id)?.narrations.len();
        if from >= n || to >= n {
            return Err(EditError::Invalid(format!(
                "interval {id} has {n} narrations; cannot move {} to {}",
                from + 1,
                to + 1
            )));
        }
        let mut order = self.require(id)?.narrations;
        let item = order.remove(from);
        order.insert(to, item);
        let mapping = self.taxonomy.map_narration(&order[0].text);
        let class = self.taxonomy.class(mapping.class_id).map(|c| c.key.clone());
        self.modify("reorder narrations", id, |i| {
            i.narrations = order;
            i.root.clone_from(&mapping.root);
            if !i.class_override {
                i.class_key = class;
            }
        })
    }

    /// Removes narration `index`.
    pub fn remove_narration(&mut self, id: u64, index: usize) -> Result<u64> {
        if index >= self.require(id)?.narrations.len() {
            return Err(EditError::Invalid(format!(
                "interval {id} has no narration {}",
                index + 1
            )));
        }
        self.modify("remove narration", id, |i| {
            i.narrations.remove(index);
        })
    }

    /// Sets the class by hand (`None` clears the override and returns to the mapping).
    pub fn set_class(&mut self, id: u64, key: Option<&str>) -> Result<u64> {
        if let Some(k) = key
            && self.taxonomy.id_of(k).is_none()
        {
            return Err(EditError::Invalid(format!(
                "`{k}` is not a class of taxonomy {}",
                self.taxonomy.version()
            )));
        }
        let mapped = self
            .require(id)?
            .narrations
            .first()
            .map(|n| self.taxonomy.map_narration(&n.text))
            .and_then(|m| self.taxonomy.class(m.class_id).map(|c| c.key.clone()));
        self.modify("set class", id, |i| {
            i.class_override = key.is_some();
            i.class_key = key.map(str::to_owned).or(mapped);
        })
    }

    /// Flags an interval for review (or clears the flag).
    pub fn set_review(&mut self, id: u64, review: narrated_dataset::ReviewState) -> Result<u64> {
        self.modify("set review", id, |i| i.review = review)
    }

    /// Sets the free-text note.
    pub fn set_note(&mut self, id: u64, note: Option<&str>) -> Result<u64> {
        self.modify("set note", id, |i| i.note = note.map(str::to_owned))
    }

    /// Splits an interval at `at` into two with the same narrations and class.
    pub fn split(&mut self, id: u64, at: Timestamp) -> Result<u64> {
        let before = self.require(id)?;
        if at <= before.interval.start || at >= before.interval.end {
            return Err(EditError::Invalid(format!(
                "{at:?} is not inside interval {id}"
            )));
        }
        let mut left = before.clone();
        left.interval = Interval::new(before.interval.start, at);
        let mut right = before.clone();
        right.id = self.next_id();
        right.interval = Interval::new(at, before.interval.end);
        self.edit(
            "split",
            vec![
                Put {
                    before: Some(before),
                    after: Some(left),
                },
                Put {
                    before: None,
                    after: Some(right),
                },
            ],
        )
    }

    /// Merges an interval with the next one (by start): the union of their spans, the
    /// narrations of both (the first's primary).
    pub fn merge_next(&mut self, id: u64) -> Result<u64> {
        let k = self
            .intervals
            .iter()
            .position(|i| i.id == id)
            .ok_or_else(|| EditError::Invalid(format!("no interval {id}")))?;
        let next = self
            .intervals
            .get(k + 1)
            .cloned()
            .ok_or_else(|| EditError::Invalid(format!("interval {id} is the last one")))?;
        let first = self.intervals[k].clone();
        let mut merged = first.clone();
        merged.interval = Interval::new(
            first.interval.start,
            first.interval.end.max(next.interval.end),
        );
        merged.narrations.extend(next.narrations.iter().cloned());
        self.edit(
            "merge",
            vec![
                Put {
                    before: Some(first),
                    after: Some(merged),
                },
                Put {
                    before: Some(next),
                    after: None,
                },
            ],
        )
    }

    /// Undoes the last edit not undone; `Ok(None)` when there is none.
    pub fn undo(&mut self) -> Result<Option<u64>> {
        let Some(&target) = self.undo.last() else {
            return Ok(None);
        };
        let (ops, swap) = &self.history[&target];
        let ops: Vec<Put> = ops.iter().rev().map(Put::inverse).collect();
        let swap = swap.as_ref().map(TaxonomySwap::inverse);
        self.commit("undo", (Kind::Undo, Some(target)), ops, swap)
            .map(Some)
    }

    /// Redoes the last undone edit; `Ok(None)` when there is none.
    pub fn redo(&mut self) -> Result<Option<u64>> {
        let Some(&target) = self.redo.last() else {
            return Ok(None);
        };
        let (ops, swap) = self.history[&target].clone();
        self.commit("redo", (Kind::Redo, Some(target)), ops, swap)
            .map(Some)
    }

    /// Writes the snapshot (atomically) and compacts the journal. Undo history stays
    /// available in this process.
    pub fn save(&mut self) -> Result<()> {
        let state = self.intervals.clone();
        let dir = self.dir.clone();
        let version = self.taxonomy.version().to_owned();
        let toml = self.taxonomy.to_toml_string();
        self.journal.compact(&state, &toml, || {
            narrated_dataset::write_atomic(dir.path().join(TAXONOMY_FILE), toml.as_bytes())?;
            dir.write_intervals(&state, Some(&version))
                .map_err(EditError::from)
        })?;
        self.unsaved = 0;
        Ok(())
    }
}

#[cfg(test)]
mod tests;
