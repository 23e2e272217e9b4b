//! Choosing the selected interval's class: a fuzzy filter over the taxonomy.

use crate::editor::Result;
use crate::tui::app::Mode;
use crate::tui::component::Component;
use crate::tui::draw::{highlighted, panel, truncate};
use crate::tui::state::State;
use narrated_dataset::{Taxonomy, TaxonomyClass};
use ratatui::Frame;
use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;

/// The class picker: the filter typed so far and the highlighted row.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ClassPicker {
    /// Filter over keys (fuzzy) and descriptions (substring).
    pub filter: String,
    /// Highlighted row of the filtered list.
    pub row: usize,
}

impl Component for ClassPicker {
    fn key(&mut self, key: KeyEvent, st: &mut State) -> Result<Option<Mode>> {
        let n = choices(st.editor.taxonomy(), &self.filter).len();
        match key.code {
            KeyCode::Esc => return Ok(Some(Mode::Normal)),
            KeyCode::Enter => {
                let picked = choices(st.editor.taxonomy(), &self.filter)
                    .into_iter()
                    .nth(self.row);
                if let (Some(id), Some((k, _))) = (st.selected, picked) {
                    st.editor.set_class(id, Some(&k))?;
                    st.message = format!("class {k}");
                }
                return Ok(Some(Mode::Normal));
            }
            KeyCode::Down => self.row = (self.row + 1).min(n.saturating_sub(1)),
            KeyCode::Up => self.row = self.row.saturating_sub(1),
            KeyCode::Backspace => {
                self.filter.pop();
                self.row = 0;
            }
            KeyCode::Char(c) => {
                self.filter.push(c);
                self.row = 0;
            }
            _ => {}
        }
        Ok(None)
    }

    fn draw(&self, frame: &mut Frame, area: Rect, st: &State) {
        let lines = highlighted(
            choices(st.editor.taxonomy(), &self.filter)
                .iter()
                .map(|(k, d)| format!("{k:<10} {}", truncate(d, 40))),
            self.row,
        );
        panel(frame, area, 56, format!(" class: {}_ ", self.filter), lines);
    }

    fn name(&self) -> &'static str {
        "CLASS"
    }
}

/// Classes matching `filter` as (key, description): fuzzily in the key (its characters
/// in order, tighter matches first), else as a substring of the description
/// (case-insensitive), ties in taxonomy order.
#[must_use]
pub fn choices(taxonomy: &Taxonomy, filter: &str) -> Vec<(String, String)> {
    let f: Vec<char> = filter.to_lowercase().chars().collect();
    let needle: String = f.iter().collect();
    let mut scored: Vec<(usize, &TaxonomyClass)> = taxonomy
        .classes()
        .iter()
        .filter_map(|c| {
            let in_key = subsequence_span(&c.key, &f);
            let in_desc = c
                .description
                .to_lowercase()
                .contains(&needle)
                .then_some(1000);
            in_key.or(in_desc).map(|score| (score, c))
        })
        .collect();
    scored.sort_by_key(|(score, c)| (*score, c.id));
    scored
        .into_iter()
        .map(|(_, c)| (c.key.clone(), c.description.clone()))
        .collect()
}

/// The length of the shortest window of `text` holding `pattern`'s characters in order
/// (`0` for an empty pattern), `None` when they are not all there.
fn subsequence_span(text: &str, pattern: &[char]) -> Option<usize> {
    if pattern.is_empty() {
        return Some(0);
    }
    let chars: Vec<char> = text.chars().collect();
    (0..chars.len())
        .filter(|&start| chars[start] == pattern[0])
        .filter_map(|start| {
            let mut k = 0;
            for (i, c) in chars[start..].iter().enumerate() {
                if *c == pattern[k] {
                    k += 1;
                    if k == pattern.len() {
                        return Some(i + 1);
                    }
                }
            }
            None
        })
        .min()
}
