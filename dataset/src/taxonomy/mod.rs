//! The closed-set diagnostic taxonomy (22 action roots + `other`) and the mapping from a
//! narration to its action root and class.
//!
//! The taxonomy is data (a versioned TOML file, see `default.toml`), because the paper does
//! not publish its 22 roots and annotators edit the mapping. A narration maps through its
//! head verb: the first word (or two-word phrasal verb) whose lemma is a class key or a
//! synonym; see [`Taxonomy::map_narration`].

mod lemma;

use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

const DEFAULT_TOML: &str = include_str!("default.toml");

/// One class of the taxonomy.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaxonomyClass {
    /// Dense id, `0..len`, used by metrics and confusion matrices.
    pub id: u16,
    /// Stable key, the action root (e.g. `pick`).
    pub key: String,
    /// What the class covers, shown to annotators and used for embedding-based mapping.
    pub description: String,
}

/// `1.0.0` → `1.0.1`; `v2` → `v3`; `draft` → `draft.1`.
fn bump(version: &str) -> String {
    let digits = version.len() - version.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    let (head, tail) = version.split_at(version.len() - digits);
    match tail.parse::<u64>() {
        Ok(n) => format!("{head}{}", n + 1),
        Err(_) => format!("{version}.1"),
    }
}

/// The file layout of a taxonomy (TOML).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TaxonomyFile {
    version: String,
    fallback: String,
    classes: Vec<TaxonomyClass>,
    #[serde(default)]
    synonyms: BTreeMap<String, String>,
}

/// A validated, versioned taxonomy with its synonym table.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Taxonomy {
    file: TaxonomyFile,
    by_key: HashMap<String, u16>,
    fallback_id: u16,
}

/// One edit of a taxonomy or its synonym table (the annotation UI's mapping editor).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "edit", rename_all = "snake_case")]
pub enum TaxonomyEdit {
    /// A new class (appended: existing ids keep their meaning).
    AddClass {
        /// Its key (a lower-case word).
        key: String,
        /// What it covers.
        description: String,
    },
    /// A class gets a new key; synonyms and the fallback follow.
    RenameClass {
        /// The current key.
        from: String,
        /// The new key.
        to: String,
    },
    /// A class gets a new description.
    Describe {
        /// The class.
        key: String,
        /// Its new description.
        description: String,
    },
    /// A verb (or two-word phrasal verb) maps to a class, added or remapped.
    SetSynonym {
        /// The verb lemma.
        word: String,
        /// The class key.
        class: String,
    },
    /// A verb no longer maps anywhere.
    RemoveSynonym {
        /// The verb lemma.
        word: String,
    },
}

/// The result of mapping one narration to the taxonomy.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct NarrationMapping {
    /// The verb lemma (or phrasal verb) found in the text, e.g. `grab` or `get up`.
    pub verb: Option<String>,
    /// The action root it maps to (a class key), e.g. `pick`; `None` when unmatched.
    pub root: Option<String>,
    /// The class id (the fallback class when unmatched).
    pub class_id: u16,
    /// Whether the mapping needs human review (nothing in the text matched).
    pub needs_review: bool,
}

impl Taxonomy {
    /// The default taxonomy shipped with the project (version 1.0.0).
    ///
    /// # Panics
    /// Never: the embedded file is parsed in a unit test.
    #[must_use]
    #[allow(clippy::expect_used)] // the embedded file is covered by a unit test
    pub fn default_v1() -> Self {
        Self::from_toml_str(DEFAULT_TOML, Path::new("<default taxonomy>"))
            .expect("the embedded default taxonomy is valid")
    }

    /// Parses and validates a taxonomy; `path` names the source in errors.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self> {
        let file: TaxonomyFile = toml::from_str(text).map_err(|e| Error::Toml {
            path: path.to_owned(),
            source: Box::new(e),
        })?;
        Self::validate(file, path)
    }

    /// Loads a taxonomy file.
    pub fn load(path: &Path) -> Result<Self> {
        Self::from_toml_str(&fs_err::read_to_string(path)?, path)
    }

    /// This taxonomy with `edit` applied and the version bumped (`1.0.0` → `1.0.1`; a
    /// version without a numeric last part gets `.1`), validated like a loaded file.
    pub fn edited(&self, edit: &TaxonomyEdit) -> Result<Self> {
        let mut file = self.file.clone();
        let here = Path::new("<taxonomy edit>");
        let missing = |k: &str| Error::invalid(here, "class", format!("`{k}` is not a class"));
        match edit {
            TaxonomyEdit::AddClass { key, description } => {
                let id = u16::try_from(file.classes.len())
                    .map_err(|_| Error::invalid(here, "classes", "too many classes"))?;
                file.classes.push(TaxonomyClass {
                    id,
                    key: key.clone(),
                    description: description.clone(),
                });
            }
            TaxonomyEdit::RenameClass { from, to } => {
                let c = file
                    .classes
                    .iter_mut()
                    .find(|c| c.key == *from)
                    .ok_or_else(|| missing(from))?;
                c.key.clone_from(to);
                for target in file.synonyms.values_mut() {
                    if target == from {
                        target.clone_from(to);
                    }
                }
                if file.fallback == *from {
                    file.fallback.clone_from(to);
                }
            }
            TaxonomyEdit::Describe { key, description } => {
                file.classes
                    .iter_mut()
                    .find(|c| c.key == *key)
                    .ok_or_else(|| missing(key))?
                    .description
                    .clone_from(description);
            }
            TaxonomyEdit::SetSynonym { word, class } => {
                file.synonyms.insert(word.clone(), class.clone());
            }
            TaxonomyEdit::RemoveSynonym { word } => {
                if file.synonyms.remove(word).is_none() {
                    return Err(Error::invalid(
                        here,
                        "synonyms",
                        format!("`{word}` is not a synonym"),
                    ));
                }
            }
        }
        file.version = bump(&file.version);
        Self::validate(file, here)
    }

    /// The taxonomy as TOML, loadable by [`Taxonomy::from_toml_str`].
    #[must_use]
    pub fn to_toml_string(&self) -> String {
        toml::to_string(&self.file).unwrap_or_default()
    }

    fn validate(file: TaxonomyFile, path: &Path) -> Result<Self> {
        if file.version.trim().is_empty() {
            return Err(Error::invalid(path, "version", "must not be empty"));
        }
        if file.classes.is_empty() || file.classes.len() > usize::from(u16::MAX) {
            return Err(Error::invalid(
                path,
                "classes",
                "must list between 1 and 65535 classes",
            ));
        }
        let mut by_key = HashMap::new();
        for (i, class) in file.classes.iter().enumerate() {
            if usize::from(class.id) != i {
                return Err(Error::invalid(
                    path,
                    format!("classes[{i}].id"),
                    format!(
                        "ids must be 0..{} in order, found {}",
                        file.classes.len(),
                        class.id
                    ),
                ));
            }
            if !is_key(&class.key) {
                return Err(Error::invalid(
                    path,
                    format!("classes[{i}].key"),
                    format!("`{}` is not a lower-case word", class.key),
                ));
            }
            if by_key.insert(class.key.clone(), class.id).is_some() {
                return Err(Error::invalid(
                    path,
                    format!("classes[{i}].key"),
                    format!("`{}` is defined twice", class.key),
                ));
            }
        }
        let Some(&fallback_id) = by_key.get(&file.fallback) else {
            return Err(Error::invalid(
                path,
                "fallback",
                format!("`{}` is not one of the classes", file.fallback),
            ));
        };
        for (word, target) in &file.synonyms {
            let field = format!("synonyms.{word}");
            let n_words = word.split(' ').count();
            if !(1..=2).contains(&n_words) || !word.split(' ').all(is_key) {
                return Err(Error::invalid(
                    path,
                    field,
                    "must be one or two lower-case words",
                ));
            }
            if !by_key.contains_key(target) {
                return Err(Error::invalid(
                    path,
                    field,
                    format!("`{target}` is not a class key"),
                ));
            }
            if by_key.contains_key(word) && word != target {
                return Err(Error::invalid(
                    path,
                    field,
                    format!("`{word}` is a class key and cannot map to `{target}`"),
                ));
            }
        }
        Ok(Self {
            file,
            by_key,
            fallback_id,
        })
    }

    /// The taxonomy version (recorded with every mapped interval).
    #[must_use]
    pub fn version(&self) -> &str {
        &self.file.version
    }

    /// The classes in id order.
    #[must_use]
    pub fn classes(&self) -> &[TaxonomyClass] {
        &self.file.classes
    }

    /// Number of classes (23 for the default).
    #[must_use]
    pub fn len(&self) -> usize {
        self.file.classes.len()
    }

    /// Always false: a validated taxonomy has at least one class.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.file.classes.is_empty()
    }

    /// The class with `id`.
    #[must_use]
    pub fn class(&self, id: u16) -> Option<&TaxonomyClass> {
        self.file.classes.get(usize::from(id))
    }

    /// The id of the class with `key`.
    #[must_use]
    pub fn id_of(&self, key: &str) -> Option<u16> {
        self.by_key.get(key).copied()
    }

    /// The fallback class (`other`).
    #[must_use]
    pub fn fallback(&self) -> &TaxonomyClass {
        &self.file.classes[usize::from(self.fallback_id)]
    }

    /// The synonym table (verb or phrasal verb → class key), sorted.
    #[must_use]
    pub fn synonyms(&self) -> &BTreeMap<String, String> {
        &self.file.synonyms
    }

    /// The class key a lexicon entry (a class key itself or a synonym) maps to.
    fn lookup(&self, word: &str) -> Option<&str> {
        if let Some(target) = self.file.synonyms.get(word) {
            return Some(target);
        }
        self.by_key.get_key_value(word).map(|(k, _)| k.as_str())
    }

    /// Maps a narration to its action root and class through its head verb.
    ///
    /// The words are scanned left to right, skipping leading fillers ("now I'm", "the
    /// person is"); at each word a phrasal verb (`get up`) is tried before the single
    /// word, each over the word's candidate lemmas. If nothing matches, the scan is
    /// repeated without skipping fillers ("going to the kitchen" → `go` → walk). A
    /// narration that still matches nothing maps to the fallback class and is flagged.
    #[must_use]
    pub fn map_narration(&self, text: &str) -> NarrationMapping {
        let words = lemma::words(text);
        let found = self.scan(&words, true).or_else(|| self.scan(&words, false));
        match found {
            Some((verb, root)) => NarrationMapping {
                class_id: self.by_key[&root],
                verb: Some(verb),
                root: Some(root),
                needs_review: false,
            },
            None => NarrationMapping {
                verb: None,
                root: None,
                class_id: self.fallback_id,
                needs_review: true,
            },
        }
    }

    fn scan(&self, words: &[String], skip_fillers: bool) -> Option<(String, String)> {
        for (i, word) in words.iter().enumerate() {
            if skip_fillers && lemma::is_leading(word) {
                continue;
            }
            let lemmas = lemma::candidates(word);
            if let Some(next) = words.get(i + 1) {
                for l in &lemmas {
                    let phrase = format!("{l} {next}");
                    if let Some(root) = self.lookup(&phrase) {
                        return Some((phrase, root.to_owned()));
                    }
                }
            }
            for l in &lemmas {
                if let Some(root) = self.lookup(l) {
                    return Some((l.clone(), root.to_owned()));
                }
            }
        }
        None
    }
}

fn is_key(s: &str) -> bool {
    !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_lowercase() || b == b'_' || b == b'-')
}

#[cfg(test)]
mod tests {
    use super::*;

    fn root(t: &Taxonomy, text: &str) -> String {
        let m = t.map_narration(text);
        t.class(m.class_id).unwrap().key.clone()
    }

    #[test]
    fn edits_are_validated_and_bump_the_version() {
        let t = Taxonomy::default_v1();
        let e = |edit| t.edited(&edit);
        let wander = e(TaxonomyEdit::SetSynonym {
            word: "wander".into(),
            class: "run".into(),
        })
        .unwrap();
        assert_eq!(wander.version(), "1.0.1");
        assert_eq!(root(&wander, "wandering around"), "run");
        let renamed = e(TaxonomyEdit::RenameClass {
            from: "walk".into(),
            to: "locomote".into(),
        })
        .unwrap();
        assert_eq!(
            root(&renamed, "strolling to the door"),
            "locomote",
            "synonyms follow"
        );
        assert!(renamed.id_of("walk").is_none());
        let added = e(TaxonomyEdit::AddClass {
            key: "juggle".into(),
            description: "juggling".into(),
        })
        .unwrap();
        assert_eq!(added.id_of("juggle"), Some(23));
        assert_eq!(root(&added, "juggling three balls"), "juggle");
        let gone = e(TaxonomyEdit::RemoveSynonym { word: "go".into() }).unwrap();
        assert_eq!(gone.synonyms().get("go"), None);
        for bad in [
            TaxonomyEdit::SetSynonym {
                word: "wander".into(),
                class: "fly".into(),
            },
            TaxonomyEdit::RemoveSynonym {
                word: "levitate".into(),
            },
            TaxonomyEdit::AddClass {
                key: "walk".into(),
                description: "twice".into(),
            },
            TaxonomyEdit::RenameClass {
                from: "fly".into(),
                to: "x".into(),
            },
        ] {
            assert!(t.edited(&bad).is_err(), "{bad:?}");
        }
        assert_eq!(super::bump("v2"), "v3");
        assert_eq!(super::bump("draft"), "draft.1");
    }

    #[test]
    fn default_has_22_roots_plus_other() {
        let t = Taxonomy::default_v1();
        assert_eq!(t.len(), 23);
        assert_eq!(t.fallback().key, "other");
        assert_eq!(t.fallback().id, 22);
        assert_eq!(t.class(0).unwrap().key, "adjust");
        assert_eq!(t.version(), "1.0.0");
        let again = Taxonomy::from_toml_str(&t.to_toml_string(), Path::new("x")).unwrap();
        assert_eq!(again, t);
    }

    #[test]
    fn narrations_map_through_their_head_verb() {
        let t = Taxonomy::default_v1();
        let cases = [
            ("picking up the cup from the table", "pick"),
            ("grabbing the mug", "pick"),
            ("Now I'm getting a glass of water", "pick"),
            ("getting up from the sofa", "stand"),
            ("the person is walking to the kitchen", "walk"),
            ("going to the kitchen", "walk"),
            ("sipping tea", "drink"),
            ("putting the glass down on the counter", "place"),
            ("sat down on the chair", "sit"),
            ("lying on the sofa", "lie"),
            ("wiping the table", "clean"),
            ("stepped over the mat", "walk"),
            ("typing on a laptop", "other"),
            ("warming up before exercise", "stretch"),
        ];
        for (text, want) in cases {
            assert_eq!(root(&t, text), want, "{text}");
        }
        let m = t.map_narration("contemplating the universe");
        assert!(m.needs_review && m.root.is_none() && m.class_id == 22);
        let m = t.map_narration("typing on a laptop");
        assert!(
            !m.needs_review,
            "an explicit `other` synonym is not flagged"
        );
        assert_eq!(
            t.map_narration("getting up").verb.as_deref(),
            Some("get up")
        );
    }

    #[test]
    fn invalid_files_name_the_field() {
        let bad = |text: &str| {
            Taxonomy::from_toml_str(text, Path::new("tax.toml"))
                .unwrap_err()
                .to_string()
        };
        let base = r#"version = "1"
fallback = "other"
classes = [{ id = 0, key = "walk", description = "" }, { id = 1, key = "other", description = "" }]
"#;
        assert!(Taxonomy::from_toml_str(base, Path::new("t")).is_ok());
        let e = bad(&format!("{base}[synonyms]\nstroll = \"amble\"\n"));
        assert!(
            e.contains("tax.toml") && e.contains("synonyms.stroll") && e.contains("amble"),
            "{e}"
        );
        let e = bad(&base.replace("id = 1", "id = 5"));
        assert!(e.contains("classes[1].id"), "{e}");
        let e = bad(&base.replace("fallback = \"other\"", "fallback = \"misc\""));
        assert!(e.contains("fallback"), "{e}");
        let e = bad("version = 1");
        assert!(e.contains("tax.toml") && e.contains("line 1"), "{e}");
    }
}
