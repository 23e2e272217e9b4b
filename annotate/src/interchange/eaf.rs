//! ELAN EAF 3.0 export and import.

use super::{lanes, narration_tier};
use narrated_dataset::{
    AnnotatedInterval, Interval, Narration, NarrationSource, ReviewState, Taxonomy, Timestamp,
};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Annotations per tier: (start ms, end ms, value, controlled-vocabulary entry).
type Tiers = BTreeMap<String, Vec<(i64, i64, String, Option<String>)>>;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Renders intervals as an EAF 3.0 document (times in ms on the session clock).
#[must_use]
#[allow(clippy::too_many_lines)] // one document, section by section
pub fn write(intervals: &[AnnotatedInterval], taxonomy: &Taxonomy, author: &str) -> String {
    let mut sorted: Vec<&AnnotatedInterval> = intervals.iter().collect();
    sorted.sort_by_key(|iv| (iv.interval.start, iv.interval.end, iv.id));
    let lane = lanes(&sorted);
    let mut slots: Vec<i64> = sorted
        .iter()
        .flat_map(|iv| {
            [
                iv.interval.start.ns() / 1_000_000,
                iv.interval.end.ns() / 1_000_000,
            ]
        })
        .collect();
    slots.sort_unstable();
    slots.dedup();
    let slot_id = |ms: i64| format!("ts{}", slots.binary_search(&ms).unwrap_or_default() + 1);
    let mut tiers: Tiers = BTreeMap::new();
    for (iv, l) in sorted.iter().zip(&lane) {
        let (a, b) = (
            iv.interval.start.ns() / 1_000_000,
            iv.interval.end.ns() / 1_000_000,
        );
        for (k, n) in iv.narrations.iter().enumerate() {
            let tier = if k == 0 {
                narration_tier(*l)
            } else {
                format!(
                    "paraphrase {}{}",
                    k + 1,
                    if *l > 0 {
                        format!(" / {}", l + 1)
                    } else {
                        String::new()
                    }
                )
            };
            tiers
                .entry(tier)
                .or_default()
                .push((a, b, n.text.clone(), None));
        }
        if let Some(c) = &iv.class_key {
            let tier = if *l == 0 {
                "class".to_owned()
            } else {
                format!("class {}", l + 1)
            };
            tiers.entry(tier).or_default().push((
                a,
                b,
                c.clone(),
                taxonomy.id_of(c).map(|_| format!("cve_{c}")),
            ));
        }
    }
    let mut x = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        x,
        "<ANNOTATION_DOCUMENT AUTHOR=\"{}\" DATE=\"1970-01-01T00:00:00Z\" FORMAT=\"3.0\" VERSION=\"3.0\" xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" xsi:noNamespaceSchemaLocation=\"http://www.mpi.nl/tools/elan/EAFv3.0.xsd\">",
        esc(author)
    );
    x.push_str("    <HEADER MEDIA_FILE=\"\" TIME_UNITS=\"milliseconds\"/>\n    <TIME_ORDER>\n");
    for (i, ms) in slots.iter().enumerate() {
        let _ = writeln!(
            x,
            "        <TIME_SLOT TIME_SLOT_ID=\"ts{}\" TIME_VALUE=\"{ms}\"/>",
            i + 1
        );
    }
    x.push_str("    </TIME_ORDER>\n");
    let mut ann = 0;
    for (tier, items) in &tiers {
        let ltype = if tier.starts_with("class") {
            "class"
        } else {
            "narration"
        };
        let _ = writeln!(
            x,
            "    <TIER LINGUISTIC_TYPE_REF=\"{ltype}\" TIER_ID=\"{}\">",
            esc(tier)
        );
        for (a, b, value, cve) in items {
            ann += 1;
            let cve = cve
                .as_ref()
                .map_or_else(String::new, |c| format!(" CVE_REF=\"{c}\""));
            let _ = writeln!(
                x,
                "        <ANNOTATION><ALIGNABLE_ANNOTATION ANNOTATION_ID=\"a{ann}\" TIME_SLOT_REF1=\"{}\" TIME_SLOT_REF2=\"{}\"{cve}><ANNOTATION_VALUE>{}</ANNOTATION_VALUE></ALIGNABLE_ANNOTATION></ANNOTATION>",
                slot_id(*a),
                slot_id(*b),
                esc(value)
            );
        }
        x.push_str("    </TIER>\n");
    }
    x.push_str("    <LINGUISTIC_TYPE GRAPHIC_REFERENCES=\"false\" LINGUISTIC_TYPE_ID=\"narration\" TIME_ALIGNABLE=\"true\"/>\n");
    x.push_str("    <LINGUISTIC_TYPE CONTROLLED_VOCABULARY_REF=\"taxonomy\" GRAPHIC_REFERENCES=\"false\" LINGUISTIC_TYPE_ID=\"class\" TIME_ALIGNABLE=\"true\"/>\n");
    x.push_str("    <LANGUAGE LANG_DEF=\"http://cdb.iso.org/lg/CDB-00130975-001\" LANG_ID=\"und\" LANG_LABEL=\"undetermined (und)\"/>\n");
    let _ = writeln!(
        x,
        "    <CONTROLLED_VOCABULARY CV_ID=\"taxonomy\">\n        <DESCRIPTION LANG_REF=\"und\">ActivityNarrated taxonomy {}</DESCRIPTION>",
        esc(taxonomy.version())
    );
    for c in taxonomy.classes() {
        let _ = writeln!(
            x,
            "        <CV_ENTRY_ML CVE_ID=\"cve_{}\"><CVE_VALUE DESCRIPTION=\"{}\" LANG_REF=\"und\">{}</CVE_VALUE></CV_ENTRY_ML>",
            esc(&c.key),
            esc(&c.description),
            esc(&c.key)
        );
    }
    x.push_str("    </CONTROLLED_VOCABULARY>\n</ANNOTATION_DOCUMENT>\n");
    x
}

/// The lane of a `narration`/`class` tier: `narration` → 0, `narration 3` → 2.
fn lane(tier: &str, prefix: &str) -> Option<usize> {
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

/// Reads intervals from an EAF document: `narration*` tiers give intervals (with the
/// `paraphrase*` and `class*` annotations of the same span attached); every time is
/// shifted by the media descriptor's `TIME_ORIGIN`. `author` tags the narrations.
#[allow(clippy::too_many_lines)] // an XML event loop, then assembly of the intervals
pub fn read(xml: &str, author: &str) -> Result<Vec<AnnotatedInterval>, String> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(xml);
    let (mut slots, mut origin) = (BTreeMap::<String, i64>::new(), 0i64);
    let mut tier = String::new();
    let mut current: Option<(String, String)> = None; // (ref1, ref2)
    let mut in_value = false;
    let mut value = String::new();
    let mut spans: Vec<(String, String, String, String)> = Vec::new(); // tier, ref1, ref2, value
    loop {
        match reader.read_event() {
            Ok(Event::Start(e) | Event::Empty(e)) => {
                let attr = |k: &[u8]| {
                    e.attributes()
                        .flatten()
                        .find(|a| a.key.as_ref() == k)
                        .map(|a| String::from_utf8_lossy(&a.value).into_owned())
                };
                match e.name().as_ref() {
                    b"TIME_SLOT" => {
                        if let (Some(id), Some(v)) = (attr(b"TIME_SLOT_ID"), attr(b"TIME_VALUE")) {
                            slots.insert(
                                id,
                                v.parse()
                                    .map_err(|_| format!("TIME_VALUE `{v}` is not a number"))?,
                            );
                        }
                    }
                    b"MEDIA_DESCRIPTOR" => {
                        origin = attr(b"TIME_ORIGIN")
                            .and_then(|o| o.parse().ok())
                            .unwrap_or(0);
                    }
                    b"TIER" => tier = attr(b"TIER_ID").unwrap_or_default(),
                    b"ALIGNABLE_ANNOTATION" => {
                        current = attr(b"TIME_SLOT_REF1").zip(attr(b"TIME_SLOT_REF2"));
                    }
                    b"ANNOTATION_VALUE" => {
                        in_value = true;
                        value.clear();
                    }
                    _ => {}
                }
            }
            Ok(Event::Text(t)) if in_value => {
                value.push_str(&t.xml_content().map_err(|e| e.to_string())?);
            }
            Ok(Event::GeneralRef(r)) if in_value => {
                let name = String::from_utf8_lossy(r.as_ref()).into_owned();
                value.push_str(match name.as_str() {
                    "amp" => "&",
                    "lt" => "<",
                    "gt" => ">",
                    "quot" => "\"",
                    "apos" => "'",
                    _ => "",
                });
            }
            Ok(Event::End(e)) if e.name().as_ref() == b"ANNOTATION_VALUE" => {
                in_value = false;
                if let Some((a, b)) = current.take() {
                    spans.push((tier.clone(), a, b, value.trim().to_owned()));
                }
            }
            Ok(Event::Eof) => break,
            Err(e) => {
                return Err(format!(
                    "XML error at byte {}: {e}",
                    reader.buffer_position()
                ));
            }
            _ => {}
        }
    }
    let time = |id: &str| {
        slots
            .get(id)
            .map(|ms| Timestamp::from_ns((ms + origin) * 1_000_000))
            .ok_or_else(|| format!("unknown time slot `{id}`"))
    };
    let mut out: Vec<AnnotatedInterval> = Vec::new();
    let mut index: BTreeMap<(i64, i64, usize), usize> = BTreeMap::new();
    for (t, a, b, v) in &spans {
        if let Some(l) = lane(t, "narration") {
            let interval = Interval::new(time(a)?, time(b)?);
            index.insert((interval.start.ns(), interval.end.ns(), l), out.len());
            out.push(AnnotatedInterval {
                id: out.len() as u64 + 1,
                interval,
                narrations: vec![Narration::expert(v.clone(), author)],
                root: None,
                class_key: None,
                class_override: true,
                review: ReviewState::None,
                note: None,
            });
        }
    }
    for (t, a, b, v) in &spans {
        let key = |l: usize| -> Result<Option<usize>, String> {
            Ok(index.get(&(time(a)?.ns(), time(b)?.ns(), l)).copied())
        };
        if let Some(l) = lane(t, "class") {
            if let Some(i) = key(l)? {
                out[i].class_key = Some(v.clone());
                out[i].root = Some(v.clone());
            }
        } else if t.starts_with("paraphrase ") {
            let l = paraphrase_lane(t);
            if let Some(i) = key(l)? {
                out[i].narrations.push(Narration {
                    text: v.clone(),
                    source: NarrationSource::Expert,
                    author: Some(author.to_owned()),
                    confidence: None,
                });
            }
        }
    }
    Ok(out)
}
