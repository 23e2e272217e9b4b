//! The overlay panels: help, validation findings, the positions shown, and a mapping
//! edit's preview.

use crate::editor::{MappingPreview, Result};
use crate::tui::app::Mode;
use crate::tui::component::Component;
use crate::tui::draw::{highlighted, panel, truncate};
use crate::tui::state::State;
use ratatui::Frame;
use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;
use ratatui::text::Line;

/// The keymap, generated from the bindings in force; any key closes it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Help;

impl Component for Help {
    fn key(&mut self, _key: KeyEvent, _st: &mut State) -> Result<Option<Mode>> {
        Ok(Some(Mode::Normal))
    }

    fn draw(&self, frame: &mut Frame, area: Rect, st: &State) {
        // Two columns, so every binding fits a 24-line terminal.
        let help = st.keymap.help_lines();
        let half = help.len().div_ceil(2);
        let lines: Vec<Line> = (0..half)
            .map(|i| {
                let right = help.get(i + half).map_or("", String::as_str);
                Line::from(format!("{:<34}{right}", help[i]))
            })
            .collect();
        panel(frame, area, 72, " keys (any key closes) ", lines);
    }

    fn name(&self) -> &'static str {
        "HELP"
    }
}

/// The validation findings; Enter jumps to the highlighted one's interval.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Validation {
    /// Highlighted finding.
    pub row: usize,
}

impl Component for Validation {
    fn key(&mut self, key: KeyEvent, st: &mut State) -> Result<Option<Mode>> {
        let issues = st.issues();
        match key.code {
            KeyCode::Esc | KeyCode::Char('v') => return Ok(Some(Mode::Normal)),
            KeyCode::Enter => {
                if let Some(i) = issues.get(self.row) {
                    st.jump_to(i.interval_id);
                }
                return Ok(Some(Mode::Normal));
            }
            KeyCode::Down => self.row = (self.row + 1).min(issues.len().saturating_sub(1)),
            KeyCode::Up => self.row = self.row.saturating_sub(1),
            _ => {}
        }
        Ok(None)
    }

    fn draw(&self, frame: &mut Frame, area: Rect, st: &State) {
        let issues = st.issues();
        let mut lines = highlighted(
            issues.iter().map(|x| {
                format!(
                    "#{:<4} {:?}: {}",
                    x.interval_id,
                    x.severity,
                    truncate(&x.message, 60)
                )
            }),
            self.row,
        );
        if lines.is_empty() {
            lines.push(Line::from("no findings"));
        }
        let title = format!(" validation: {} findings (Enter jumps) ", issues.len());
        panel(frame, area, 80, title, lines);
    }

    fn name(&self) -> &'static str {
        "CHECK"
    }
}

/// Which positions the signal rows show; space toggles the highlighted one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Positions {
    /// Highlighted position.
    pub row: usize,
}

impl Component for Positions {
    fn key(&mut self, key: KeyEvent, st: &mut State) -> Result<Option<Mode>> {
        let labels = st.position_labels();
        match key.code {
            KeyCode::Esc | KeyCode::Enter | KeyCode::Char('P') => return Ok(Some(Mode::Normal)),
            KeyCode::Down => self.row = (self.row + 1).min(labels.len().saturating_sub(1)),
            KeyCode::Up => self.row = self.row.saturating_sub(1),
            KeyCode::Char(' ') => {
                if let Some(l) = labels.get(self.row)
                    && !st.hidden.remove(l)
                {
                    st.hidden.insert(l.clone());
                }
            }
            _ => {}
        }
        Ok(None)
    }

    fn draw(&self, frame: &mut Frame, area: Rect, st: &State) {
        let lines = highlighted(
            st.position_labels()
                .iter()
                .map(|l| format!("[{}] {l}", if st.hidden.contains(l) { ' ' } else { 'x' })),
            self.row,
        );
        panel(frame, area, 30, " positions (space) ", lines);
    }

    fn name(&self) -> &'static str {
        "POSITIONS"
    }
}

/// A mapping edit's effect on every interval, applied on y or Enter, discarded on any
/// other key.
#[derive(Clone, Debug, PartialEq)]
pub struct Preview(pub MappingPreview);

impl Component for Preview {
    fn key(&mut self, key: KeyEvent, st: &mut State) -> Result<Option<Mode>> {
        if matches!(key.code, KeyCode::Char('y') | KeyCode::Enter) {
            let n = self.0.changes.len();
            let version = self.0.taxonomy.version().to_owned();
            st.editor.apply_mapping(self.0.clone())?;
            st.message = format!("taxonomy {version}: {n} intervals re-classed");
        } else {
            st.message = "mapping edit discarded".into();
        }
        Ok(Some(Mode::Normal))
    }

    fn draw(&self, frame: &mut Frame, area: Rect, st: &State) {
        let p = &self.0;
        let mut lines: Vec<Line> = p
            .changes
            .iter()
            .map(|(id, from, to)| {
                Line::from(format!(
                    "#{id:<5} {} → {}",
                    from.as_deref().unwrap_or("–"),
                    to.as_deref().unwrap_or("–")
                ))
            })
            .collect();
        if lines.is_empty() {
            lines.push(Line::from("no interval changes class"));
        }
        lines.push(Line::from("y accept · n discard"));
        let title = format!(
            " taxonomy {} → {}: {} intervals change class ",
            st.editor.taxonomy().version(),
            p.taxonomy.version(),
            p.changes.len()
        );
        panel(frame, area, 64, title, lines);
    }

    fn name(&self) -> &'static str {
        "PREVIEW"
    }
}
