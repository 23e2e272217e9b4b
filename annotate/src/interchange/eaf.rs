//! ELAN EAF 3.0 export and import.

use super::tiers::{Tier, TierChoice, intervals};
use super::{lanes, narration_tier};
use crate::FormatError;
use narrated_dataset::{AnnotatedInterval, Taxonomy};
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

/// A media file the EAF document links, so that ELAN opens it beside the tiers.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MediaLink {
    /// Absolute `file://` URL.
    pub url: String,
    /// MIME type (`audio/x-wav`, `video/mp4`).
    pub mime: String,
    /// The media time (ms) at session time 0 (ELAN's `TIME_ORIGIN`).
    pub origin_ms: i64,
}

/// Renders intervals as an EAF 3.0 document (times in ms on the session clock), linking
/// `media`.
#[must_use]
#[allow(clippy::too_many_lines)] // one document, section by section
pub fn write(
    intervals: &[AnnotatedInterval],
    taxonomy: &Taxonomy,
    author: &str,
    media: &[MediaLink],
) -> String {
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
    if media.is_empty() {
        x.push_str("    <HEADER MEDIA_FILE=\"\" TIME_UNITS=\"milliseconds\"/>\n");
    } else {
        x.push_str("    <HEADER MEDIA_FILE=\"\" TIME_UNITS=\"milliseconds\">\n");
    }
    for m in media {
        let origin = if m.origin_ms == 0 {
            String::new()
        } else {
            format!(" TIME_ORIGIN=\"{}\"", m.origin_ms)
        };
        let _ = writeln!(
            x,
            "        <MEDIA_DESCRIPTOR MEDIA_URL=\"{}\" MIME_TYPE=\"{}\"{origin}/>",
            esc(&m.url),
            esc(&m.mime)
        );
    }
    if !media.is_empty() {
        x.push_str("    </HEADER>\n");
    }
    x.push_str("    <TIME_ORDER>\n");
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

/// Where an annotation's time comes from: its two time slots, or (a symbolic
/// `REF_ANNOTATION`) the annotation it refers to.
type Reference = std::result::Result<(String, String), String>;
/// An annotation as read: tier, annotation id, time reference, value.
type Raw = (String, String, Reference, String);

/// The tiers of a document, with every time resolved (`TIME_ORIGIN` applied; symbolic
/// `REF_ANNOTATION`s take the span of the annotation they refer to).
#[allow(clippy::too_many_lines)] // an XML event loop, then resolution of the references
fn tiers(xml: &str) -> Result<Vec<Tier>, FormatError> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(xml);
    let (mut slots, mut origin) = (BTreeMap::<String, i64>::new(), 0i64);
    let mut controlled_types: Vec<String> = Vec::new();
    let mut tier_types: Vec<(String, String)> = Vec::new();
    let mut raw: Vec<Raw> = Vec::new();
    let mut tier = String::new();
    let mut current: Option<(String, Reference)> = None;
    let mut in_value = false;
    let mut value = String::new();
    let xml_err = |e: &dyn std::fmt::Display, at: u64| FormatError::byte(at, format!("XML: {e}"));
    loop {
        let at = reader.buffer_position();
        match reader.read_event() {
            Ok(event @ (Event::Start(_) | Event::Empty(_))) => {
                let empty = matches!(event, Event::Empty(_));
                let (Event::Start(e) | Event::Empty(e)) = event else {
                    continue;
                };
                let mut attrs: BTreeMap<Vec<u8>, String> = BTreeMap::new();
                for a in e.attributes() {
                    let a = a.map_err(|e| xml_err(&e, at))?;
                    let v = a.unescape_value().map_err(|e| xml_err(&e, at))?;
                    attrs.insert(a.key.as_ref().to_vec(), v.into_owned());
                }
                let attr = |k: &[u8]| attrs.get(k).cloned();
                match e.name().as_ref() {
                    b"TIME_SLOT" => {
                        if let (Some(id), Some(v)) = (attr(b"TIME_SLOT_ID"), attr(b"TIME_VALUE")) {
                            slots.insert(
                                id,
                                v.parse().map_err(|_| {
                                    FormatError::byte(
                                        at,
                                        format!("TIME_VALUE `{v}` is not a number"),
                                    )
                                })?,
                            );
                        }
                    }
                    b"MEDIA_DESCRIPTOR" => {
                        origin = attr(b"TIME_ORIGIN")
                            .and_then(|o| o.parse().ok())
                            .unwrap_or(0);
                    }
                    b"LINGUISTIC_TYPE" => {
                        if let (Some(id), Some(_)) = (
                            attr(b"LINGUISTIC_TYPE_ID"),
                            attr(b"CONTROLLED_VOCABULARY_REF"),
                        ) {
                            controlled_types.push(id);
                        }
                    }
                    b"TIER" => {
                        tier = attr(b"TIER_ID").unwrap_or_default();
                        tier_types.push((
                            tier.clone(),
                            attr(b"LINGUISTIC_TYPE_REF").unwrap_or_default(),
                        ));
                    }
                    b"ALIGNABLE_ANNOTATION" => {
                        current = attr(b"TIME_SLOT_REF1")
                            .zip(attr(b"TIME_SLOT_REF2"))
                            .map(|r| (attr(b"ANNOTATION_ID").unwrap_or_default(), Ok(r)));
                    }
                    b"REF_ANNOTATION" => {
                        current = attr(b"ANNOTATION_REF")
                            .map(|r| (attr(b"ANNOTATION_ID").unwrap_or_default(), Err(r)));
                    }
                    b"ANNOTATION_VALUE" => {
                        value.clear();
                        in_value = !empty;
                        // `<ANNOTATION_VALUE/>`: an annotation with no text.
                        if empty && let Some((id, r)) = current.take() {
                            raw.push((tier.clone(), id, r, String::new()));
                        }
                    }
                    _ => {}
                }
            }
            Ok(Event::Text(t)) if in_value => {
                value.push_str(&t.xml_content().map_err(|e| xml_err(&e, at))?);
            }
            Ok(Event::GeneralRef(r)) if in_value => {
                // Numeric character references (`&#233;`, `&#xE9;`) and the predefined
                // entities; anything else is not XML ELAN writes.
                if let Some(c) = r.resolve_char_ref().map_err(|e| xml_err(&e, at))? {
                    value.push(c);
                } else {
                    let name = String::from_utf8_lossy(r.as_ref()).into_owned();
                    value.push_str(match name.as_str() {
                        "amp" => "&",
                        "lt" => "<",
                        "gt" => ">",
                        "quot" => "\"",
                        "apos" => "'",
                        other => {
                            return Err(FormatError::byte(
                                at,
                                format!("unknown entity `&{other};`"),
                            ));
                        }
                    });
                }
            }
            Ok(Event::End(e)) if e.name().as_ref() == b"ANNOTATION_VALUE" => {
                in_value = false;
                if let Some((id, r)) = current.take() {
                    raw.push((tier.clone(), id, r, value.trim().to_owned()));
                }
            }
            Ok(Event::Eof) => break,
            Err(e) => return Err(xml_err(&e, reader.buffer_position())),
            _ => {}
        }
    }
    let time = |id: &str| {
        slots
            .get(id)
            .map(|ms| (ms + origin) * 1_000_000)
            .ok_or_else(|| FormatError::file(format!("unknown time slot `{id}`")))
    };
    // Alignable spans first; references resolved through them (chains included).
    let mut span_of: BTreeMap<String, (i64, i64)> = BTreeMap::new();
    for (_, id, r, _) in &raw {
        if let Ok((a, b)) = r {
            span_of.insert(id.clone(), (time(a)?, time(b)?));
        }
    }
    for _ in 0..8 {
        for (_, id, r, _) in &raw {
            if let Err(parent) = r
                && let Some(s) = span_of.get(parent).copied()
            {
                span_of.insert(id.clone(), s);
            }
        }
    }
    let mut out: Vec<Tier> = tier_types
        .iter()
        .map(|(id, t)| Tier {
            id: id.clone(),
            controlled: controlled_types.contains(t),
            spans: Vec::new(),
        })
        .collect();
    for (t, id, r, v) in raw {
        let (a, b) = span_of.get(&id).copied().ok_or_else(|| match &r {
            Err(parent) => FormatError::file(format!(
                "annotation `{id}` refers to unknown annotation `{parent}`"
            )),
            Ok(_) => FormatError::file(format!("annotation `{id}` has no time")),
        })?;
        if let Some(tier) = out.iter_mut().find(|x| x.id == t) {
            tier.spans.push((a, b, v));
        }
    }
    Ok(out)
}

/// Reads intervals from an EAF document (times shifted by the media descriptor's
/// `TIME_ORIGIN`), by the rules of [`super::tiers::intervals`]. `author` tags the
/// narrations.
pub fn read(
    xml: &str,
    author: &str,
    choice: &TierChoice,
) -> Result<Vec<AnnotatedInterval>, FormatError> {
    intervals(&tiers(xml)?, author, choice)
}
