//! Rendering of the base screen (signals, time ruler, tiers, the selected interval's
//! details, the status line) and the panel helpers the modes draw their overlays with.
//! Pure functions of the [`App`] state, so the screen can be snapshot-tested on
//! ratatui's `TestBackend`.

use super::app::App;
use super::proposals;
use super::state::State;
use narrated_dataset::{ReviewState, TranscriptKind};
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Modifier, Style, Stylize as _};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Clear, Paragraph};

const LABEL: usize = 9;
const BLOCKS: [char; 8] = ['▁', '▂', '▃', '▄', '▅', '▆', '▇', '█'];
/// Acceleration magnitude mapped to the block height, m/s² (gravity is the middle).
const FULL_SCALE: f32 = 20.0;

/// Column geometry of the timeline at this draw.
#[derive(Clone, Copy)]
struct Geometry {
    cols: usize,
    start: f64,
    span: f64,
    cursor_col: i64,
}

impl Geometry {
    fn time(self, c: usize) -> f64 {
        self.start + self.span * c as f64 / self.cols as f64
    }

    fn mark(self, c: usize, s: Span<'static>) -> Span<'static> {
        if c as i64 == self.cursor_col {
            s.reversed()
        } else {
            s
        }
    }
}

/// Draws the whole screen: the base, then the active mode's overlay.
pub fn draw(frame: &mut Frame, app: &mut App) {
    let area = frame.area();
    let st = &mut app.state;
    let shown = st
        .signals
        .tracks
        .iter()
        .filter(|t| t.group == st.group && !st.hidden.contains(&t.label))
        .count();
    let tracks = shown.min(15) as u16;
    let [signals, ruler, tiers, detail, status] = Layout::vertical([
        Constraint::Length(tracks),
        Constraint::Length(1),
        Constraint::Length(2 + st.weak_tiers().len() as u16 + u16::from(st.proposals.is_some())),
        Constraint::Min(4),
        Constraint::Length(1),
    ])
    .areas(area);
    st.view.columns = area.width.saturating_sub(LABEL as u16).max(1);
    let cols = usize::from(st.view.columns);
    let (start, span) = (st.view.start.as_secs_f64(), st.view.span.as_secs_f64());
    let g = Geometry {
        cols,
        start,
        span,
        cursor_col: ((st.view.cursor.as_secs_f64() - start) / span * cols as f64).floor() as i64,
    };
    let st = &app.state;
    let mode = app.mode.component();
    draw_signals(frame, st, g, signals, usize::from(tracks));
    draw_ruler(frame, g, ruler);
    draw_tiers(frame, st, g, tiers);
    draw_detail(frame, st, mode.detail(), detail);
    draw_status(frame, st, mode.name(), status);
    mode.draw(frame, area, st);
}

/// One row of min/max blocks per position.
fn draw_signals(frame: &mut Frame, st: &State, g: Geometry, area: Rect, tracks: usize) {
    let rate = st.signals.rate;
    let lines: Vec<Line> = st
        .signals
        .tracks
        .iter()
        .filter(|t| t.group == st.group && !st.hidden.contains(&t.label))
        .take(tracks)
        .map(|t| {
            let mut spans = vec![Span::raw(format!(
                "{:<LABEL$}",
                truncate(&t.label, LABEL - 1)
            ))];
            for c in 0..g.cols {
                let a = (g.time(c) * rate).max(0.0) as usize;
                let b = ((g.time(c + 1) * rate) as usize)
                    .max(a + 1)
                    .min(st.signals.len);
                let ch = match t.range(a, b) {
                    Some((_, hi)) => BLOCKS[((hi / FULL_SCALE).clamp(0.0, 0.999) * 8.0) as usize],
                    None => '·',
                };
                spans.push(g.mark(c, Span::raw(ch.to_string())));
            }
            Line::from(spans)
        })
        .collect();
    frame.render_widget(Paragraph::new(lines), area);
}

/// A tick every tenth of the view.
fn draw_ruler(frame: &mut Frame, g: Geometry, area: Rect) {
    let mut text = vec![' '; LABEL + g.cols];
    for k in 0..10 {
        let c = g.cols * k / 10;
        for (i, ch) in format!("|{:.1}s", g.time(c)).chars().enumerate() {
            if let Some(slot) = text.get_mut(LABEL + c + i) {
                *slot = ch;
            }
        }
    }
    frame.render_widget(Paragraph::new(text.into_iter().collect::<String>()), area);
}

/// Expert intervals, the model's proposals, transcript words, every weak-label tier.
fn draw_tiers(frame: &mut Frame, st: &State, g: Geometry, area: Rect) {
    let covering = |c: usize| {
        let t =
            narrated_dataset::Timestamp::from_secs_f64(g.time(c) + g.span / g.cols as f64 / 2.0);
        st.editor
            .intervals()
            .iter()
            .find(|i| i.interval.contains(t))
    };
    let mut expert = vec![Span::raw(format!("{:<LABEL$}", "expert"))];
    let mut c = 0;
    while c < g.cols {
        let Some(iv) = covering(c) else {
            expert.push(g.mark(c, Span::raw(" ")));
            c += 1;
            continue;
        };
        let start = c;
        while c < g.cols && covering(c).map(|x| x.id) == Some(iv.id) {
            c += 1;
        }
        let label = iv.class_key.clone().unwrap_or_else(|| "?".into());
        let body: String = format!("[{label}")
            .chars()
            .chain(std::iter::repeat('='))
            .take(c - start)
            .collect();
        let style = if Some(iv.id) == st.selected {
            Style::default().add_modifier(Modifier::BOLD | Modifier::UNDERLINED)
        } else {
            Style::default()
        };
        expert.push(Span::styled(body, style));
    }
    let word_at = |c: usize| {
        let (a, b) = (g.time(c), g.time(c + 1));
        st.transcript.iter().any(|w| {
            w.kind == TranscriptKind::Word
                && w.interval.start.as_secs_f64() < b
                && w.interval.end.as_secs_f64() > a
        })
    };
    let transcript: String = (0..g.cols)
        .map(|c| if word_at(c) { '~' } else { ' ' })
        .collect();
    let mut lines = vec![Line::from(expert)];
    if let Some(ps) = &st.proposals {
        let middle = |c: usize| {
            narrated_dataset::Timestamp::from_secs_f64(g.time(c) + g.span / g.cols as f64 / 2.0)
        };
        let row = proposals::row(ps, g.cols, middle);
        lines.push(Line::from(format!("{:<LABEL$}{row}", "model")));
    }
    lines.push(Line::from(format!("{:<LABEL$}{transcript}", "speech")));
    // One row per weak-label source: the first letter of the label in force.
    for tier in st.weak_tiers() {
        let row: String = (0..g.cols)
            .map(|c| {
                let t = g.time(c);
                st.weak
                    .iter()
                    .filter(|w| w.source == tier)
                    .find(|w| {
                        w.interval.start.as_secs_f64() <= t && w.interval.end.as_secs_f64() > t
                    })
                    .and_then(|w| w.label.chars().next())
                    .unwrap_or(' ')
            })
            .collect();
        let name = tier.rsplit('.').next().unwrap_or(&tier).to_owned();
        lines.push(Line::from(format!(
            "{:<LABEL$}{row}",
            truncate(&name, LABEL - 1)
        )));
    }
    frame.render_widget(Paragraph::new(lines), area);
}

/// Time, zoom, mode, annotator, journal state, undo/redo, the last message.
fn draw_status(frame: &mut Frame, st: &State, mode: &str, area: Rect) {
    let (undo, redo) = st.editor.can_undo();
    let saved = match st.editor.unsaved() {
        0 => "snapshot current".to_owned(),
        n => format!("{n} journaled"),
    };
    let issues = st.issues().len();
    let text = format!(
        " {:.2}s | view {:.1}–{:.1}s | step {} | {mode} | {} | {saved}{}{} | {issues} to check | {} ",
        st.view.cursor.as_secs_f64(),
        st.view.start.as_secs_f64(),
        st.view.end().as_secs_f64(),
        st.step.name(),
        st.editor.author(),
        if undo { " | u" } else { "" },
        if redo { " ^R" } else { "" },
        st.message
    );
    frame.render_widget(
        Paragraph::new(text).style(Style::default().add_modifier(Modifier::REVERSED)),
        area,
    );
}

fn draw_detail(frame: &mut Frame, st: &State, typing: Option<Line<'static>>, area: Rect) {
    let mut lines = Vec::new();
    match st.selected.and_then(|id| st.editor.get(id)) {
        Some(iv) => {
            let (a, b) = (
                iv.interval.start.as_secs_f64(),
                iv.interval.end.as_secs_f64(),
            );
            lines.push(Line::from(format!(
                "#{}  {a:.2}–{b:.2} s ({:.2} s)  class {}{}  root {}  {}",
                iv.id,
                b - a,
                iv.class_key.as_deref().unwrap_or("–"),
                if iv.class_override { " (by hand)" } else { "" },
                iv.root.as_deref().unwrap_or("–"),
                match iv.review {
                    ReviewState::None => "",
                    ReviewState::Flagged => "FLAGGED",
                    ReviewState::Reviewed => "reviewed",
                }
            )));
            for (k, n) in iv.narrations.iter().enumerate() {
                lines.push(Line::from(format!(
                    "{}. {}  ({})",
                    k + 1,
                    n.text,
                    n.author.as_deref().unwrap_or("?")
                )));
            }
            if let Some(note) = &iv.note {
                lines.push(Line::from(format!("note: {note}")));
            }
        }
        None => lines.push(Line::from(
            "no interval selected — n creates one at the cursor, Tab selects",
        )),
    }
    lines.extend(typing);
    if let Some(p) = st
        .proposals
        .as_ref()
        .and_then(|ps| proposals::at(ps, st.view.cursor))
    {
        lines.push(Line::from(proposals::detail(p)));
    }
    frame.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::TOP).title(" interval ")),
        area,
    );
}

/// A bordered, titled box of `lines`, `width` wide, centred over whatever is below.
pub(crate) fn panel(
    frame: &mut Frame,
    area: Rect,
    width: u16,
    title: impl Into<Line<'static>>,
    lines: Vec<Line<'static>>,
) {
    let h = (lines.len() as u16 + 2).clamp(3, area.height);
    let r = centered(area, width, h);
    frame.render_widget(Clear, r);
    frame.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(title)),
        r,
    );
}

/// List rows with row `row` highlighted.
pub(crate) fn highlighted(rows: impl Iterator<Item = String>, row: usize) -> Vec<Line<'static>> {
    rows.enumerate()
        .map(|(i, text)| {
            if i == row {
                Line::from(Span::styled(
                    text,
                    Style::default().add_modifier(Modifier::REVERSED),
                ))
            } else {
                Line::from(text)
            }
        })
        .collect()
}

pub(crate) fn truncate(s: &str, n: usize) -> String {
    s.chars().take(n).collect()
}

fn centered(area: Rect, w: u16, h: u16) -> Rect {
    let w = w.min(area.width);
    let h = h.min(area.height);
    Rect::new(
        area.x + (area.width - w) / 2,
        area.y + (area.height - h) / 2,
        w,
        h,
    )
}
