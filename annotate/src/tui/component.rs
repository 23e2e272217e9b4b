//! One mode of the UI: how it takes a key and what it draws over the base screen.

use super::app::Mode;
use super::state::State;
use crate::editor::Result;
use ratatui::Frame;
use ratatui::crossterm::event::KeyEvent;
use ratatui::layout::Rect;
use ratatui::text::Line;

/// A mode of the UI. The shared [`State`] is passed in, so a component holds only what
/// its own input needs (a text buffer, a highlighted row) and every edit still goes
/// through the journaled editor in the state.
pub trait Component {
    /// Handles one key: `Ok(Some(mode))` switches to `mode`, `Ok(None)` stays. On an
    /// error the mode stays as it was (a narration being typed is kept) and the error
    /// goes to the status line.
    fn key(&mut self, key: KeyEvent, state: &mut State) -> Result<Option<Mode>>;

    /// Draws the mode's overlay over the base screen (`area` is the whole screen).
    fn draw(&self, _frame: &mut Frame, _area: Rect, _state: &State) {}

    /// A line the mode adds to the interval panel (the narration being typed).
    fn detail(&self) -> Option<Line<'static>> {
        None
    }

    /// The mode's name on the status line.
    fn name(&self) -> &'static str;
}
