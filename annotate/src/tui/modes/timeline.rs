//! The timeline: navigation, and the edit keys of the keymap on the selected interval.

use crate::editor::Result;
use crate::tui::app::Mode;
use crate::tui::component::Component;
use crate::tui::keymap::Action;
use crate::tui::modes::{ClassPicker, Positions, Prompt, PromptKind, TextEdit, Validation};
use crate::tui::signals::Signals;
use crate::tui::state::State;
use narrated_dataset::{
    AnnotatedInterval, Duration, Narration, NarrationSource, ReviewState, Timestamp, TranscriptKind,
};
use ratatui::crossterm::event::KeyEvent;

const NO_SELECTION: &str = "no interval selected (n creates one, Tab selects)";

/// The timeline mode: every key goes through the keymap.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Timeline;

impl Component for Timeline {
    fn key(&mut self, key: KeyEvent, st: &mut State) -> Result<Option<Mode>> {
        let Some(action) = st.keymap.action(&key) else {
            return Ok(None);
        };
        Ok(match action {
            Action::Help => Some(Mode::Help),
            Action::Search => Some(Mode::Prompt(Prompt::new(PromptKind::Search))),
            Action::GoTo => Some(Mode::Prompt(Prompt::new(PromptKind::GoTo))),
            Action::Mapping => Some(Mode::Prompt(Prompt::new(PromptKind::Mapping))),
            Action::Validation => Some(Mode::Validation(Validation::default())),
            Action::Positions => Some(Mode::Positions(Positions::default())),
            Action::EditNarration | Action::AddParaphrase | Action::PickClass => {
                open_on_selected(action, st)
            }
            _ => {
                navigate_or_edit(action, st)?;
                None
            }
        })
    }

    fn name(&self) -> &'static str {
        "NORMAL"
    }
}

/// The actions that change the view, the session or the selection without a new mode.
fn navigate_or_edit(action: Action, st: &mut State) -> Result<()> {
    match action {
        Action::CursorLeft => st.view.step_cursor(-1),
        Action::CursorRight => st.view.step_cursor(1),
        Action::PanLeft | Action::PanRight => st.view.pan(action == Action::PanRight),
        Action::ZoomIn | Action::ZoomOut => st.view.zoom(action == Action::ZoomIn),
        Action::NextInterval | Action::PrevInterval => {
            step_selection(st, action == Action::NextInterval);
        }
        Action::Create => {
            let end = (st.view.cursor + Duration::from_ms(2000)).min(st.view.session_end());
            let id = st.editor.create(st.view.cursor, end)?;
            st.selected = Some(id);
            st.message = format!("created interval {id}");
        }
        Action::Quit => st.quit = true,
        Action::Undo => {
            st.message = match st.editor.undo()? {
                Some(_) => "undone".into(),
                None => "nothing to undo".into(),
            };
        }
        Action::Redo => {
            st.message = match st.editor.redo()? {
                Some(_) => "redone".into(),
                None => "nothing to redo".into(),
            };
        }
        Action::Save => {
            st.editor.save()?;
            st.message = "snapshot written".into();
        }
        Action::CycleStep => {
            st.step = st.step.next();
            st.message = format!("nudge step {}", st.step.name());
        }
        Action::FromTranscript => draft_from_transcript(st)?,
        Action::FromWeakLabel => draft_from_weak_label(st)?,
        Action::FromProposal => crate::tui::proposals::take(st)?,
        Action::NextToReview => next_to_review(st),
        Action::Mark => mark(st)?,
        Action::CycleGroup => {
            let groups = Signals::GROUPS;
            let k = groups.iter().position(|g| *g == st.group).unwrap_or(0);
            st.group = groups[(k + 1) % groups.len()];
            st.message = format!("signals: {} magnitude", st.group.code());
        }
        _ => on_selected(action, st)?,
    }
    Ok(())
}

/// The mode an action on the selected interval opens: its narration, a new paraphrase
/// or the class picker.
fn open_on_selected(action: Action, st: &mut State) -> Option<Mode> {
    let Some(iv) = st.selection() else {
        st.message = NO_SELECTION.into();
        return None;
    };
    Some(match action {
        Action::EditNarration => Mode::Text(TextEdit::new(
            0,
            iv.narrations
                .first()
                .map(|n| n.text.clone())
                .unwrap_or_default(),
        )),
        Action::AddParaphrase => Mode::Text(TextEdit::new(iv.narrations.len(), String::new())),
        _ => Mode::Class(ClassPicker::default()),
    })
}

/// `mark`: the first press marks a start, the second creates the interval between.
fn mark(st: &mut State) -> Result<()> {
    let cursor = st.view.cursor;
    match st.mark.take() {
        None => {
            st.mark = Some(cursor);
            st.message = format!(
                "marked {:.2} s; k again ends the interval",
                cursor.as_secs_f64()
            );
        }
        Some(a) => {
            let (a, b) = (a.min(cursor), a.max(cursor));
            let id = st.editor.create(a, b)?;
            st.selected = Some(id);
            st.message = format!(
                "interval {id}: {:.2}–{:.2} s",
                a.as_secs_f64(),
                b.as_secs_f64()
            );
        }
    }
    Ok(())
}

/// The edits of the selected interval that stay in the timeline.
fn on_selected(action: Action, st: &mut State) -> Result<()> {
    let Some(iv) = st.selection().cloned() else {
        st.message = NO_SELECTION.into();
        return Ok(());
    };
    let t = st.view.cursor;
    let (start, end) = (iv.interval.start, iv.interval.end);
    match action {
        Action::Delete => {
            st.editor.delete(iv.id)?;
            st.selected = None;
        }
        Action::MarkStart => {
            st.editor.set_bounds(iv.id, t, end)?;
        }
        Action::MarkEnd => {
            st.editor.set_bounds(iv.id, start, t)?;
        }
        Action::Split => {
            st.editor.split(iv.id, t)?;
        }
        Action::Merge => {
            st.editor.merge_next(iv.id)?;
        }
        Action::StartEarlier | Action::StartLater | Action::EndEarlier | Action::EndLater => {
            let d = st.step.span(st.signals.rate);
            let (a, b) = match action {
                Action::StartEarlier => (start - d, end),
                Action::StartLater => (start + d, end),
                Action::EndEarlier => (start, end - d),
                _ => (start, end + d),
            };
            st.editor.set_bounds(iv.id, a, b)?;
        }
        Action::SnapToWords => {
            let (a, b) = (
                nearest_word_edge(st, start, true),
                nearest_word_edge(st, end, false),
            );
            st.editor.set_bounds(iv.id, a, b)?;
            st.message = "snapped to word boundaries".into();
        }
        Action::SnapToNeighbours => {
            let ivs = st.editor.intervals();
            let k = ivs.iter().position(|i| i.id == iv.id).unwrap_or(0);
            let a = k.checked_sub(1).map_or(start, |p| ivs[p].interval.end);
            let b = ivs.get(k + 1).map_or(end, |n| n.interval.start);
            st.editor.set_bounds(iv.id, a, b)?;
            st.message = "snapped to neighbours".into();
        }
        Action::Play => {
            st.message = crate::tui::audio::play(st.audio.as_deref(), iv.interval);
        }
        Action::Promote if iv.narrations.len() > 1 => {
            st.editor.reorder_narration(iv.id, 1, 0)?;
        }
        Action::RemoveNarration if !iv.narrations.is_empty() => {
            st.editor.remove_narration(iv.id, iv.narrations.len() - 1)?;
        }
        Action::Flag => {
            let next = if iv.review == ReviewState::Flagged {
                ReviewState::None
            } else {
                ReviewState::Flagged
            };
            st.editor.set_review(iv.id, next)?;
        }
        _ => {}
    }
    Ok(())
}

/// Tab / Shift-Tab: the next or previous interval, wrapping around.
fn step_selection(st: &mut State, forward: bool) {
    let ivs = st.editor.intervals();
    if ivs.is_empty() {
        return;
    }
    let k = st
        .selected
        .and_then(|id| ivs.iter().position(|i| i.id == id));
    let next = match (k, forward) {
        (None, _) => 0,
        (Some(k), true) => (k + 1) % ivs.len(),
        (Some(k), false) => (k + ivs.len() - 1) % ivs.len(),
    };
    let id = ivs[next].id;
    st.jump_to(id);
}

/// The nearest transcript word onset (`start`) or offset within 1 s of `t`, else `t`.
fn nearest_word_edge(st: &State, t: Timestamp, start: bool) -> Timestamp {
    let limit = Duration::from_ms(1000);
    st.transcript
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

/// A draft interval from the transcript segment under the cursor, its text the
/// participant's narration.
fn draft_from_transcript(st: &mut State) -> Result<()> {
    let t = st.view.cursor;
    let Some(seg) = st
        .transcript
        .iter()
        .find(|r| r.kind == TranscriptKind::Segment && r.interval.contains(t))
        .cloned()
    else {
        st.message = "no transcript segment under the cursor".into();
        return Ok(());
    };
    let n = Narration {
        text: seg.text.clone(),
        source: NarrationSource::Participant,
        author: None,
        confidence: Some(seg.confidence),
    };
    let id = st
        .editor
        .create_draft(seg.interval.start, seg.interval.end, Some(n), None)?;
    st.selected = Some(id);
    st.message = format!("interval {id} from the transcript");
    Ok(())
}

/// A draft interval from the weak label under the cursor, its class the label's.
fn draft_from_weak_label(st: &mut State) -> Result<()> {
    let t = st.view.cursor;
    let Some(w) = st.weak.iter().find(|w| w.interval.contains(t)).cloned() else {
        st.message = "no weak label under the cursor".into();
        return Ok(());
    };
    let id = st.editor.create_draft(
        w.interval.start,
        w.interval.end,
        None,
        w.class_key.clone().or_else(|| Some(w.label.clone())),
    )?;
    st.selected = Some(id);
    st.message = format!("interval {id} from {}", w.source);
    Ok(())
}

/// The next interval after the cursor (wrapping around) that is flagged, unnarrated,
/// unclassed or still holds an unreviewed model caption.
fn next_to_review(st: &mut State) {
    let now = st.view.cursor;
    let pending = |i: &&AnnotatedInterval| {
        i.review == ReviewState::Flagged
            || i.narrations.is_empty()
            || i.class_key.is_none()
            || (i.review != ReviewState::Reviewed
                && i.narrations
                    .iter()
                    .any(|n| n.source == NarrationSource::Model))
    };
    let ivs = st.editor.intervals();
    let found = ivs
        .iter()
        .filter(pending)
        .find(|i| i.interval.start > now)
        .or_else(|| ivs.iter().find(pending))
        .map(|i| i.id);
    match found {
        Some(id) => st.jump_to(id),
        None => st.message = "nothing left to review".into(),
    }
}
