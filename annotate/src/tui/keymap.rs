//! The keymap: one table that drives both key handling and the help overlay, so the help
//! can never drift from what the keys do. Any binding can be overridden from TOML:
//!
//! ```toml
//! [keys]
//! undo = "z"            # action names are the snake_case of [`Action`]'s variants
//! redo = "ctrl-y"       # ctrl-/shift-/alt- prefixes; left right up down tab backtab
//! pan_left = "shift-h"  # enter esc space backspace home end, or one character
//! ```

use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

/// What a key does in the timeline.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    /// Cursor one column left.
    CursorLeft,
    /// Cursor one column right.
    CursorRight,
    /// View a tenth of its span left.
    PanLeft,
    /// View a tenth of its span right.
    PanRight,
    /// Halve the visible span.
    ZoomIn,
    /// Double the visible span.
    ZoomOut,
    /// Select the next interval (and move the cursor to it).
    NextInterval,
    /// Select the previous interval.
    PrevInterval,
    /// New 2 s interval at the cursor.
    Create,
    /// Delete the selected interval.
    Delete,
    /// Edit the primary narration.
    EditNarration,
    /// Add a paraphrase.
    AddParaphrase,
    /// Pick the class from the taxonomy.
    PickClass,
    /// Selected interval starts at the cursor.
    MarkStart,
    /// Selected interval ends at the cursor.
    MarkEnd,
    /// Split the selected interval at the cursor.
    Split,
    /// Merge the selected interval with the next.
    Merge,
    /// Toggle the review flag.
    Flag,
    /// Undo.
    Undo,
    /// Redo.
    Redo,
    /// Snapshot + journal compaction.
    Save,
    /// Start boundary one step earlier.
    StartEarlier,
    /// Start boundary one step later.
    StartLater,
    /// End boundary one step earlier.
    EndEarlier,
    /// End boundary one step later.
    EndLater,
    /// Cycle the nudge step: one sample, 100 ms, 1 s.
    CycleStep,
    /// Snap both boundaries to the nearest transcript word boundary (within 1 s).
    SnapToWords,
    /// Snap both boundaries to the neighbouring intervals (previous end, next start).
    SnapToNeighbours,
    /// New interval from the transcript segment under the cursor.
    FromTranscript,
    /// New interval from the weak label under the cursor.
    FromWeakLabel,
    /// New interval from the model's proposal under the cursor (its caption and class).
    FromProposal,
    /// Jump to the next interval that is flagged, unnarrated, unclassed or still holds
    /// an unreviewed model caption.
    NextToReview,
    /// Regex search over narrations and the transcript.
    Search,
    /// Go to a time.
    GoTo,
    /// The validation panel.
    Validation,
    /// Play the selected interval's audio.
    Play,
    /// Edit the class mapping (taxonomy and synonyms), with a preview.
    Mapping,
    /// Mark: the first press remembers the cursor, the second creates an interval from
    /// there to the cursor (segmenting while scrolling through the data).
    Mark,
    /// Cycle the channel group the signal rows show (acc, free acc, gyro magnitude).
    CycleGroup,
    /// Choose which positions are shown.
    Positions,
    /// The next paraphrase becomes the primary narration.
    Promote,
    /// Remove the last narration.
    RemoveNarration,
    /// This help.
    Help,
    /// Leave (every edit is already on disk).
    Quit,
}

/// The default bindings: `(key, modifiers, shown as, action, description)`.
pub const BINDINGS: &[(KeyCode, KeyModifiers, &str, Action, &str)] = &[
    (
        KeyCode::Left,
        KeyModifiers::NONE,
        "←",
        Action::CursorLeft,
        "cursor left",
    ),
    (
        KeyCode::Right,
        KeyModifiers::NONE,
        "→",
        Action::CursorRight,
        "cursor right",
    ),
    (
        KeyCode::Left,
        KeyModifiers::SHIFT,
        "⇧←",
        Action::PanLeft,
        "pan left",
    ),
    (
        KeyCode::Right,
        KeyModifiers::SHIFT,
        "⇧→",
        Action::PanRight,
        "pan right",
    ),
    (
        KeyCode::Char('+'),
        KeyModifiers::NONE,
        "+",
        Action::ZoomIn,
        "zoom in",
    ),
    (
        KeyCode::Char('-'),
        KeyModifiers::NONE,
        "-",
        Action::ZoomOut,
        "zoom out",
    ),
    (
        KeyCode::Tab,
        KeyModifiers::NONE,
        "Tab",
        Action::NextInterval,
        "next interval",
    ),
    (
        KeyCode::BackTab,
        KeyModifiers::SHIFT,
        "⇧Tab",
        Action::PrevInterval,
        "previous interval",
    ),
    (
        KeyCode::Char('n'),
        KeyModifiers::NONE,
        "n",
        Action::Create,
        "new interval at cursor",
    ),
    (
        KeyCode::Char('x'),
        KeyModifiers::NONE,
        "x",
        Action::Delete,
        "delete interval",
    ),
    (
        KeyCode::Char('e'),
        KeyModifiers::NONE,
        "e",
        Action::EditNarration,
        "edit narration",
    ),
    (
        KeyCode::Char('a'),
        KeyModifiers::NONE,
        "a",
        Action::AddParaphrase,
        "add paraphrase",
    ),
    (
        KeyCode::Char('c'),
        KeyModifiers::NONE,
        "c",
        Action::PickClass,
        "pick class",
    ),
    (
        KeyCode::Char('['),
        KeyModifiers::NONE,
        "[",
        Action::MarkStart,
        "start at cursor",
    ),
    (
        KeyCode::Char(']'),
        KeyModifiers::NONE,
        "]",
        Action::MarkEnd,
        "end at cursor",
    ),
    (
        KeyCode::Char('s'),
        KeyModifiers::NONE,
        "s",
        Action::Split,
        "split at cursor",
    ),
    (
        KeyCode::Char('m'),
        KeyModifiers::NONE,
        "m",
        Action::Merge,
        "merge with next",
    ),
    (
        KeyCode::Char('f'),
        KeyModifiers::NONE,
        "f",
        Action::Flag,
        "toggle review flag",
    ),
    (
        KeyCode::Char('u'),
        KeyModifiers::NONE,
        "u",
        Action::Undo,
        "undo",
    ),
    (
        KeyCode::Char('r'),
        KeyModifiers::CONTROL,
        "^R",
        Action::Redo,
        "redo",
    ),
    (
        KeyCode::Char('w'),
        KeyModifiers::NONE,
        "w",
        Action::Save,
        "write snapshot",
    ),
    (
        KeyCode::Char(','),
        KeyModifiers::NONE,
        ",",
        Action::StartEarlier,
        "start − step",
    ),
    (
        KeyCode::Char('.'),
        KeyModifiers::NONE,
        ".",
        Action::StartLater,
        "start + step",
    ),
    (
        KeyCode::Char('<'),
        KeyModifiers::NONE,
        "<",
        Action::EndEarlier,
        "end − step",
    ),
    (
        KeyCode::Char('>'),
        KeyModifiers::NONE,
        ">",
        Action::EndLater,
        "end + step",
    ),
    (
        KeyCode::Char('t'),
        KeyModifiers::NONE,
        "t",
        Action::CycleStep,
        "step: sample/100ms/1s",
    ),
    (
        KeyCode::Char('b'),
        KeyModifiers::NONE,
        "b",
        Action::SnapToWords,
        "snap to words",
    ),
    (
        KeyCode::Char('j'),
        KeyModifiers::NONE,
        "j",
        Action::SnapToNeighbours,
        "snap to neighbours",
    ),
    (
        KeyCode::Char('T'),
        KeyModifiers::NONE,
        "T",
        Action::FromTranscript,
        "interval from speech",
    ),
    (
        KeyCode::Char('W'),
        KeyModifiers::NONE,
        "W",
        Action::FromWeakLabel,
        "interval from weak label",
    ),
    (
        KeyCode::Char('A'),
        KeyModifiers::NONE,
        "A",
        Action::FromProposal,
        "interval from model proposal",
    ),
    (
        KeyCode::Char('F'),
        KeyModifiers::NONE,
        "F",
        Action::NextToReview,
        "next to review",
    ),
    (
        KeyCode::Char('/'),
        KeyModifiers::NONE,
        "/",
        Action::Search,
        "regex search",
    ),
    (
        KeyCode::Char('g'),
        KeyModifiers::NONE,
        "g",
        Action::GoTo,
        "go to time",
    ),
    (
        KeyCode::Char('v'),
        KeyModifiers::NONE,
        "v",
        Action::Validation,
        "validation panel",
    ),
    (
        KeyCode::Char('p'),
        KeyModifiers::NONE,
        "p",
        Action::Play,
        "play interval audio",
    ),
    (
        KeyCode::Char('M'),
        KeyModifiers::NONE,
        "M",
        Action::Mapping,
        "edit the class mapping",
    ),
    (
        KeyCode::Char('k'),
        KeyModifiers::NONE,
        "k",
        Action::Mark,
        "mark start / mark end",
    ),
    (
        KeyCode::Char('G'),
        KeyModifiers::NONE,
        "G",
        Action::CycleGroup,
        "signal: acc/free acc/gyro",
    ),
    (
        KeyCode::Char('P'),
        KeyModifiers::NONE,
        "P",
        Action::Positions,
        "show/hide positions",
    ),
    (
        KeyCode::Char('R'),
        KeyModifiers::NONE,
        "R",
        Action::Promote,
        "next paraphrase first",
    ),
    (
        KeyCode::Char('X'),
        KeyModifiers::NONE,
        "X",
        Action::RemoveNarration,
        "remove last narration",
    ),
    (
        KeyCode::Char('?'),
        KeyModifiers::NONE,
        "?",
        Action::Help,
        "help",
    ),
    (
        KeyCode::Char('q'),
        KeyModifiers::NONE,
        "q",
        Action::Quit,
        "quit",
    ),
];

impl Action {
    /// The action's name in keymap files: its variant in snake case (`pan_left`).
    #[must_use]
    pub fn name(self) -> String {
        let mut out = String::new();
        for (i, c) in format!("{self:?}").chars().enumerate() {
            if c.is_ascii_uppercase() {
                if i > 0 {
                    out.push('_');
                }
                out.push(c.to_ascii_lowercase());
            } else {
                out.push(c);
            }
        }
        out
    }
}

/// One binding: key, modifiers, how the help shows it, the action, what it does.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Binding {
    code: KeyCode,
    mods: KeyModifiers,
    shown: String,
    action: Action,
    help: &'static str,
}

/// The bindings in force.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Keymap {
    bindings: Vec<Binding>,
}

impl Default for Keymap {
    fn default() -> Self {
        Self {
            bindings: BINDINGS
                .iter()
                .map(|(code, mods, shown, action, help)| Binding {
                    code: *code,
                    mods: *mods,
                    shown: (*shown).to_owned(),
                    action: *action,
                    help,
                })
                .collect(),
        }
    }
}

/// A key spec such as `z`, `ctrl-y`, `shift-left`, `tab`.
fn parse_key(spec: &str) -> Option<(KeyCode, KeyModifiers)> {
    let mut mods = KeyModifiers::NONE;
    let mut rest = spec;
    loop {
        let lower = rest.to_ascii_lowercase();
        let (m, n) = if lower.starts_with("ctrl-") {
            (KeyModifiers::CONTROL, 5)
        } else if lower.starts_with("shift-") {
            (KeyModifiers::SHIFT, 6)
        } else if lower.starts_with("alt-") {
            (KeyModifiers::ALT, 4)
        } else {
            break;
        };
        mods |= m;
        rest = &rest[n..];
    }
    let code = match rest.to_ascii_lowercase().as_str() {
        "left" => KeyCode::Left,
        "right" => KeyCode::Right,
        "up" => KeyCode::Up,
        "down" => KeyCode::Down,
        "tab" => KeyCode::Tab,
        "backtab" => KeyCode::BackTab,
        "enter" => KeyCode::Enter,
        "esc" => KeyCode::Esc,
        "space" => KeyCode::Char(' '),
        "backspace" => KeyCode::Backspace,
        "home" => KeyCode::Home,
        "end" => KeyCode::End,
        _ => {
            let mut chars = rest.chars();
            let c = chars.next()?;
            if chars.next().is_some() {
                return None;
            }
            KeyCode::Char(c)
        }
    };
    Some((code, mods))
}

impl Keymap {
    /// The default keymap with the `[keys]` overrides of a TOML file; an unknown action
    /// or key spec is an error naming it.
    pub fn from_toml(text: &str) -> Result<Self, crate::FormatError> {
        use crate::FormatError;
        #[derive(serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        struct File {
            #[serde(default)]
            keys: std::collections::BTreeMap<String, String>,
        }
        let file: File = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| text[..s.start].matches('\n').count() + 1);
            let message = e.message().to_owned();
            line.map_or_else(
                || FormatError::file(&message),
                |n| FormatError::line(n, &message),
            )
        })?;
        let mut map = Self::default();
        for (name, spec) in &file.keys {
            let (code, mods) = parse_key(spec)
                .ok_or_else(|| FormatError::file(format!("keys.{name}: `{spec}` is not a key")))?;
            let binding = map
                .bindings
                .iter_mut()
                .find(|b| b.action.name() == *name)
                .ok_or_else(|| FormatError::file(format!("keys.{name}: no such action")))?;
            binding.code = code;
            binding.mods = mods;
            binding.shown.clone_from(spec);
        }
        Ok(map)
    }

    /// The action bound to `key`.
    #[must_use]
    pub fn action(&self, key: &KeyEvent) -> Option<Action> {
        // Shifted characters arrive with SHIFT on some terminals: compare characters
        // and the Ctrl/Alt modifiers only.
        let strong = KeyModifiers::CONTROL | KeyModifiers::ALT;
        self.bindings
            .iter()
            .find(|b| match (b.code, key.code) {
                (KeyCode::Char(a), KeyCode::Char(c)) => {
                    a == c && (key.modifiers & strong) == (b.mods & strong)
                }
                _ => b.code == key.code && key.modifiers == b.mods,
            })
            .map(|b| b.action)
    }

    /// Help lines, generated from the bindings.
    #[must_use]
    pub fn help_lines(&self) -> Vec<String> {
        self.bindings
            .iter()
            .map(|b| format!("{:>5}  {}", b.shown, b.help))
            .collect()
    }
}

/// Help lines of the default keymap.
#[must_use]
pub fn help_lines() -> Vec<String> {
    Keymap::default().help_lines()
}
