//! The annotation UI's state machine: modes, the view, and what each key does. Every
//! edit goes through the [`Editor`], so it is journaled before the screen shows it saved.

use super::keymap::{self, Action};
use super::signals::Signals;
use crate::editor::Editor;
use narrated_dataset::{
    Duration, Interval, Narration, NarrationSource, ReviewState, Timestamp, TranscriptEntry,
    TranscriptKind, WeakLabel,
};
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

/// What the keyboard is doing.
#[derive(Clone, Debug, PartialEq)]
pub enum Mode {
    /// Timeline navigation and edit keys.
    Normal,
    /// Typing a narration: `index` of the narration, the text and the cursor (in chars).
    Text {
        /// Narration index (the count = a new paraphrase).
        index: usize,
        /// The text being edited.
        buffer: String,
        /// Cursor position, in characters.
        cursor: usize,
    },
    /// Choosing a class: the filter typed so far and the highlighted row.
    Class {
        /// Substring filter over keys and descriptions.
        filter: String,
        /// Highlighted row of the filtered list.
        row: usize,
    },
    /// The help overlay.
    Help,
    /// A one-line prompt: regex search or go-to-time.
    Prompt {
        /// What the line is for.
        kind: PromptKind,
        /// What was typed.
        buffer: String,
    },
    /// The validation panel, with the highlighted row.
    Validation {
        /// Highlighted issue.
        row: usize,
    },
    /// A mapping edit's preview, waiting for y (accept) or n (reject).
    Preview(Box<crate::editor::MappingPreview>),
    /// Choosing the positions shown: the highlighted row.
    Positions {
        /// Highlighted position.
        row: usize,
    },
}

/// What a prompt line asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PromptKind {
    /// A regular expression over narrations and the transcript.
    Search,
    /// A time in seconds (or `m:ss`).
    GoTo,
    /// A mapping command (`map CLASS VERB`, `unmap VERB`, `addclass KEY DESC`,
    /// `renameclass FROM TO`, `describe KEY DESC`).
    Mapping,
}

/// The boundary nudge step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Step {
    /// One grid sample.
    Sample,
    /// 100 ms.
    Tenth,
    /// One second.
    Second,
}

impl Step {
    /// The step in seconds at grid rate `rate`.
    #[must_use]
    pub fn seconds(self, rate: f64) -> f64 {
        match self {
            Self::Sample => 1.0 / rate.max(1.0),
            Self::Tenth => 0.1,
            Self::Second => 1.0,
        }
    }

    /// Its name on the status line.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Sample => "1 sample",
            Self::Tenth => "100 ms",
            Self::Second => "1 s",
        }
    }
}

/// The UI state.
pub struct App {
    /// The editing core.
    pub editor: Editor,
    /// Signal overviews.
    pub signals: Signals,
    /// Transcript rows (segments and words).
    pub transcript: Vec<TranscriptEntry>,
    /// Weak labels, every tier.
    pub weak: Vec<WeakLabel>,
    /// Session length, seconds.
    pub duration_s: f64,
    /// Left edge of the view, seconds.
    pub view_start: f64,
    /// Visible span, seconds.
    pub view_span: f64,
    /// Cursor, seconds.
    pub cursor: f64,
    /// Selected interval id.
    pub selected: Option<u64>,
    /// Keyboard mode.
    pub mode: Mode,
    /// Last message for the status line.
    pub message: String,
    /// Timeline width in columns at the last draw (cursor steps are one column).
    pub columns: u16,
    /// Set by `quit`.
    pub quit: bool,
    /// Boundary nudge step.
    pub step: Step,
    /// The session's audio (on the session clock), when it has one.
    pub audio: Option<std::path::PathBuf>,
    /// The channel group the signal rows show.
    pub group: narrated_dataset::ChannelGroup,
    /// Positions hidden from the signal rows.
    pub hidden: std::collections::BTreeSet<String>,
    /// A pending `mark` start, seconds.
    pub mark: Option<f64>,
    /// The key bindings.
    pub keymap: keymap::Keymap,
}

impl App {
    /// A UI over an opened editor.
    #[must_use]
    pub fn new(
        editor: Editor,
        signals: Signals,
        transcript: Vec<TranscriptEntry>,
        weak: Vec<WeakLabel>,
        duration_s: f64,
    ) -> Self {
        let message = editor.warnings.first().cloned().unwrap_or_default();
        Self {
            selected: editor.intervals().first().map(|i| i.id),
            editor,
            signals,
            transcript,
            weak,
            duration_s,
            view_start: 0.0,
            view_span: duration_s.clamp(1.0, 60.0),
            cursor: 0.0,
            mode: Mode::Normal,
            message,
            columns: 80,
            quit: false,
            step: Step::Tenth,
            audio: None,
            group: narrated_dataset::ChannelGroup::Acc,
            hidden: std::collections::BTreeSet::new(),
            mark: None,
            keymap: keymap::Keymap::default(),
        }
    }

    fn column_s(&self) -> f64 {
        self.view_span / f64::from(self.columns.max(1))
    }

    fn keep_cursor_visible(&mut self) {
        self.cursor = self.cursor.clamp(0.0, self.duration_s);
        if self.cursor < self.view_start {
            self.view_start = self.cursor;
        }
        if self.cursor >= self.view_start + self.view_span {
            self.view_start = self.cursor - self.view_span * 0.9;
        }
        self.view_start = self
            .view_start
            .clamp(0.0, (self.duration_s - self.view_span).max(0.0));
    }

    /// Handles one key.
    pub fn key(&mut self, key: KeyEvent) {
        let result = match self.mode.clone() {
            Mode::Normal => self.normal(key),
            Mode::Text {
                index,
                buffer,
                cursor,
            } => self.text(key, index, buffer, cursor),
            Mode::Class { filter, row } => self.class(key, filter, row),
            Mode::Help => {
                self.mode = Mode::Normal;
                Ok(())
            }
            Mode::Prompt { kind, buffer } => {
                self.prompt(key, kind, buffer);
                Ok(())
            }
            Mode::Validation { row } => {
                self.validation(key, row);
                Ok(())
            }
            Mode::Positions { row } => {
                self.positions(key, row);
                Ok(())
            }
            Mode::Preview(preview) => {
                self.mode = Mode::Normal;
                match key.code {
                    KeyCode::Char('y') | KeyCode::Enter => {
                        let n = preview.changes.len();
                        let version = preview.taxonomy.version().to_owned();
                        self.editor.apply_mapping(*preview).map(|_| {
                            self.message = format!("taxonomy {version}: {n} intervals re-classed");
                        })
                    }
                    _ => {
                        self.message = "mapping edit discarded".into();
                        Ok(())
                    }
                }
            }
        };
        if let Err(e) = result {
            self.message = e.to_string();
        }
    }

    fn normal(&mut self, key: KeyEvent) -> crate::editor::Result<()> {
        let Some(action) = self.keymap.action(&key) else {
            return Ok(());
        };
        let t = Timestamp::from_secs_f64(self.cursor);
        match action {
            Action::CursorLeft => self.cursor -= self.column_s(),
            Action::CursorRight => self.cursor += self.column_s(),
            Action::PanLeft => {
                self.view_start -= self.view_span / 10.0;
                self.cursor -= self.view_span / 10.0;
            }
            Action::PanRight => {
                self.view_start += self.view_span / 10.0;
                self.cursor += self.view_span / 10.0;
            }
            Action::ZoomIn => {
                self.view_span = (self.view_span / 2.0).max(1.0);
                self.view_start = self.cursor - self.view_span / 2.0;
            }
            Action::ZoomOut => {
                self.view_span = (self.view_span * 2.0).min(self.duration_s.max(1.0));
                self.view_start = self.cursor - self.view_span / 2.0;
            }
            Action::NextInterval | Action::PrevInterval => {
                self.step_selection(action == Action::NextInterval);
            }
            Action::Create => {
                let end = Timestamp::from_secs_f64((self.cursor + 2.0).min(self.duration_s));
                let id = self.editor.create(t, end)?;
                self.selected = Some(id);
                self.message = format!("created interval {id}");
            }
            Action::Help => self.mode = Mode::Help,
            Action::Quit => self.quit = true,
            Action::Undo => {
                self.message = match self.editor.undo()? {
                    Some(_) => "undone".into(),
                    None => "nothing to undo".into(),
                };
            }
            Action::Redo => {
                self.message = match self.editor.redo()? {
                    Some(_) => "redone".into(),
                    None => "nothing to redo".into(),
                };
            }
            Action::Save => {
                self.editor.save()?;
                self.message = "snapshot written".into();
            }
            Action::CycleStep => {
                self.step = match self.step {
                    Step::Sample => Step::Tenth,
                    Step::Tenth => Step::Second,
                    Step::Second => Step::Sample,
                };
                self.message = format!("nudge step {}", self.step.name());
            }
            Action::FromTranscript => self.create_from_transcript()?,
            Action::FromWeakLabel => self.create_from_weak_label()?,
            Action::NextToReview => self.next_to_review(),
            Action::Search | Action::GoTo => {
                self.mode = Mode::Prompt {
                    kind: if action == Action::Search {
                        PromptKind::Search
                    } else {
                        PromptKind::GoTo
                    },
                    buffer: String::new(),
                };
            }
            Action::Validation => self.mode = Mode::Validation { row: 0 },
            Action::Mark | Action::CycleGroup => self.mark_or_group(action)?,
            Action::Positions => self.mode = Mode::Positions { row: 0 },
            Action::Mapping => {
                self.mode = Mode::Prompt {
                    kind: PromptKind::Mapping,
                    buffer: String::new(),
                };
            }
            _ => self.on_selected(action, t)?,
        }
        self.keep_cursor_visible();
        Ok(())
    }

    /// `mark` (start, then end of a new interval) and the signal group cycle.
    fn mark_or_group(&mut self, action: Action) -> crate::editor::Result<()> {
        match action {
            Action::Mark => match self.mark.take() {
                None => {
                    self.mark = Some(self.cursor);
                    self.message =
                        format!("marked {:.2} s; k again ends the interval", self.cursor);
                }
                Some(a) => {
                    let (a, b) = (a.min(self.cursor), a.max(self.cursor));
                    let id = self
                        .editor
                        .create(Timestamp::from_secs_f64(a), Timestamp::from_secs_f64(b))?;
                    self.selected = Some(id);
                    self.message = format!("interval {id}: {a:.2}–{b:.2} s");
                }
            },
            Action::CycleGroup => {
                let groups = super::signals::Signals::GROUPS;
                let k = groups.iter().position(|g| *g == self.group).unwrap_or(0);
                self.group = groups[(k + 1) % groups.len()];
                self.message = format!("signals: {} magnitude", self.group.code());
            }
            _ => {}
        }
        Ok(())
    }

    fn on_selected(&mut self, action: Action, t: Timestamp) -> crate::editor::Result<()> {
        let Some(iv) = self.selected.and_then(|id| self.editor.get(id)).cloned() else {
            self.message = "no interval selected (n creates one, Tab selects)".into();
            return Ok(());
        };
        match action {
            Action::Delete => {
                self.editor.delete(iv.id)?;
                self.selected = None;
            }
            Action::EditNarration => {
                let buffer = iv
                    .narrations
                    .first()
                    .map(|n| n.text.clone())
                    .unwrap_or_default();
                let cursor = buffer.chars().count();
                self.mode = Mode::Text {
                    index: 0,
                    buffer,
                    cursor,
                };
            }
            Action::AddParaphrase => {
                self.mode = Mode::Text {
                    index: iv.narrations.len(),
                    buffer: String::new(),
                    cursor: 0,
                };
            }
            Action::PickClass => {
                self.mode = Mode::Class {
                    filter: String::new(),
                    row: 0,
                };
            }
            Action::MarkStart => {
                self.editor.set_bounds(iv.id, t, iv.interval.end)?;
            }
            Action::MarkEnd => {
                self.editor.set_bounds(iv.id, iv.interval.start, t)?;
            }
            Action::Split => {
                self.editor.split(iv.id, t)?;
            }
            Action::Merge => {
                self.editor.merge_next(iv.id)?;
            }
            Action::StartEarlier | Action::StartLater | Action::EndEarlier | Action::EndLater => {
                let d = Duration::from_secs_f64(self.step.seconds(self.signals.rate));
                let (mut a, mut b) = (iv.interval.start, iv.interval.end);
                match action {
                    Action::StartEarlier => a = a - d,
                    Action::StartLater => a = a + d,
                    Action::EndEarlier => b = b - d,
                    _ => b = b + d,
                }
                self.editor.set_bounds(iv.id, a, b)?;
            }
            Action::SnapToWords => {
                let (a, b) = (
                    self.nearest_word_edge(iv.interval.start, true),
                    self.nearest_word_edge(iv.interval.end, false),
                );
                self.editor.set_bounds(iv.id, a, b)?;
                self.message = "snapped to word boundaries".into();
            }
            Action::SnapToNeighbours => {
                let ivs = self.editor.intervals();
                let k = ivs.iter().position(|i| i.id == iv.id).unwrap_or(0);
                let a = k
                    .checked_sub(1)
                    .map_or(iv.interval.start, |p| ivs[p].interval.end);
                let b = ivs.get(k + 1).map_or(iv.interval.end, |n| n.interval.start);
                self.editor.set_bounds(iv.id, a, b)?;
                self.message = "snapped to neighbours".into();
            }
            Action::Play => self.play(iv.interval),
            Action::Promote if iv.narrations.len() > 1 => {
                self.editor.reorder_narration(iv.id, 1, 0)?;
            }
            Action::RemoveNarration if !iv.narrations.is_empty() => {
                self.editor
                    .remove_narration(iv.id, iv.narrations.len() - 1)?;
            }
            Action::Flag => {
                let next = if iv.review == ReviewState::Flagged {
                    ReviewState::None
                } else {
                    ReviewState::Flagged
                };
                self.editor.set_review(iv.id, next)?;
            }
            _ => {}
        }
        Ok(())
    }

    fn step_selection(&mut self, forward: bool) {
        let ivs = self.editor.intervals();
        if ivs.is_empty() {
            return;
        }
        let k = self
            .selected
            .and_then(|id| ivs.iter().position(|i| i.id == id));
        let next = match (k, forward) {
            (None, _) => 0,
            (Some(k), true) => (k + 1) % ivs.len(),
            (Some(k), false) => (k + ivs.len() - 1) % ivs.len(),
        };
        self.selected = Some(ivs[next].id);
        self.cursor = ivs[next].interval.start.as_secs_f64();
    }

    fn text(
        &mut self,
        key: KeyEvent,
        index: usize,
        mut buffer: String,
        mut cursor: usize,
    ) -> crate::editor::Result<()> {
        let byte = |s: &str, c: usize| s.char_indices().nth(c).map_or(s.len(), |(b, _)| b);
        let ctrl = key.modifiers.contains(KeyModifiers::CONTROL);
        match key.code {
            KeyCode::Esc => {
                self.mode = Mode::Normal;
                self.message = "edit cancelled".into();
                return Ok(());
            }
            KeyCode::Enter => {
                self.mode = Mode::Normal;
                if let Some(id) = self.selected
                    && !buffer.trim().is_empty()
                {
                    self.editor.set_narration(id, index, buffer.trim())?;
                    self.message = "narration saved".into();
                }
                return Ok(());
            }
            KeyCode::Char(c) if !ctrl => {
                buffer.insert(byte(&buffer, cursor), c);
                cursor += 1;
            }
            KeyCode::Backspace if cursor > 0 => {
                let at = byte(&buffer, cursor - 1);
                buffer.remove(at);
                cursor -= 1;
            }
            KeyCode::Delete if cursor < buffer.chars().count() => {
                let at = byte(&buffer, cursor);
                buffer.remove(at);
            }
            KeyCode::Left if ctrl => cursor = word_left(&buffer, cursor),
            KeyCode::Right if ctrl => cursor = word_right(&buffer, cursor),
            KeyCode::Left => cursor = cursor.saturating_sub(1),
            KeyCode::Right => cursor = (cursor + 1).min(buffer.chars().count()),
            KeyCode::Home => cursor = 0,
            KeyCode::End => cursor = buffer.chars().count(),
            _ => {}
        }
        self.mode = Mode::Text {
            index,
            buffer,
            cursor,
        };
        Ok(())
    }

    /// Classes matching `filter`: fuzzily in the key (its characters in order, tighter
    /// matches first), else as a substring of the description (case-insensitive).
    #[must_use]
    pub fn class_choices(&self, filter: &str) -> Vec<(String, String)> {
        let f: Vec<char> = filter.to_lowercase().chars().collect();
        let mut scored: Vec<(usize, &narrated_dataset::TaxonomyClass)> = self
            .editor
            .taxonomy()
            .classes()
            .iter()
            .filter_map(|c| {
                let in_key = subsequence_span(&c.key, &f);
                let needle: String = f.iter().collect();
                let in_desc = c
                    .description
                    .to_lowercase()
                    .contains(&needle)
                    .then_some(1000);
                in_key.or(in_desc).map(|score| (score, c))
            })
            .collect();
        scored.sort_by_key(|(score, c)| (*score, c.id));
        scored
            .into_iter()
            .map(|(_, c)| (c.key.clone(), c.description.clone()))
            .collect()
    }

    fn class(
        &mut self,
        key: KeyEvent,
        mut filter: String,
        mut row: usize,
    ) -> crate::editor::Result<()> {
        let n = self.class_choices(&filter).len();
        match key.code {
            KeyCode::Esc => {
                self.mode = Mode::Normal;
                return Ok(());
            }
            KeyCode::Enter => {
                self.mode = Mode::Normal;
                if let (Some(id), Some((k, _))) =
                    (self.selected, self.class_choices(&filter).get(row))
                {
                    let k = k.clone();
                    self.editor.set_class(id, Some(&k))?;
                    self.message = format!("class {k}");
                }
                return Ok(());
            }
            KeyCode::Down => row = (row + 1).min(n.saturating_sub(1)),
            KeyCode::Up => row = row.saturating_sub(1),
            KeyCode::Backspace => {
                filter.pop();
                row = 0;
            }
            KeyCode::Char(c) => {
                filter.push(c);
                row = 0;
            }
            _ => {}
        }
        self.mode = Mode::Class { filter, row };
        Ok(())
    }
}

impl App {
    /// The nearest transcript word onset (`start`) or offset within 1 s of `t`, else `t`.
    fn nearest_word_edge(&self, t: Timestamp, start: bool) -> Timestamp {
        let limit = Duration::from_secs_f64(1.0);
        self.transcript
            .iter()
            .filter(|w| w.kind == TranscriptKind::Word)
            .map(|w| {
                if start {
                    w.interval.start
                } else {
                    w.interval.end
                }
            })
            .filter(|e| (*e - t).abs() <= limit)
            .min_by_key(|e| (*e - t).abs())
            .unwrap_or(t)
    }

    fn create_from_transcript(&mut self) -> crate::editor::Result<()> {
        let t = Timestamp::from_secs_f64(self.cursor);
        let Some(seg) = self
            .transcript
            .iter()
            .find(|r| r.kind == TranscriptKind::Segment && r.interval.contains(t))
            .cloned()
        else {
            self.message = "no transcript segment under the cursor".into();
            return Ok(());
        };
        let n = Narration {
            text: seg.text.clone(),
            source: NarrationSource::Participant,
            author: None,
            confidence: Some(seg.confidence),
        };
        let id = self
            .editor
            .create_draft(seg.interval.start, seg.interval.end, Some(n), None)?;
        self.selected = Some(id);
        self.message = format!("interval {id} from the transcript");
        Ok(())
    }

    fn create_from_weak_label(&mut self) -> crate::editor::Result<()> {
        let t = Timestamp::from_secs_f64(self.cursor);
        let Some(w) = self.weak.iter().find(|w| w.interval.contains(t)).cloned() else {
            self.message = "no weak label under the cursor".into();
            return Ok(());
        };
        let id = self.editor.create_draft(
            w.interval.start,
            w.interval.end,
            None,
            w.class_key.clone().or_else(|| Some(w.label.clone())),
        )?;
        self.selected = Some(id);
        self.message = format!("interval {id} from {}", w.source);
        Ok(())
    }

    fn next_to_review(&mut self) {
        let now = Timestamp::from_secs_f64(self.cursor);
        let pending = |i: &&narrated_dataset::AnnotatedInterval| {
            i.review == ReviewState::Flagged || i.narrations.is_empty() || i.class_key.is_none()
        };
        let ivs = self.editor.intervals();
        let found = ivs
            .iter()
            .filter(pending)
            .find(|i| i.interval.start > now)
            .or_else(|| ivs.iter().find(pending));
        match found {
            Some(i) => {
                self.selected = Some(i.id);
                self.cursor = i.interval.start.as_secs_f64();
                self.keep_cursor_visible();
            }
            None => self.message = "nothing left to review".into(),
        }
    }

    fn prompt(&mut self, key: KeyEvent, kind: PromptKind, mut buffer: String) {
        match key.code {
            KeyCode::Esc => {
                self.mode = Mode::Normal;
                return;
            }
            KeyCode::Enter => {
                self.mode = Mode::Normal;
                match kind {
                    PromptKind::Search => self.search(&buffer),
                    PromptKind::Mapping => {
                        let preview = crate::editor::script::parse_mapping(&buffer)
                            .and_then(|e| {
                                e.ok_or_else(|| {
                                    crate::editor::EditError::Invalid(format!(
                                        "`{buffer}`: expected map, unmap, addclass, renameclass or describe"
                                    ))
                                })
                            })
                            .and_then(|e| self.editor.preview_mapping(&e));
                        match preview {
                            Ok(p) => self.mode = Mode::Preview(Box::new(p)),
                            Err(e) => self.message = e.to_string(),
                        }
                    }
                    PromptKind::GoTo => match parse_time(&buffer) {
                        Some(t) => {
                            self.cursor = t;
                            self.keep_cursor_visible();
                        }
                        None => {
                            self.message = format!("`{buffer}` is not a time (seconds or m:ss)");
                        }
                    },
                }
                return;
            }
            KeyCode::Backspace => {
                buffer.pop();
            }
            KeyCode::Char(c) => buffer.push(c),
            _ => {}
        }
        self.mode = Mode::Prompt { kind, buffer };
    }

    /// Jumps to the first interval narration or transcript segment after the cursor
    /// matching `pattern` (wrapping around).
    fn search(&mut self, pattern: &str) {
        let re = match regex::RegexBuilder::new(pattern)
            .case_insensitive(true)
            .build()
        {
            Ok(r) => r,
            Err(e) => {
                self.message = format!("bad regex: {e}");
                return;
            }
        };
        let mut hits: Vec<(Timestamp, Option<u64>)> = self
            .editor
            .intervals()
            .iter()
            .filter(|i| i.narrations.iter().any(|n| re.is_match(&n.text)))
            .map(|i| (i.interval.start, Some(i.id)))
            .chain(
                self.transcript
                    .iter()
                    .filter(|r| r.kind == TranscriptKind::Segment && re.is_match(&r.text))
                    .map(|r| (r.interval.start, None)),
            )
            .collect();
        hits.sort();
        let now = Timestamp::from_secs_f64(self.cursor);
        let Some(&(t, id)) = hits.iter().find(|(t, _)| *t > now).or(hits.first()) else {
            self.message = format!("no match for /{pattern}/");
            return;
        };
        self.cursor = t.as_secs_f64();
        if id.is_some() {
            self.selected = id;
        }
        self.message = format!("/{pattern}/: {} matches", hits.len());
        self.keep_cursor_visible();
    }

    /// The weak-label sources, in order of first appearance (at most six rows).
    #[must_use]
    pub fn weak_tiers(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for w in &self.weak {
            if !out.contains(&w.source) && out.len() < 6 {
                out.push(w.source.clone());
            }
        }
        out
    }

    /// Inserts pasted text into the narration being edited (bracketed paste).
    pub fn paste(&mut self, text: &str) {
        if let Mode::Text { buffer, cursor, .. } = &mut self.mode {
            let clean: String = text.chars().filter(|c| !c.is_control()).collect();
            let at = buffer
                .char_indices()
                .nth(*cursor)
                .map_or(buffer.len(), |(b, _)| b);
            buffer.insert_str(at, &clean);
            *cursor += clean.chars().count();
        }
    }

    /// The positions with a track, in table order.
    #[must_use]
    pub fn position_labels(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for t in &self.signals.tracks {
            if !out.contains(&t.label) {
                out.push(t.label.clone());
            }
        }
        out
    }

    fn positions(&mut self, key: KeyEvent, mut row: usize) {
        let labels = self.position_labels();
        match key.code {
            KeyCode::Esc | KeyCode::Enter | KeyCode::Char('P') => {
                self.mode = Mode::Normal;
                return;
            }
            KeyCode::Down => row = (row + 1).min(labels.len().saturating_sub(1)),
            KeyCode::Up => row = row.saturating_sub(1),
            KeyCode::Char(' ') => {
                if let Some(l) = labels.get(row)
                    && !self.hidden.remove(l)
                {
                    self.hidden.insert(l.clone());
                }
            }
            _ => {}
        }
        self.mode = Mode::Positions { row };
    }

    /// The validation findings for the panel.
    #[must_use]
    pub fn issues(&self) -> Vec<crate::Issue> {
        crate::validate(
            self.editor.intervals(),
            self.editor.taxonomy(),
            Interval::from_secs(0.0, self.duration_s),
        )
    }

    fn validation(&mut self, key: KeyEvent, mut row: usize) {
        let issues = self.issues();
        match key.code {
            KeyCode::Esc | KeyCode::Char('v') => {
                self.mode = Mode::Normal;
                return;
            }
            KeyCode::Enter => {
                self.mode = Mode::Normal;
                if let Some(i) = issues.get(row)
                    && let Some(iv) = self.editor.get(i.interval_id)
                {
                    self.cursor = iv.interval.start.as_secs_f64();
                    self.selected = Some(iv.id);
                    self.keep_cursor_visible();
                }
                return;
            }
            KeyCode::Down => row = (row + 1).min(issues.len().saturating_sub(1)),
            KeyCode::Up => row = row.saturating_sub(1),
            _ => {}
        }
        self.mode = Mode::Validation { row };
    }

    /// Plays `span` of the session audio with the first player found (ffplay, aplay).
    fn play(&mut self, span: Interval) {
        let Some(audio) = self.audio.clone().filter(|p| p.is_file()) else {
            self.message = "this session has no audio".into();
            return;
        };
        let Some(player) = ["ffplay", "aplay"].into_iter().find(|p| on_path(p)) else {
            self.message = "no audio player found (install ffplay or aplay)".into();
            return;
        };
        let clip = std::env::temp_dir().join(format!("narrated-play-{}.wav", std::process::id()));
        let written = fs_err::read(&audio).ok().and_then(|bytes| {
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
            self.message = "cannot read the session audio".into();
            return;
        }
        let mut cmd = std::process::Command::new(player);
        if player == "ffplay" {
            cmd.args(["-nodisp", "-autoexit", "-loglevel", "quiet"]);
        } else {
            cmd.arg("-q");
        }
        let spawned = cmd
            .arg(&clip)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn();
        self.message = match spawned {
            Ok(_) => format!("playing with {player}"),
            Err(e) => format!("{player} failed: {e}"),
        };
    }
}

/// The length of the shortest window of `text` holding `pattern`'s characters in order
/// (`0` for an empty pattern), `None` when they are not all there.
fn subsequence_span(text: &str, pattern: &[char]) -> Option<usize> {
    if pattern.is_empty() {
        return Some(0);
    }
    let chars: Vec<char> = text.chars().collect();
    (0..chars.len())
        .filter(|&start| chars[start] == pattern[0])
        .filter_map(|start| {
            let mut k = 0;
            for (i, c) in chars[start..].iter().enumerate() {
                if *c == pattern[k] {
                    k += 1;
                    if k == pattern.len() {
                        return Some(i + 1);
                    }
                }
            }
            None
        })
        .min()
}

fn on_path(program: &str) -> bool {
    std::env::var_os("PATH")
        .is_some_and(|paths| std::env::split_paths(&paths).any(|d| d.join(program).is_file()))
}

/// Seconds from `12.5` or `1:02.5`.
fn parse_time(s: &str) -> Option<f64> {
    let s = s.trim();
    let v = match s.split_once(':') {
        Some((m, sec)) => m.parse::<f64>().ok()? * 60.0 + sec.parse::<f64>().ok()?,
        None => s.parse().ok()?,
    };
    v.is_finite().then_some(v)
}

fn word_left(s: &str, cursor: usize) -> usize {
    let chars: Vec<char> = s.chars().collect();
    let mut i = cursor;
    while i > 0 && chars[i - 1] == ' ' {
        i -= 1;
    }
    while i > 0 && chars[i - 1] != ' ' {
        i -= 1;
    }
    i
}

fn word_right(s: &str, cursor: usize) -> usize {
    let chars: Vec<char> = s.chars().collect();
    let mut i = cursor;
    while i < chars.len() && chars[i] != ' ' {
        i += 1;
    }
    while i < chars.len() && chars[i] == ' ' {
        i += 1;
    }
    i
}
