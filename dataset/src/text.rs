//! Text normalization shared by candidate pools, retrieval relevance and QA answers.

/// Normalizes an activity description for de-duplication and exact matching:
/// Unicode lower-case; every character that is neither alphanumeric nor whitespace
/// (punctuation, symbols, apostrophes) removed; runs of whitespace collapsed to one
/// space; leading/trailing whitespace trimmed.
///
/// "Picking up the cup." and "picking  up the cup" normalize to the same string, so the
/// paper's "all unique normalized descriptions" pool holds it once.
///
/// ```
/// assert_eq!(narrated_dataset::normalize_description("  Now, I'm  POURING water! "), "now im pouring water");
/// ```
#[must_use]
pub fn normalize_description(text: &str) -> String {
    let kept: String = text
        .chars()
        .flat_map(char::to_lowercase)
        .filter(|c| c.is_alphanumeric() || c.is_whitespace())
        .collect();
    kept.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalization_is_idempotent_and_unicode_aware() {
        for s in ["Über-Café\tTIME", "a  b", "", "¿Qué?", "walk—fast"] {
            let n = normalize_description(s);
            assert_eq!(normalize_description(&n), n);
        }
        assert_eq!(normalize_description("Über-Café\tTIME"), "übercafé time");
        assert_eq!(normalize_description("walk — fast"), "walk fast");
    }
}
