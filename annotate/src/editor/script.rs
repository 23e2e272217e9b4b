//! The editor's headless command language: one edit per line, acknowledged once it is
//! on disk. `narrated annotate --script` reads it (batch edits, tests, other tools
//! driving the editor); the interactive UI issues the same operations.
//!
//! ```text
//! create START END          new interval (seconds on the session clock) → `ok SEQ id=ID`
//! delete ID
//! bounds ID START END
//! narrate ID INDEX TEXT…    set narration INDEX (0 = primary; = count appends)
//! unnarrate ID INDEX
//! class ID KEY              set the class by hand; `class ID -` returns to the mapping
//! flag ID | unflag ID | reviewed ID
//! note ID TEXT…             (`note ID -` clears it)
//! split ID AT
//! merge ID                  with the next interval
//! undo | redo
//! save                      snapshot + journal compaction
//! ```
//! Blank lines and lines starting with `#` are ignored.

use super::{EditError, Editor, Result};
use narrated_dataset::{ReviewState, Timestamp};

fn secs(word: Option<&str>, what: &str) -> Result<Timestamp> {
    word.and_then(|w| w.parse::<f64>().ok())
        .filter(|v| v.is_finite())
        .map(Timestamp::from_secs_f64)
        .ok_or_else(|| EditError::Invalid(format!("{what}: expected seconds")))
}

fn num<T: std::str::FromStr>(word: Option<&str>, what: &str) -> Result<T> {
    word.and_then(|w| w.parse().ok())
        .ok_or_else(|| EditError::Invalid(format!("{what}: expected a number")))
}

/// Runs one line; returns the acknowledgement (`ok SEQ`, `ok SEQ id=ID`, `ok saved`,
/// `ok nothing`) or `None` for a blank/comment line.
pub fn run_line(editor: &mut Editor, line: &str) -> Result<Option<String>> {
    let line = line.trim();
    if line.is_empty() || line.starts_with('#') {
        return Ok(None);
    }
    let (cmd, rest) = line.split_once(char::is_whitespace).unwrap_or((line, ""));
    let mut words = rest.split_whitespace();
    let id = |w: Option<&str>| num::<u64>(w, "interval id");
    let text_after = |n: usize| -> String {
        rest.split_whitespace()
            .skip(n)
            .collect::<Vec<_>>()
            .join(" ")
    };
    let seq = match cmd {
        "create" => {
            let (a, b) = (secs(words.next(), "start")?, secs(words.next(), "end")?);
            let new = editor.create(a, b)?;
            return Ok(Some(format!(
                "ok {} id={new}",
                editor.journal.next_seq() - 1
            )));
        }
        "delete" => editor.delete(id(words.next())?)?,
        "bounds" => {
            let i = id(words.next())?;
            let (a, b) = (secs(words.next(), "start")?, secs(words.next(), "end")?);
            editor.set_bounds(i, a, b)?
        }
        "narrate" => {
            let i = id(words.next())?;
            let k = num::<usize>(words.next(), "narration index")?;
            let text = text_after(2);
            if text.is_empty() {
                return Err(EditError::Invalid("narrate: no text".into()));
            }
            editor.set_narration(i, k, &text)?
        }
        "unnarrate" => {
            let i = id(words.next())?;
            editor.remove_narration(i, num(words.next(), "narration index")?)?
        }
        "class" => {
            let i = id(words.next())?;
            let key = words
                .next()
                .ok_or_else(|| EditError::Invalid("class: expected a key or -".into()))?;
            editor.set_class(i, (key != "-").then_some(key))?
        }
        "flag" => editor.set_review(id(words.next())?, ReviewState::Flagged)?,
        "unflag" => editor.set_review(id(words.next())?, ReviewState::None)?,
        "reviewed" => editor.set_review(id(words.next())?, ReviewState::Reviewed)?,
        "note" => {
            let i = id(words.next())?;
            let text = text_after(1);
            editor.set_note(
                i,
                (text != "-" && !text.is_empty()).then_some(text.as_str()),
            )?
        }
        "split" => {
            let i = id(words.next())?;
            editor.split(i, secs(words.next(), "split time")?)?
        }
        "merge" => editor.merge_next(id(words.next())?)?,
        "undo" => match editor.undo()? {
            Some(s) => s,
            None => return Ok(Some("ok nothing".into())),
        },
        "redo" => match editor.redo()? {
            Some(s) => s,
            None => return Ok(Some("ok nothing".into())),
        },
        "save" => {
            editor.save()?;
            return Ok(Some("ok saved".into()));
        }
        other => return Err(EditError::Invalid(format!("unknown command `{other}`"))),
    };
    Ok(Some(format!("ok {seq}")))
}
