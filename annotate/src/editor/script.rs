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
//! reorder ID FROM TO        move narration FROM to position TO (0 = primary)
//! class ID KEY              set the class by hand; `class ID -` returns to the mapping
//! flag ID | unflag ID | reviewed ID
//! note ID TEXT…             (`note ID -` clears it)
//! split ID AT
//! merge ID                  with the next interval
//! undo | redo
//! save                      snapshot + journal compaction
//! map CLASS VERB…           the synonym table: VERB (one or two words) → CLASS
//! unmap VERB…
//! addclass KEY DESCRIPTION…
//! renameclass FROM TO
//! describe KEY DESCRIPTION…
//! ```
//! A mapping command changes the session taxonomy (version bumped) and re-maps every
//! interval not classed by hand, as one undoable step; its acknowledgement counts the
//! intervals that changed (`ok SEQ changed=N`).
//! Blank lines and lines starting with `#` are ignored.

use super::{EditError, Editor, Result};
use narrated_dataset::{ReviewState, TaxonomyEdit, Timestamp};

/// The mapping edit a line asks for, `None` when it is not a mapping command.
pub fn parse_mapping(line: &str) -> Result<Option<TaxonomyEdit>> {
    let mut words = line.split_whitespace();
    let cmd = words.next().unwrap_or("");
    let rest: Vec<&str> = words.collect();
    let need = |n: usize, what: &str| {
        if rest.len() < n {
            Err(EditError::Invalid(format!("{cmd}: expected {what}")))
        } else {
            Ok(())
        }
    };
    Ok(Some(match cmd {
        "map" => {
            need(2, "CLASS VERB")?;
            TaxonomyEdit::SetSynonym {
                class: rest[0].into(),
                word: rest[1..].join(" "),
            }
        }
        "unmap" => {
            need(1, "VERB")?;
            TaxonomyEdit::RemoveSynonym {
                word: rest.join(" "),
            }
        }
        "addclass" => {
            need(2, "KEY DESCRIPTION")?;
            TaxonomyEdit::AddClass {
                key: rest[0].into(),
                description: rest[1..].join(" "),
            }
        }
        "renameclass" => {
            need(2, "FROM TO")?;
            TaxonomyEdit::RenameClass {
                from: rest[0].into(),
                to: rest[1].into(),
            }
        }
        "describe" => {
            need(2, "KEY DESCRIPTION")?;
            TaxonomyEdit::Describe {
                key: rest[0].into(),
                description: rest[1..].join(" "),
            }
        }
        _ => return Ok(None),
    }))
}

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
    if let Some(edit) = parse_mapping(line)? {
        let preview = editor.preview_mapping(&edit)?;
        let changed = preview.changes.len();
        let seq = editor.apply_mapping(preview)?;
        return Ok(Some(format!("ok {seq} changed={changed}")));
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
        "reorder" => {
            let i = id(words.next())?;
            let from = num::<usize>(words.next(), "from")?;
            editor.reorder_narration(i, from, num(words.next(), "to")?)?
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
