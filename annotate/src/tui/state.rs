//! What every mode of the UI reads and changes: the editing core, what the screen shows
//! beside the intervals (signals, transcript, weak labels, a model's proposals), the view, the selection and
//! the status message. The modes ([`super::modes`]) hold only their own input state.

use super::keymap::Keymap;
use super::signals::Signals;
use super::view::View;
use crate::editor::Editor;
use narrated_dataset::{
    AnnotatedInterval, ChannelGroup, Duration, Interval, Predictions, Timestamp, TranscriptEntry,
    WeakLabel,
};
use std::collections::BTreeSet;
use std::path::PathBuf;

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
    /// The step at grid rate `rate` (Hz).
    #[must_use]
    pub fn span(self, rate: f64) -> Duration {
        match self {
            Self::Sample => Duration::from_secs_f64(1.0 / rate.max(1.0)),
            Self::Tenth => Duration::from_ms(100),
            Self::Second => Duration::from_ms(1000),
        }
    }

    /// The next step in the cycle sample → 100 ms → 1 s → sample.
    #[must_use]
    pub const fn next(self) -> Self {
        match self {
            Self::Sample => Self::Tenth,
            Self::Tenth => Self::Second,
            Self::Second => Self::Sample,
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

/// The state shared by every mode.
pub struct State {
    /// The editing core: every change goes through it, journaled before it is shown.
    pub(crate) editor: Editor,
    /// Signal overviews.
    pub(crate) signals: Signals,
    /// Transcript rows (segments and words).
    pub(crate) transcript: Vec<TranscriptEntry>,
    /// Weak labels, every tier.
    pub(crate) weak: Vec<WeakLabel>,
    /// The last model run's proposals (`predictions.arrow`), when the session has them.
    pub(crate) proposals: Option<Predictions>,
    /// The timeline's view and cursor.
    pub(crate) view: View,
    /// Selected interval id.
    pub(crate) selected: Option<u64>,
    /// Last message for the status line.
    pub(crate) message: String,
    /// Set by `quit`.
    pub(crate) quit: bool,
    /// Boundary nudge step.
    pub(crate) step: Step,
    /// The session's audio (on the session clock), when it has one.
    pub(crate) audio: Option<PathBuf>,
    /// The channel group the signal rows show.
    pub(crate) group: ChannelGroup,
    /// Positions hidden from the signal rows.
    pub(crate) hidden: BTreeSet<String>,
    /// A pending `mark` start.
    pub(crate) mark: Option<Timestamp>,
    /// The key bindings of the timeline.
    pub(crate) keymap: Keymap,
}

impl State {
    /// The state of a freshly opened session: first minute in view, first interval
    /// selected, the editor's first warning on the status line.
    #[must_use]
    pub fn new(
        editor: Editor,
        signals: Signals,
        transcript: Vec<TranscriptEntry>,
        weak: Vec<WeakLabel>,
        duration: Duration,
    ) -> Self {
        Self {
            message: editor.warnings.first().cloned().unwrap_or_default(),
            selected: editor.intervals().first().map(|i| i.id),
            editor,
            signals,
            transcript,
            weak,
            proposals: None,
            view: View::new(duration),
            quit: false,
            step: Step::Tenth,
            audio: None,
            group: ChannelGroup::Acc,
            hidden: BTreeSet::new(),
            mark: None,
            keymap: Keymap::default(),
        }
    }

    /// The selected interval, when there is one.
    #[must_use]
    pub fn selection(&self) -> Option<&AnnotatedInterval> {
        self.selected.and_then(|id| self.editor.get(id))
    }

    /// Selects interval `id` and puts the cursor at its start.
    pub fn jump_to(&mut self, id: u64) {
        if let Some(start) = self.editor.get(id).map(|i| i.interval.start) {
            self.selected = Some(id);
            self.view.go_to(start);
        }
    }

    /// The validation findings for the panel and the status line.
    #[must_use]
    pub fn issues(&self) -> Vec<crate::Issue> {
        crate::validate(
            self.editor.intervals(),
            self.editor.taxonomy(),
            Interval::new(Timestamp::ZERO, self.view.session_end()),
        )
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
}
