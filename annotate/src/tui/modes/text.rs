//! Typing a narration: a one-line editor with word motion and bracketed paste.

use crate::editor::Result;
use crate::tui::app::Mode;
use crate::tui::component::Component;
use crate::tui::state::State;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::style::{Modifier, Style};
use ratatui::text::{Line, Span};

/// The narration being typed for the selected interval.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TextEdit {
    /// Narration index (the interval's narration count = a new paraphrase).
    pub index: usize,
    /// The text being edited.
    pub buffer: String,
    /// Cursor position, in characters.
    pub cursor: usize,
}

impl TextEdit {
    /// Editing narration `index`, starting from `buffer` with the cursor at its end.
    #[must_use]
    pub fn new(index: usize, buffer: String) -> Self {
        let cursor = buffer.chars().count();
        Self {
            index,
            buffer,
            cursor,
        }
    }

    /// Inserts `text` at the cursor, control characters (newlines of a pasted
    /// paragraph) dropped: a narration is one line.
    pub fn paste(&mut self, text: &str) {
        let clean: String = text.chars().filter(|c| !c.is_control()).collect();
        let at = self.byte(self.cursor);
        self.buffer.insert_str(at, &clean);
        self.cursor += clean.chars().count();
    }

    /// The byte offset of character `c` (the end when past it).
    fn byte(&self, c: usize) -> usize {
        self.buffer
            .char_indices()
            .nth(c)
            .map_or(self.buffer.len(), |(b, _)| b)
    }

    fn len(&self) -> usize {
        self.buffer.chars().count()
    }
}

impl Component for TextEdit {
    fn key(&mut self, key: KeyEvent, st: &mut State) -> Result<Option<Mode>> {
        let ctrl = key.modifiers.contains(KeyModifiers::CONTROL);
        match key.code {
            KeyCode::Esc => {
                st.message = "edit cancelled".into();
                return Ok(Some(Mode::Normal));
            }
            KeyCode::Enter => {
                let text = self.buffer.trim();
                if let Some(id) = st.selected
                    && !text.is_empty()
                {
                    st.editor.set_narration(id, self.index, text)?;
                    st.message = "narration saved".into();
                }
                return Ok(Some(Mode::Normal));
            }
            KeyCode::Char(c) if !ctrl => {
                let at = self.byte(self.cursor);
                self.buffer.insert(at, c);
                self.cursor += 1;
            }
            KeyCode::Backspace if self.cursor > 0 => {
                self.cursor -= 1;
                let at = self.byte(self.cursor);
                self.buffer.remove(at);
            }
            KeyCode::Delete if self.cursor < self.len() => {
                let at = self.byte(self.cursor);
                self.buffer.remove(at);
            }
            KeyCode::Left if ctrl => self.cursor = word_left(&self.buffer, self.cursor),
            KeyCode::Right if ctrl => self.cursor = word_right(&self.buffer, self.cursor),
            KeyCode::Left => self.cursor = self.cursor.saturating_sub(1),
            KeyCode::Right => self.cursor = (self.cursor + 1).min(self.len()),
            KeyCode::Home => self.cursor = 0,
            KeyCode::End => self.cursor = self.len(),
            _ => {}
        }
        Ok(None)
    }

    fn detail(&self) -> Option<Line<'static>> {
        let before: String = self.buffer.chars().take(self.cursor).collect();
        let after: String = self.buffer.chars().skip(self.cursor).collect();
        Some(Line::from(vec![
            Span::raw(format!("narration {}> {before}", self.index + 1)),
            Span::styled("▏", Style::default().add_modifier(Modifier::SLOW_BLINK)),
            Span::raw(after),
        ]))
    }

    fn name(&self) -> &'static str {
        "TEXT"
    }
}

/// The start of the word before `cursor` (Ctrl-Left).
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

/// The start of the word after `cursor` (Ctrl-Right).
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
