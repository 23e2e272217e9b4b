//! Weak labels from the participant's own narration: every transcript segment becomes a
//! `transcript` label whose class is found by the taxonomy's head-verb mapping (lemma +
//! synonym table), and where no verb matches, by the nearest class description in a
//! sentence-embedding space (MiniLM in the binary; any [`ClassEmbedder`] here).
//!
//! A participant narrates *what they are about to do or are doing*, so the label spans
//! the segment itself; confidences are the segment's recognition confidence, times 0.9
//! for a verb match and the cosine similarity for an embedding match (below
//! [`MIN_SIMILARITY`] the segment keeps no class).

use crate::{Error, Result, SourceError};
use narrated_dataset::{Taxonomy, TranscriptEntry, TranscriptKind, WeakLabel};

/// Least cosine similarity for an embedding match.
pub const MIN_SIMILARITY: f32 = 0.25;

/// Finds the class whose description is nearest to a text.
pub trait ClassEmbedder {
    /// The nearest class key and its cosine similarity.
    ///
    /// # Errors
    /// The embedding model failed.
    fn nearest(&self, text: &str) -> Result<(String, f32), SourceError>;
}

/// Labels the transcript's segments.
///
/// # Errors
/// The embedder's error, with the segment's text.
pub fn label(
    transcript: &[TranscriptEntry],
    taxonomy: &Taxonomy,
    embedder: Option<&dyn ClassEmbedder>,
) -> Result<Vec<WeakLabel>> {
    let mut out = Vec::new();
    for seg in transcript
        .iter()
        .filter(|e| e.kind == TranscriptKind::Segment && !e.text.trim().is_empty())
    {
        let m = taxonomy.map_narration(&seg.text);
        let (class_key, confidence) = match (&m.root, embedder) {
            (Some(root), _) => (Some(root.clone()), seg.confidence * 0.9),
            (None, Some(e)) => {
                let (key, sim) = e.nearest(&seg.text).map_err(|source| Error::Embedding {
                    text: seg.text.clone(),
                    source,
                })?;
                if sim >= MIN_SIMILARITY {
                    (Some(key), seg.confidence * sim)
                } else {
                    (None, seg.confidence * sim.max(0.0))
                }
            }
            (None, None) => (None, seg.confidence * 0.5),
        };
        out.push(WeakLabel {
            source: "transcript".into(),
            interval: seg.interval,
            label: seg.text.trim().to_owned(),
            class_key,
            confidence,
        });
    }
    Ok(out)
}
