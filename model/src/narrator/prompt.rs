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
//! user turn). Times are seconds on the session's token clock, one decimal, as the
//! paper's header states the interval; positions are body-position codes in body
//! order.

use crate::Result;
use crate::lm::bpe::BpeTokenizer;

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

/// `ChatML` (`SmolLM2`'s template) around the sensor prompt and `header`.
pub fn chat(tokenizer: &BpeTokenizer, header: &str) -> Result<Prompt> {
    Ok(Prompt {
        before: tokenizer.encode("<|im_start|>user\n")?,
        after: tokenizer.encode(&format!(" {header}<|im_end|>\n<|im_start|>assistant\n"))?,
    })
}

/// A caption's training target: its ids and the end of the turn.
pub fn target(tokenizer: &BpeTokenizer, caption: &str) -> Result<Vec<u32>> {
    let mut ids = tokenizer.encode(caption)?;
    ids.extend(tokenizer.eos);
    Ok(ids)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_header_states_the_interval_and_the_positions() {
        assert_eq!(
            super::header(12.44, 17.96, &["pelvis", "wrist_r"]),
            "Describe the activity between 12.4 and 18.0 seconds using IMU evidence from \
             pelvis, wrist_r."
        );
    }
}
