//! The UI's state machine: the shared [`State`] and the active [`Mode`], each mode a
//! [`Component`] (`modes/`). Every edit goes through the state's [`Editor`], so it is
//! journaled before the screen shows it saved.

use super::component::Component;
use super::keymap::Keymap;
use super::modes::{ClassPicker, Help, Positions, Preview, Prompt, TextEdit, Timeline, Validation};
use super::state::State;
use crate::editor::Editor;
use ratatui::crossterm::event::KeyEvent;
use std::path::PathBuf;

/// What the keyboard is doing: one variant per component.
#[derive(Clone, Debug, PartialEq)]
pub enum Mode {
    /// Timeline navigation and edit keys.
    Normal,
    /// Typing a narration.
    Text(TextEdit),
    /// Choosing a class.
    Class(ClassPicker),
    /// The help overlay.
    Help,
    /// A one-line prompt: regex search, go-to-time or a mapping command.
    Prompt(Prompt),
    /// The validation panel.
    Validation(Validation),
    /// A mapping edit's preview, waiting for y (accept) or n (reject).
    Preview(Box<Preview>),
    /// Choosing the positions shown.
    Positions(Positions),
}

impl Mode {
    /// The mode's component, for drawing.
    #[must_use]
    pub fn component(&self) -> &dyn Component {
        match self {
            Self::Normal => &Timeline,
            Self::Help => &Help,
            Self::Text(c) => c,
            Self::Class(c) => c,
            Self::Prompt(c) => c,
            Self::Validation(c) => c,
            Self::Preview(c) => c.as_ref(),
            Self::Positions(c) => c,
        }
    }

    fn component_mut<R>(&mut self, f: impl FnOnce(&mut dyn Component) -> R) -> R {
        match self {
            Self::Normal => f(&mut Timeline),
            Self::Help => f(&mut Help),
            Self::Text(c) => f(c),
            Self::Class(c) => f(c),
            Self::Prompt(c) => f(c),
            Self::Validation(c) => f(c),
            Self::Preview(c) => f(c.as_mut()),
            Self::Positions(c) => f(c),
        }
    }
}

/// The UI: shared state and the active mode.
pub struct App {
    pub(crate) state: State,
    pub(crate) mode: Mode,
}

impl App {
    /// The UI over `state`, in the timeline.
    #[must_use]
    pub fn new(state: State) -> Self {
        Self {
            state,
            mode: Mode::Normal,
        }
    }

    /// Handles one key in the active mode.
    pub fn key(&mut self, key: KeyEvent) {
        let state = &mut self.state;
        match self.mode.component_mut(|c| c.key(key, state)) {
            Ok(Some(next)) => self.mode = next,
            Ok(None) => {}
            Err(e) => self.state.message = e.to_string(),
        }
    }

    /// Inserts pasted text into the narration being edited (bracketed paste); ignored
    /// in every other mode.
    pub fn paste(&mut self, text: &str) {
        if let Mode::Text(edit) = &mut self.mode {
            edit.paste(text);
        }
    }

    /// Whether `quit` was pressed.
    #[must_use]
    pub fn quit(&self) -> bool {
        self.state.quit
    }

    /// Replaces the timeline's key bindings (a user's keymap file).
    pub fn set_keymap(&mut self, keymap: Keymap) {
        self.state.keymap = keymap;
    }

    /// The session's audio on the session clock, for playback.
    pub fn set_audio(&mut self, audio: PathBuf) {
        self.state.audio = Some(audio);
    }

    /// A model's proposals to show as a tier (the session's `predictions.arrow`).
    pub fn set_proposals(&mut self, proposals: Option<narrated_dataset::Predictions>) {
        self.state.proposals = proposals;
    }

    /// The model proposals the `model` tier shows.
    #[must_use]
    pub fn proposals(&self) -> Option<&narrated_dataset::Predictions> {
        self.state.proposals.as_ref()
    }

    /// The editing core.
    #[must_use]
    pub fn editor(&self) -> &Editor {
        &self.state.editor
    }
}
