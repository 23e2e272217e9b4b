//! Tiers → intervals, shared by the EAF and TextGrid readers: this tool's own tier layout,
//! or another tool's tiers, named by the user or detected.

use crate::FormatError;
use narrated_dataset::{
    AnnotatedInterval, Interval, Narration, NarrationSource, ReviewState, Timestamp,
};
use std::collections::BTreeMap;

/// Which tiers of a foreign file hold what (`annotations import --narration-tier`,
/// `--class-tier`); empty: detected.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TierChoice {
    /// Tiers whose annotations are narrations, one interval each (in lane order).
    pub narration: Vec<String>,
    /// The tier whose annotations are the intervals' classes.
    pub class: Option<String>,
}

/// One tier as read: its name, whether its values come from a controlled vocabulary, and
/// its annotations as (start ns, end ns, value) in document order.
#[derive(Clone, Debug, Default)]
pub struct Tier {
    /// The tier's name (`TIER_ID`, TextGrid `name`).
    pub id: String,
    /// Its linguistic type references a controlled vocabulary (EAF only).
    pub controlled: bool,
    /// (start ns, end ns, value), in document order.
    pub spans: Vec<(i64, i64, String)>,
}

/// The lane of a `narration`/`class` tier: `narration` → 0, `narration 3` → 2.
pub(crate) fn lane(tier: &str, prefix: &str) -> Option<usize> {
    let rest = tier.strip_prefix(prefix)?.trim();
    if rest.is_empty() {
        Some(0)
    } else {
        rest.parse::<usize>().ok().filter(|l| *l > 0).map(|l| l - 1)
    }
}

/// The lane of a paraphrase tier: `paraphrase 2` → 0, `paraphrase 2 / 3` → 2.
fn paraphrase_lane(tier: &str) -> usize {
    tier.split(" / ")
        .nth(1)
        .and_then(|l| l.trim().parse::<usize>().ok())
        .map_or(0, |l| l.saturating_sub(1))
}

/// Whether a tier name reads like a class tier of another tool.
fn class_like(name: &str) -> bool {
    let n = name.to_ascii_lowercase();
    ["class", "label", "category", "categories"]
        .iter()
        .any(|k| n.contains(k))
}

/// Intervals from the tiers of an EAF or TextGrid file. This tool's own layout (`narration`,
/// `narration 2`, … tiers, `paraphrase …` and `class …` tiers beside them) is read as
/// written. Another tool's file: the tiers `choice` names, or else detected — every
/// free-text tier gives narrations (one interval per annotation), a tier on a controlled
/// vocabulary or named like a class (`…class…`, `…label…`, `…category…`) gives the
/// classes of the intervals it spans (same span, else the largest overlap). A file with
/// annotations from which nothing is read is an error listing its tiers. `author` tags the
/// narrations.
pub fn intervals(
    tiers: &[Tier],
    author: &str,
    choice: &TierChoice,
) -> Result<Vec<AnnotatedInterval>, FormatError> {
    let own = choice.narration.is_empty()
        && choice.class.is_none()
        && tiers.iter().any(|t| lane(&t.id, "narration").is_some());
    let out = if own {
        read_own(tiers, author)
    } else {
        read_foreign(tiers, author, choice)?
    };
    let annotations: usize = tiers.iter().map(|t| t.spans.len()).sum();
    if out.is_empty() && annotations > 0 {
        let list: Vec<String> = tiers
            .iter()
            .map(|t| {
                format!(
                    "`{}` ({} annotations{})",
                    t.id,
                    t.spans.len(),
                    if t.controlled {
                        ", controlled vocabulary"
                    } else {
                        ""
                    }
                )
            })
            .collect();
        return Err(FormatError::file(format!(
            "no intervals read from {annotations} annotations; tiers: {} (name them with --narration-tier / --class-tier)",
            list.join(", ")
        )));
    }
    Ok(out)
}

fn interval(a: i64, b: i64, text: &str, author: &str, id: usize) -> AnnotatedInterval {
    AnnotatedInterval {
        id: id as u64 + 1,
        interval: Interval::new(Timestamp::from_ns(a), Timestamp::from_ns(b)),
        narrations: if text.is_empty() {
            Vec::new()
        } else {
            vec![Narration::expert(text.to_owned(), author)]
        },
        root: None,
        class_key: None,
        class_override: true,
        review: ReviewState::None,
        note: None,
    }
}

fn read_own(tiers: &[Tier], author: &str) -> Vec<AnnotatedInterval> {
    let mut out: Vec<AnnotatedInterval> = Vec::new();
    let mut index: BTreeMap<(i64, i64, usize), usize> = BTreeMap::new();
    for t in tiers {
        if let Some(l) = lane(&t.id, "narration") {
            for (a, b, v) in &t.spans {
                index.insert((*a, *b, l), out.len());
                let id = out.len();
                out.push(interval(*a, *b, v, author, id));
            }
        }
    }
    for t in tiers {
        for (a, b, v) in &t.spans {
            if let Some(l) = lane(&t.id, "class") {
                if let Some(&i) = index.get(&(*a, *b, l)) {
                    out[i].class_key = Some(v.clone());
                    out[i].root = Some(v.clone());
                }
            } else if t.id.starts_with("paraphrase ")
                && let Some(&i) = index.get(&(*a, *b, paraphrase_lane(&t.id)))
            {
                out[i].narrations.push(Narration {
                    text: v.clone(),
                    source: NarrationSource::Expert,
                    author: Some(author.to_owned()),
                    confidence: None,
                });
            }
        }
    }
    out
}

fn read_foreign(
    tiers: &[Tier],
    author: &str,
    choice: &TierChoice,
) -> Result<Vec<AnnotatedInterval>, FormatError> {
    let find = |name: &str| {
        tiers.iter().find(|t| t.id == name).ok_or_else(|| {
            let names: Vec<&str> = tiers.iter().map(|t| t.id.as_str()).collect();
            FormatError::file(format!("no tier `{name}` (tiers: {})", names.join(", ")))
        })
    };
    let class: Option<&Tier> = match &choice.class {
        Some(c) => Some(find(c)?),
        None if choice.narration.is_empty() => tiers
            .iter()
            .find(|t| t.controlled)
            .or_else(|| tiers.iter().find(|t| class_like(&t.id))),
        None => None,
    };
    let narration: Vec<&Tier> = if choice.narration.is_empty() {
        tiers
            .iter()
            .filter(|t| {
                !t.controlled
                    && !class_like(&t.id)
                    && Some(t.id.as_str()) != class.map(|c| c.id.as_str())
            })
            .collect()
    } else {
        choice
            .narration
            .iter()
            .map(|n| find(n))
            .collect::<Result<_, _>>()?
    };
    let mut out: Vec<AnnotatedInterval> = Vec::new();
    for t in &narration {
        for (a, b, v) in &t.spans {
            let id = out.len();
            out.push(interval(*a, *b, v, author, id));
        }
    }
    // A class tier alone still gives intervals: classes without narrations.
    if narration.is_empty()
        && let Some(c) = class
    {
        for (a, b, _) in &c.spans {
            let id = out.len();
            out.push(interval(*a, *b, "", author, id));
        }
    }
    if let Some(c) = class {
        for iv in &mut out {
            let (a, b) = (iv.interval.start.ns(), iv.interval.end.ns());
            let overlap = |s: &(i64, i64, String)| (b.min(s.1) - a.max(s.0)).max(0);
            if let Some(s) = c
                .spans
                .iter()
                .filter(|s| overlap(s) > 0)
                .max_by_key(|s| (i64::from(s.0 == a && s.1 == b), overlap(s)))
                && !s.2.is_empty()
            {
                iv.class_key = Some(s.2.clone());
                iv.root = Some(s.2.clone());
            }
        }
    }
    out.sort_by_key(|iv| (iv.interval.start, iv.interval.end));
    for (k, iv) in out.iter_mut().enumerate() {
        iv.id = k as u64 + 1;
    }
    Ok(out)
}
