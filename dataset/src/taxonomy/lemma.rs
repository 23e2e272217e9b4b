//! Head-verb extraction and lemmatization for the narration → class mapping.
//!
//! Narrations are short present-progressive phrases ("picking up the cup", "now I'm
//! getting a glass of water"). Rather than a full POS tagger, the mapping scans the
//! words left to right and takes the first one whose lemma is in the taxonomy's lexicon
//! (class keys + synonym table), trying a two-word phrasal verb before the single word.
//! Lemmas come from a few English suffix rules checked against that lexicon plus a table
//! of irregular forms, so a rule can only ever produce a word the taxonomy knows.

/// Irregular inflections → lemma, for verbs that can appear in activity narrations.
const IRREGULAR: &[(&str, &str)] = &[
    ("ate", "eat"),
    ("eaten", "eat"),
    ("drank", "drink"),
    ("drunk", "drink"),
    ("sat", "sit"),
    ("ran", "run"),
    ("took", "take"),
    ("taken", "take"),
    ("got", "get"),
    ("gotten", "get"),
    ("lying", "lie"),
    ("lain", "lie"),
    ("laid", "lay"),
    ("stood", "stand"),
    ("rose", "rise"),
    ("risen", "rise"),
    ("went", "go"),
    ("gone", "go"),
    ("goes", "go"),
    ("brought", "bring"),
    ("held", "hold"),
    ("swept", "sweep"),
    ("bent", "bend"),
    ("spun", "spin"),
    ("leapt", "leap"),
    ("knelt", "kneel"),
    ("bit", "bite"),
    ("bitten", "bite"),
    ("wrote", "write"),
    ("written", "write"),
    ("fed", "feed"),
    ("threw", "throw"),
    ("thrown", "throw"),
];

/// Words that lead a narration without being its head verb; skipped before the scan
/// so that "the person is walking" finds `walk`, not a noun homograph.
const LEADING: &[&str] = &[
    "i",
    "im",
    "i'm",
    "now",
    "then",
    "and",
    "just",
    "the",
    "a",
    "an",
    "person",
    "participant",
    "subject",
    "he",
    "she",
    "they",
    "we",
    "you",
    "is",
    "are",
    "am",
    "was",
    "were",
    "be",
    "being",
    "been",
    "starts",
    "start",
    "starting",
    "begins",
    "begin",
    "going",
    "gonna",
    "to",
    "will",
    "slowly",
    "quickly",
    "still",
    "again",
    "so",
    "ok",
    "okay",
];

/// Splits a narration into lower-case word tokens (letters, digits, apostrophes).
pub(crate) fn words(text: &str) -> Vec<String> {
    text.to_lowercase()
        .replace(['’', '‘'], "'")
        .split(|c: char| !(c.is_alphanumeric() || c == '\''))
        .map(|w| w.trim_matches('\''))
        .filter(|w| !w.is_empty())
        .map(str::to_owned)
        .collect()
}

/// Whether `word` is one of the leading filler words.
pub(crate) fn is_leading(word: &str) -> bool {
    LEADING.contains(&word)
}

/// Candidate lemmas of `word`, most specific first; the caller keeps the first one its
/// lexicon contains.
pub(crate) fn candidates(word: &str) -> Vec<String> {
    let mut out = vec![word.to_owned()];
    if let Some((_, lemma)) = IRREGULAR.iter().find(|(form, _)| *form == word) {
        out.push((*lemma).to_owned());
    }
    let undouble = |stem: &str| -> Option<String> {
        let b = stem.as_bytes();
        (b.len() >= 3 && b[b.len() - 1] == b[b.len() - 2] && !b"aeiou".contains(&b[b.len() - 1]))
            .then(|| stem[..stem.len() - 1].to_owned())
    };
    if let Some(stem) = word.strip_suffix("ing").filter(|s| s.len() >= 2) {
        out.push(stem.to_owned());
        out.push(format!("{stem}e"));
        out.extend(undouble(stem));
    }
    if let Some(stem) = word.strip_suffix("ied") {
        out.push(format!("{stem}y"));
    }
    if let Some(stem) = word.strip_suffix("ed").filter(|s| s.len() >= 2) {
        out.push(format!("{stem}e"));
        out.push(stem.to_owned());
        out.extend(undouble(stem));
    }
    if let Some(stem) = word.strip_suffix("ies") {
        out.push(format!("{stem}y"));
    }
    if let Some(stem) = word.strip_suffix("es") {
        out.push(stem.to_owned());
    }
    if let Some(stem) = word.strip_suffix('s').filter(|s| s.len() >= 2) {
        out.push(stem.to_owned());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candidates_cover_regular_and_irregular_forms() {
        let has = |w: &str, lemma: &str| candidates(w).iter().any(|c| c == lemma);
        assert!(has("running", "run"));
        assert!(has("placing", "place"));
        assert!(has("placed", "place"));
        assert!(has("stepped", "step"));
        assert!(has("picked", "pick"));
        assert!(has("washes", "wash"));
        assert!(has("sits", "sit"));
        assert!(has("lying", "lie"));
        assert!(has("drank", "drink"));
        assert!(has("tidied", "tidy"));
        assert_eq!(
            words("Now I’m getting a glass, of water!"),
            ["now", "i'm", "getting", "a", "glass", "of", "water"]
        );
    }
}
