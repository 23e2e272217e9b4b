//! The keymap: one table that drives both key handling and the help overlay, so the help
//! can never drift from what the keys do.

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
    /// Jump to the next interval that is flagged, unnarrated or unclassed.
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

/// The action bound to `key`.
#[must_use]
pub fn action(key: &KeyEvent) -> Option<Action> {
    // Shifted characters arrive with SHIFT on some terminals: compare characters alone.
    BINDINGS
        .iter()
        .find(|(code, mods, ..)| match (code, key.code) {
            (KeyCode::Char(a), KeyCode::Char(b)) => {
                *a == b
                    && key.modifiers.contains(KeyModifiers::CONTROL)
                        == mods.contains(KeyModifiers::CONTROL)
            }
            _ => *code == key.code && key.modifiers == *mods,
        })
        .map(|b| b.3)
}

/// Help lines, generated from [`BINDINGS`].
#[must_use]
pub fn help_lines() -> Vec<String> {
    BINDINGS
        .iter()
        .map(|(_, _, shown, _, what)| format!("{shown:>5}  {what}"))
        .collect()
}
