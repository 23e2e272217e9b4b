//! A model's proposals (the session's `predictions.arrow`, written by `narrated segment
//! --store` or `narrated narrate`) as a read-only tier beside the expert's intervals.
//!
//! The table is generated and replaced whole by the next model run, so proposals are
//! never edited in place: `A` copies the one under the cursor into a new interval (its
//! span, its caption as a narration from the model, its class), which the annotator then
//! corrects like any other. This is the review workflow of model-assisted labelling
//! tools (Label Studio's pre-annotations, CVAT's auto-annotation): the model drafts, the
//! expert decides, and the draft stays marked as the model's until an expert rewrites
//! or reviews it (see the validation's `model_to_review`).

use super::state::State;
use crate::editor::Result;
use narrated_dataset::{Narration, NarrationSource, Prediction, Predictions, Timestamp};

/// The proposal shown at `t`: of those covering it, the most confident (proposals of a
/// dense captioner may overlap; the row shows one at a time).
#[must_use]
pub fn at(predictions: &Predictions, t: Timestamp) -> Option<&Prediction> {
    predictions
        .rows
        .iter()
        .filter(|p| p.interval.contains(t))
        .max_by(|a, b| a.score.total_cmp(&b.score))
}

/// The label a proposal shows on its tier: its class, else the caption's first word,
/// else `?` (a segmenter-only table has neither).
fn label(p: &Prediction) -> String {
    p.class_key
        .clone()
        .or_else(|| {
            p.caption
                .as_deref()
                .and_then(|c| c.split_whitespace().next())
                .map(str::to_owned)
        })
        .unwrap_or_else(|| "?".into())
}

/// The tier row's body, `cols` columns: each proposal as `[label===`, blank where none
/// covers the column's middle (`time(c)` is column `c`'s middle).
#[must_use]
pub fn row(predictions: &Predictions, cols: usize, time: impl Fn(usize) -> Timestamp) -> String {
    let mut out = String::with_capacity(cols);
    let mut c = 0;
    while c < cols {
        let Some(p) = at(predictions, time(c)) else {
            out.push(' ');
            c += 1;
            continue;
        };
        let start = c;
        while c < cols && at(predictions, time(c)).is_some_and(|q| std::ptr::eq(p, q)) {
            c += 1;
        }
        out.extend(
            format!("[{}", label(p))
                .chars()
                .chain(std::iter::repeat('='))
                .take(c - start),
        );
    }
    out
}

/// The detail line of the proposal under the cursor.
#[must_use]
pub fn detail(p: &Prediction) -> String {
    format!(
        "model {:.2}–{:.2} s  score {:.2}  class {}  “{}”  (A takes it)",
        p.interval.start.as_secs_f64(),
        p.interval.end.as_secs_f64(),
        p.score,
        p.class_key.as_deref().unwrap_or("–"),
        p.caption.as_deref().unwrap_or("no caption")
    )
}

/// A new interval from the proposal under the cursor: its span, its caption as the
/// first narration (source `model`, the run as author, the score as confidence) and its
/// class when the taxonomy has it (else the class follows the caption, as for typed
/// text).
pub fn take(st: &mut State) -> Result<()> {
    let t = st.view.cursor;
    let Some(p) = st.proposals.as_ref().and_then(|ps| at(ps, t)).cloned() else {
        st.message = "no model proposal under the cursor".into();
        return Ok(());
    };
    let model = st.proposals.as_ref().map(|ps| ps.model.clone());
    let narration = p.caption.as_ref().map(|text| Narration {
        text: text.clone(),
        source: NarrationSource::Model,
        author: model,
        confidence: Some(p.score as f32),
    });
    let id = st.editor.create_draft(
        p.interval.start,
        p.interval.end,
        narration,
        p.class_key.clone(),
    )?;
    st.selected = Some(id);
    st.message = format!("interval {id} from the model's proposal");
    Ok(())
}
