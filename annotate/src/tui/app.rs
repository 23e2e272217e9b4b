//! The annotation UI's state machine: modes, the view, and what each key does. Every
//! edit goes through the [`Editor`], so it is journaled before the screen shows it saved.

use super::keymap::{self, Action};
use super::signals::Signals;
use crate::editor::Editor;
use narrated_dataset::{ReviewState, Timestamp, TranscriptEntry, WeakLabel};
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

/// What the keyboard is doing.
#[derive(Clone, Debug, PartialEq, Eq)]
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
        };
        if let Err(e) = result {
            self.message = e.to_string();
        }
    }

    fn normal(&mut self, key: KeyEvent) -> crate::editor::Result<()> {
        let Some(action) = keymap::action(&key) else {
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
            _ => self.on_selected(action, t)?,
        }
        self.keep_cursor_visible();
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

    /// Classes matching `filter` (substring of key or description, case-insensitive).
    #[must_use]
    pub fn class_choices(&self, filter: &str) -> Vec<(String, String)> {
        let f = filter.to_lowercase();
        self.editor
            .taxonomy()
            .classes()
            .iter()
            .filter(|c| c.key.contains(&f) || c.description.to_lowercase().contains(&f))
            .map(|c| (c.key.clone(), c.description.clone()))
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
