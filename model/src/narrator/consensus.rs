//! The consensus caption of an event's nearest training events: a captioner with no
//! language model, one step past the nearest training caption.
//!
//! The nearest caption copies the single most similar training event, so one near miss
//! decides it. Devlin et al. (2015, "Exploring nearest neighbor approaches for image
//! captioning") take the `k` nearest instead and say the caption that agrees most with
//! the others: each candidate's score is its mean similarity to the other `k − 1`
//! candidates, and the best-scoring one is said. Here the similarity is the cosine of the
//! captions' sentence embeddings (all-MiniLM-L6-v2, the encoder of BERTScore and of the
//! class mapping's fallback), and repeats count — two neighbours that say the same words
//! are two votes for them. `k = 1` is the nearest caption itself, and so is `k = 2` (two
//! captions agree with each other equally, and ties go to the more similar neighbour).
//!
//! Why it is measured (`narrated eval tokens`): the trained stage 3 reads its recalled
//! captions and copies the first one in most events. If the consensus of the recalled
//! neighbours names the class more often than the first neighbour does, the information
//! to depart from the first is in the prompt the model reads; if not, departing is a
//! guess.

use crate::{Error, Result};
use narrated_eval::text::{TextEncoder, cosine};
use std::collections::HashMap;

/// Each event's consensus caption among its neighbours' captions (best first, repeats
/// kept, as [`super::memory::Memory::neighbours`] gives them); an event without
/// neighbours gets the empty caption.
///
/// # Errors
/// The encoder fails on a caption.
pub fn consensus(neighbours: &[Vec<String>], encoder: &TextEncoder) -> Result<Vec<String>> {
    let mut embedded: HashMap<&str, Vec<f32>> = HashMap::new();
    for caption in neighbours.iter().flatten() {
        if !embedded.contains_key(caption.as_str()) {
            let e = encoder
                .embed(caption)
                .map_err(|e| Error::Invalid(format!("embedding `{caption}`: {e}")))?;
            embedded.insert(caption, e);
        }
    }
    Ok(neighbours
        .iter()
        .map(|said| {
            let vectors: Vec<&[f32]> = said
                .iter()
                .map(|c| embedded[c.as_str()].as_slice())
                .collect();
            choose(&vectors).map_or_else(String::new, |i| said[i].clone())
        })
        .collect())
}

/// The index of the vector with the highest mean cosine to the others (the first of
/// equals); `None` for none.
fn choose(vectors: &[&[f32]]) -> Option<usize> {
    let agreement = |i: usize| -> f64 {
        let others = vectors.len().saturating_sub(1).max(1) as f64;
        let sum: f64 = (0..vectors.len())
            .filter(|&j| j != i)
            .map(|j| f64::from(cosine(vectors[i], vectors[j])))
            .sum();
        sum / others
    };
    (0..vectors.len())
        .fold(None, |best: Option<(usize, f64)>, i| {
            let a = agreement(i);
            match best {
                Some((_, b)) if a <= b + 1e-9 => best,
                _ => Some((i, a)),
            }
        })
        .map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::choose;

    #[test]
    fn the_caption_the_others_agree_with_is_chosen() {
        let (a, b, c) = ([1.0_f32, 0.0], [0.0_f32, 1.0], [0.6_f32, 0.8]);
        // The first neighbour (a) is an outlier: a caption said twice outvotes it, and a
        // caption between the two agrees with all three others best (mean cosine 0.73
        // against 0.60 for b and 0.20 for a).
        assert_eq!(choose(&[&a, &b, &b]), Some(1));
        assert_eq!(choose(&[&a, &b, &c, &b]), Some(2));
        // One neighbour: the nearest caption itself.
        assert_eq!(choose(&[&a]), Some(0));
        assert_eq!(choose(&[]), None);
        // Equals: the more similar neighbour (the first) keeps it.
        assert_eq!(choose(&[&a, &a]), Some(0));
        assert_eq!(choose(&[&a, &b]), Some(0));
    }
}
