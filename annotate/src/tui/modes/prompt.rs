//! The one-line prompt: regex search, go-to-time, and mapping commands (with the
//! taxonomy's mapping table shown while one is typed).

use super::Preview;
use crate::editor::{EditError, Result};
use crate::tui::app::Mode;
use crate::tui::component::Component;
use crate::tui::draw::{panel, truncate};
use crate::tui::state::State;
use narrated_dataset::{Timestamp, TranscriptKind};
use ratatui::Frame;
use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;
use ratatui::text::Line;
use ratatui::widgets::{Clear, Paragraph};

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

/// A prompt and what was typed into it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Prompt {
    /// What the line is for.
    pub kind: PromptKind,
    /// What was typed.
    pub buffer: String,
}

impl Prompt {
    /// An empty prompt of `kind`.
    #[must_use]
    pub fn new(kind: PromptKind) -> Self {
        Self {
            kind,
            buffer: String::new(),
        }
    }

    /// Enter: runs the line. A mapping command opens its preview; the others go back
    /// to the timeline (a bad line says why on the status line).
    fn submit(&self, st: &mut State) -> Mode {
        let line = &self.buffer;
        match self.kind {
            PromptKind::Search => search(st, line),
            PromptKind::GoTo => match parse_time(line) {
                Some(t) => st.view.go_to(Timestamp::from_secs_f64(t)),
                None => st.message = format!("`{line}` is not a time (seconds or m:ss)"),
            },
            PromptKind::Mapping => {
                let preview = crate::editor::script::parse_mapping(line)
                    .and_then(|e| {
                        e.ok_or_else(|| {
                            EditError::Invalid(format!(
                                "`{line}`: expected map, unmap, addclass, renameclass or describe"
                            ))
                        })
                    })
                    .and_then(|e| st.editor.preview_mapping(&e));
                match preview {
                    Ok(p) => return Mode::Preview(Box::new(Preview(p))),
                    Err(e) => st.message = e.to_string(),
                }
            }
        }
        Mode::Normal
    }
}

impl Component for Prompt {
    fn key(&mut self, key: KeyEvent, st: &mut State) -> Result<Option<Mode>> {
        match key.code {
            KeyCode::Esc => return Ok(Some(Mode::Normal)),
            KeyCode::Enter => return Ok(Some(self.submit(st))),
            KeyCode::Backspace => {
                self.buffer.pop();
            }
            KeyCode::Char(c) => self.buffer.push(c),
            _ => {}
        }
        Ok(None)
    }

    fn draw(&self, frame: &mut Frame, area: Rect, st: &State) {
        let r = Rect::new(area.x, area.bottom().saturating_sub(2), area.width, 1);
        let what = match self.kind {
            PromptKind::Search => "search /",
            PromptKind::GoTo => "go to (s or m:ss) ",
            PromptKind::Mapping => {
                "mapping (map CLASS VERB | unmap VERB | addclass | renameclass | describe) "
            }
        };
        if self.kind == PromptKind::Mapping {
            draw_mapping_table(frame, st, &self.buffer, area);
        }
        frame.render_widget(Clear, r);
        frame.render_widget(Paragraph::new(format!("{what}{}_", self.buffer)), r);
    }

    fn name(&self) -> &'static str {
        "PROMPT"
    }
}

/// Jumps to the first interval narration or transcript segment after the cursor
/// matching `pattern` (case-insensitive, wrapping around).
fn search(st: &mut State, pattern: &str) {
    let re = match regex::RegexBuilder::new(pattern)
        .case_insensitive(true)
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            st.message = format!("bad regex: {e}");
            return;
        }
    };
    let mut hits: Vec<(Timestamp, Option<u64>)> = st
        .editor
        .intervals()
        .iter()
        .filter(|i| i.narrations.iter().any(|n| re.is_match(&n.text)))
        .map(|i| (i.interval.start, Some(i.id)))
        .chain(
            st.transcript
                .iter()
                .filter(|r| r.kind == TranscriptKind::Segment && re.is_match(&r.text))
                .map(|r| (r.interval.start, None)),
        )
        .collect();
    hits.sort();
    let now = st.view.cursor;
    let Some(&(t, id)) = hits.iter().find(|(t, _)| *t > now).or(hits.first()) else {
        st.message = format!("no match for /{pattern}/");
        return;
    };
    st.view.go_to(t);
    if id.is_some() {
        st.selected = id;
    }
    st.message = format!("/{pattern}/: {} matches", hits.len());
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

/// The mapping being edited: synonyms (verb → class) and classes whose verb, key or
/// description contains a word typed so far (all of them before anything is typed).
fn draw_mapping_table(frame: &mut Frame, st: &State, typed: &str, area: Rect) {
    let taxonomy = st.editor.taxonomy();
    let words: Vec<String> = typed
        .split_whitespace()
        .skip(1)
        .map(str::to_lowercase)
        .collect();
    let hit = |text: &str| words.is_empty() || words.iter().any(|w| text.contains(w.as_str()));
    let rows = area.height.saturating_sub(6) as usize;
    let mut lines: Vec<Line<'static>> = taxonomy
        .synonyms()
        .iter()
        .filter(|(verb, class)| hit(verb) || hit(class))
        .map(|(verb, class)| Line::from(format!("{verb:>14} → {class}")))
        .take(rows / 2)
        .collect();
    lines.extend(
        taxonomy
            .classes()
            .iter()
            .filter(|c| hit(&c.key) || hit(&c.description))
            .take(rows - lines.len().min(rows))
            .map(|c| Line::from(format!("{:>14} : {}", c.key, truncate(&c.description, 40)))),
    );
    let title = format!(
        " taxonomy {} — {} classes, {} synonyms ",
        taxonomy.version(),
        taxonomy.len(),
        taxonomy.synonyms().len()
    );
    panel(frame, area, 64, title, lines);
}

#[cfg(test)]
mod tests {
    #[test]
    fn times_in_seconds_or_minutes() {
        assert_eq!(super::parse_time(" 12.5 "), Some(12.5));
        assert_eq!(super::parse_time("1:02.5"), Some(62.5));
        assert_eq!(super::parse_time("inf"), None);
        assert_eq!(super::parse_time("1:x"), None);
    }
}
