//! The text around the semantic tokens: the paper's header and the chat template of the
//! language model in use.
//!
//! One event's input to the frozen LM is
//!
//! ```text
//! <|im_start|>user\n  Z'_k  Describe the activity between 12.4 and 17.9 seconds using IMU
//! evidence from pelvis, wrist_r.<|im_end|>\n<|im_start|>assistant\n  caption <|im_end|>
//! ```
//!
//! (`SmolLM2`'s `ChatML`, no system turn: the sensor prompt and header are the whole
//! user turn; with Gemma, its `<bos><start_of_turn>user\n … <end_of_turn>\n<start_of_turn>model\n`,
//! [`ChatTemplate`]). Times are seconds on the session's token clock, one decimal, as the
//! paper's header states the interval; positions are body-position codes in body
//! order.
//!
//! That is [`PromptLayout::Paper`]. [`PromptLayout::PositionsFirst`] says the same words
//! with the positions before the semantic tokens,
//!
//! ```text
//! <|im_start|>user\nUsing IMU evidence from pelvis, wrist_r:  Z'_k  Describe the activity
//! between 12.4 and 17.9 seconds.<|im_end|>\n<|im_start|>assistant\n  caption <|im_end|>
//! ```
//!
//! so that the part every event of a session shares comes first: the LM runs it once
//! per batch ([`super::model`]) instead of once per event, and with 15 positions that
//! part is most of the prompt.
//!
//! With a retrieval-augmented prompt ([`super::memory`]), the captions recalled for the
//! event come in one sentence right before the request to describe, in either layout
//! ([`recalled`]).

use crate::Result;
use crate::lm::tokenizer::{ChatTemplate, Tokenizer};
use crate::narrator::memory::Recalled;
use serde::{Deserialize, Serialize};

/// Where the prompt names the positions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PromptLayout {
    /// The paper's: the semantic tokens, then the header (interval and positions).
    /// Runs written before the layout was a setting used it.
    #[default]
    Paper,
    /// The positions, the semantic tokens, then the interval.
    PositionsFirst,
}

impl std::str::FromStr for PromptLayout {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "paper" => Ok(Self::Paper),
            "positions-first" => Ok(Self::PositionsFirst),
            _ => Err(format!(
                "prompt layout `{s}`: expected paper or positions-first"
            )),
        }
    }
}

impl std::fmt::Display for PromptLayout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Paper => "paper",
            Self::PositionsFirst => "positions-first",
        })
    }
}

/// Which token ends a caption (in training targets, and where decoding stops).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CaptionEnd {
    /// The chat template's end of turn (`<|im_end|>`, `<end_of_turn>`): what an
    /// instruction-tuned LM says after an answer. Runs written before the setting used it.
    #[default]
    Turn,
    /// The end-of-sequence token (`<eos>`): what a base (pre-trained) LM says after a
    /// document. Gemma 3 270M is a base model; on its file `<end_of_turn>` after a caption
    /// costs 34 nats and `<eos>` 8.6 before any training (`docs/notes/experiments.md`).
    Eos,
}

impl std::str::FromStr for CaptionEnd {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "turn" => Ok(Self::Turn),
            "eos" => Ok(Self::Eos),
            _ => Err(format!("caption end `{s}`: expected turn or eos")),
        }
    }
}

impl std::fmt::Display for CaptionEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Turn => "turn",
            Self::Eos => "eos",
        })
    }
}

/// The id that ends a caption on `tokenizer`'s model.
pub fn end_id(tokenizer: &Tokenizer, end: CaptionEnd) -> Result<u32> {
    match end {
        CaptionEnd::Turn => Ok(tokenizer.end_of_turn),
        CaptionEnd::Eos => tokenizer.eos.ok_or_else(|| {
            crate::Error::Invalid(
                "--caption-end eos: the language model's file names no end-of-sequence token \
                 (tokenizer.ggml.eos_token_id)"
                    .into(),
            )
        }),
    }
}

/// The paper's header for an event of `[start_s, end_s]` seen by `positions`.
#[must_use]
pub fn header(start_s: f64, end_s: f64, positions: &[&str]) -> String {
    format!(
        "Describe the activity between {start_s:.1} and {end_s:.1} seconds using IMU \
         evidence from {}.",
        positions.join(", ")
    )
}

/// One event's prompt as token ids: what comes before the semantic tokens and what
/// comes between them and the caption.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Prompt {
    /// The user turn's opening.
    pub before: Vec<u32>,
    /// The header, the user turn's end and the assistant turn's opening.
    pub after: Vec<u32>,
}

/// The model's chat template around the sensor prompt and `header`.
pub fn chat(tokenizer: &Tokenizer, header: &str) -> Result<Prompt> {
    let t: ChatTemplate = tokenizer.template;
    Ok(Prompt {
        before: tokenizer.encode(t.user_open())?,
        after: tokenizer.encode(&format!(" {header}{}", t.assistant_open()))?,
    })
}

/// The prompt of an event of `[start_s, end_s]` seen by `positions`, in `layout`.
pub fn event(
    tokenizer: &Tokenizer,
    layout: PromptLayout,
    start_s: f64,
    end_s: f64,
    positions: &[&str],
) -> Result<Prompt> {
    recalled(tokenizer, layout, (start_s, end_s), positions, &[])
}

/// The sentence that gives the LM the captions recalled from the memory
/// ([`super::memory`]), SmallCap's "Similar images show …" for recordings; empty when
/// none are.
#[must_use]
pub fn recall_sentence(captions: &[String]) -> String {
    if captions.is_empty() {
        return String::new();
    }
    format!("Similar recordings show: {}. ", captions.join("; "))
}

/// The recalled entries as the prompt states them ([`Recalled::text`]): with
/// `similarity`, each followed by its similarity to the event, two decimals (`walking to
/// the door (0.82)`); without, the narrations alone.
#[must_use]
pub fn shown(recalled: Vec<Vec<Recalled>>, similarity: bool) -> Vec<Vec<String>> {
    recalled
        .into_iter()
        .map(|said| {
            said.into_iter()
                .map(|r| {
                    if similarity {
                        format!("{} ({:.2})", r.text(), r.similarity)
                    } else {
                        r.text()
                    }
                })
                .collect()
        })
        .collect()
}

/// [`event`] with the captions `recalled` for it, said right before the request to
/// describe (after the semantic tokens in either layout):
///
/// ```text
/// … Z'_k  Similar recordings show: walking to the door; standing still. Describe the
/// activity between 12.4 and 17.9 seconds using IMU evidence from pelvis, wrist_r. …
/// ```
pub fn recalled(
    tokenizer: &Tokenizer,
    layout: PromptLayout,
    (start_s, end_s): (f64, f64),
    positions: &[&str],
    recalled: &[String],
) -> Result<Prompt> {
    let said = recall_sentence(recalled);
    match layout {
        PromptLayout::Paper => chat(
            tokenizer,
            &format!("{said}{}", header(start_s, end_s, positions)),
        ),
        PromptLayout::PositionsFirst => {
            let t = tokenizer.template;
            Ok(Prompt {
                before: tokenizer.encode(&format!(
                    "{}Using IMU evidence from {}:",
                    t.user_open(),
                    positions.join(", ")
                ))?,
                after: tokenizer.encode(&format!(
                    " {said}Describe the activity between {start_s:.1} and {end_s:.1} seconds.{}",
                    t.assistant_open()
                ))?,
            })
        }
    }
}

/// A caption's training target: its ids and the caption's end (`end`, from [`end_id`]).
pub fn target(tokenizer: &Tokenizer, caption: &str, end: u32) -> Result<Vec<u32>> {
    let mut ids = tokenizer.encode(caption)?;
    ids.push(end);
    Ok(ids)
}

#[cfg(test)]
mod tests {
    use super::{Recalled, recall_sentence, shown};

    #[test]
    fn the_header_states_the_interval_and_the_positions() {
        assert_eq!(
            super::header(12.44, 17.96, &["pelvis", "wrist_r"]),
            "Describe the activity between 12.4 and 18.0 seconds using IMU evidence from \
             pelvis, wrist_r."
        );
    }

    #[test]
    fn similarities_follow_their_captions_when_asked() {
        let said = |said: &[&str], similarity| Recalled {
            said: said.iter().map(|&s| s.to_owned()).collect(),
            similarity,
        };
        let scored = vec![vec![
            said(&["walking", "strolling"], 0.8234),
            said(&["sitting"], 0.5),
        ]];
        assert_eq!(
            recall_sentence(&shown(scored.clone(), true)[0]),
            "Similar recordings show: walking / strolling (0.82); sitting (0.50). "
        );
        assert_eq!(shown(scored, false), [["walking / strolling", "sitting"]]);
    }

    #[test]
    fn recalled_captions_are_one_sentence_and_none_is_nothing() {
        assert_eq!(super::recall_sentence(&[]), "");
        assert_eq!(
            super::recall_sentence(&["walking to the door".into(), "standing still".into()]),
            "Similar recordings show: walking to the door; standing still. "
        );
    }
}
