//! Rendering: signals, time ruler, tiers, the selected interval's details, the status line,
//! and the overlays (help, class picker). Pure functions of the [`App`] state, so the
//! screen can be snapshot-tested on ratatui's `TestBackend`.

use super::app::{App, Mode};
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

/// Draws the whole screen.
pub fn draw(frame: &mut Frame, app: &mut App) {
    let area = frame.area();
    let shown = app
        .signals
        .tracks
        .iter()
        .filter(|t| t.group == app.group && !app.hidden.contains(&t.label))
        .count();
    let tracks = shown.min(15) as u16;
    let [signals, ruler, tiers, detail, status] = Layout::vertical([
        Constraint::Length(tracks),
        Constraint::Length(1),
        Constraint::Length(2 + app.weak_tiers().len() as u16),
        Constraint::Min(4),
        Constraint::Length(1),
    ])
    .areas(area);
    app.columns = area.width.saturating_sub(LABEL as u16).max(1);
    let cols = usize::from(app.columns);
    let g = Geometry {
        cols,
        start: app.view_start,
        span: app.view_span,
        cursor_col: ((app.cursor - app.view_start) / app.view_span * cols as f64).floor() as i64,
    };
    draw_signals(frame, app, g, signals, usize::from(tracks));
    draw_ruler(frame, g, ruler);
    draw_tiers(frame, app, g, tiers);
    draw_detail(frame, app, detail);
    draw_status(frame, app, status);
    draw_overlay(frame, app, area);
}

/// One row of min/max blocks per position.
fn draw_signals(frame: &mut Frame, app: &App, g: Geometry, area: Rect, tracks: usize) {
    let rate = app.signals.rate;
    let lines: Vec<Line> = app
        .signals
        .tracks
        .iter()
        .filter(|t| t.group == app.group && !app.hidden.contains(&t.label))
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
                    .min(app.signals.len);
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

/// Expert intervals, transcript words, every weak-label tier.
fn draw_tiers(frame: &mut Frame, app: &App, g: Geometry, area: Rect) {
    let covering = |c: usize| {
        let t =
            narrated_dataset::Timestamp::from_secs_f64(g.time(c) + g.span / g.cols as f64 / 2.0);
        app.editor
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
        let style = if Some(iv.id) == app.selected {
            Style::default().add_modifier(Modifier::BOLD | Modifier::UNDERLINED)
        } else {
            Style::default()
        };
        expert.push(Span::styled(body, style));
    }
    let word_at = |c: usize| {
        let (a, b) = (g.time(c), g.time(c + 1));
        app.transcript.iter().any(|w| {
            w.kind == TranscriptKind::Word
                && w.interval.start.as_secs_f64() < b
                && w.interval.end.as_secs_f64() > a
        })
    };
    let transcript: String = (0..g.cols)
        .map(|c| if word_at(c) { '~' } else { ' ' })
        .collect();
    let mut lines = vec![
        Line::from(expert),
        Line::from(format!("{:<LABEL$}{transcript}", "speech")),
    ];
    // One row per weak-label source: the first letter of the label in force.
    for tier in app.weak_tiers() {
        let row: String = (0..g.cols)
            .map(|c| {
                let t = g.time(c);
                app.weak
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
fn draw_status(frame: &mut Frame, app: &App, area: Rect) {
    let (undo, redo) = app.editor.can_undo();
    let saved = match app.editor.unsaved() {
        0 => "snapshot current".to_owned(),
        n => format!("{n} journaled"),
    };
    let mode = match app.mode {
        Mode::Normal => "NORMAL",
        Mode::Text { .. } => "TEXT",
        Mode::Class { .. } => "CLASS",
        Mode::Help => "HELP",
        Mode::Prompt { .. } => "PROMPT",
        Mode::Preview(_) => "PREVIEW",
        Mode::Positions { .. } => "POSITIONS",
        Mode::Validation { .. } => "CHECK",
    };
    let issues = app.issues().len();
    let text = format!(
        " {:.2}s | view {:.1}–{:.1}s | step {} | {mode} | {} | {saved}{}{} | {issues} to check | {} ",
        app.cursor,
        app.view_start,
        app.view_start + app.view_span,
        app.step.name(),
        app.editor.author(),
        if undo { " | u" } else { "" },
        if redo { " ^R" } else { "" },
        app.message
    );
    frame.render_widget(
        Paragraph::new(text).style(Style::default().add_modifier(Modifier::REVERSED)),
        area,
    );
}

/// The help overlay and the class picker.
fn draw_overlay(frame: &mut Frame, app: &App, area: Rect) {
    match &app.mode {
        Mode::Help => {
            // Two columns, so every binding fits a 24-line terminal.
            let help = app.keymap.help_lines();
            let half = help.len().div_ceil(2);
            let lines: Vec<Line> = (0..half)
                .map(|i| {
                    let right = help.get(i + half).map_or("", String::as_str);
                    Line::from(format!("{:<34}{right}", help[i]))
                })
                .collect();
            panel(frame, area, 72, " keys (any key closes) ", lines);
        }
        Mode::Class { filter, row } => {
            let lines = highlighted(
                app.class_choices(filter)
                    .iter()
                    .map(|(k, d)| format!("{k:<10} {}", truncate(d, 40))),
                *row,
            );
            panel(frame, area, 56, format!(" class: {filter}_ "), lines);
        }
        Mode::Prompt { kind, buffer } => draw_prompt(frame, app, *kind, buffer, area),
        Mode::Validation { row } => {
            let issues = app.issues();
            let mut lines = highlighted(
                issues.iter().map(|x| {
                    format!(
                        "#{:<4} {:?}: {}",
                        x.interval_id,
                        x.severity,
                        truncate(&x.message, 60)
                    )
                }),
                *row,
            );
            if lines.is_empty() {
                lines.push(Line::from("no findings"));
            }
            panel(
                frame,
                area,
                80,
                format!(" validation: {} findings (Enter jumps) ", issues.len()),
                lines,
            );
        }
        Mode::Preview(p) => {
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
            panel(
                frame,
                area,
                64,
                format!(
                    " taxonomy {} → {}: {} intervals change class ",
                    app.editor.taxonomy().version(),
                    p.taxonomy.version(),
                    p.changes.len()
                ),
                lines,
            );
        }
        Mode::Positions { row } => {
            let labels = app.position_labels();
            let lines = highlighted(
                labels
                    .iter()
                    .map(|l| format!("[{}] {l}", if app.hidden.contains(l) { ' ' } else { 'x' })),
                *row,
            );
            panel(frame, area, 30, " positions (space) ", lines);
        }
        Mode::Normal | Mode::Text { .. } => {}
    }
}

fn draw_detail(frame: &mut Frame, app: &App, area: Rect) {
    let mut lines = Vec::new();
    match app.selected.and_then(|id| app.editor.get(id)) {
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
    if let Mode::Text {
        index,
        buffer,
        cursor,
    } = &app.mode
    {
        let (before, after): (String, String) = (
            buffer.chars().take(*cursor).collect(),
            buffer.chars().skip(*cursor).collect(),
        );
        lines.push(Line::from(vec![
            Span::raw(format!("narration {}> {before}", index + 1)),
            Span::styled("▏", Style::default().add_modifier(Modifier::SLOW_BLINK)),
            Span::raw(after),
        ]));
    }
    frame.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::TOP).title(" interval ")),
        area,
    );
}

/// The prompt line (search, go-to, mapping), with the mapping table above a mapping
/// command.
fn draw_prompt(
    frame: &mut Frame,
    app: &App,
    kind: super::app::PromptKind,
    buffer: &str,
    area: Rect,
) {
    let r = Rect::new(area.x, area.bottom().saturating_sub(2), area.width, 1);
    let what = match kind {
        super::app::PromptKind::Search => "search /",
        super::app::PromptKind::GoTo => "go to (s or m:ss) ",
        super::app::PromptKind::Mapping => {
            "mapping (map CLASS VERB | unmap VERB | addclass | renameclass | describe) "
        }
    };
    if kind == super::app::PromptKind::Mapping {
        draw_mapping_table(frame, app, buffer, area);
    }
    frame.render_widget(Clear, r);
    frame.render_widget(Paragraph::new(format!("{what}{buffer}_")), r);
}

/// The mapping being edited: synonyms (verb → class) and classes whose verb, key or
/// description contains a word typed so far (all of them before anything is typed).
fn draw_mapping_table(frame: &mut Frame, app: &App, typed: &str, area: Rect) {
    let taxonomy = app.editor.taxonomy();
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

/// A bordered, titled box of `lines`, `width` wide, centred over whatever is below.
fn panel(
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
fn highlighted(rows: impl Iterator<Item = String>, row: usize) -> Vec<Line<'static>> {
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

fn truncate(s: &str, n: usize) -> String {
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
