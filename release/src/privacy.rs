//! Consent and pseudonyms: what may leave the lab, and under which names.
//!
//! A participant who withdrew consent loses every session, even one recorded before the
//! withdrawal; transcripts leave only where the session's consent allows it. Session and
//! participant ids become keyed pseudonyms, `HMAC-SHA256(key, kind ‖ 0 ‖ id)` cut to 10 hex
//! digits ([`PSEUDONYM_SCHEME`], recorded in the release metadata): stable across releases
//! made with the same key, and irreversible without it. HMAC rather than a hash of the key
//! and id concatenated: a keyed hash built that way is open to length extension, and HMAC
//! is the construction whose keyed-pseudorandomness is proven.

use super::input::{Input, arrow_err, strings};
use crate::{Error, Result};
use arrow_array::{Array, ArrayRef, BooleanArray, RecordBatch, StringArray};
use arrow_schema::Schema;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::sync::Arc;

/// Columns that never leave: provenance can name people and places; consent only steers
/// the build.
const DROPPED_COLUMNS: [&str; 3] = [
    "provenance",
    "consent_withdrawn",
    "consent_transcript_release",
];

/// The consent decisions of one build.
pub(crate) struct Consent {
    /// Session id → participant id, every session of the export.
    pub participants: BTreeMap<String, String>,
    /// Sessions that may not appear anywhere.
    pub excluded: BTreeSet<String>,
    /// Sessions whose transcript may be released.
    pub transcript_ok: BTreeSet<String>,
}

fn flag(b: &RecordBatch, name: &str, i: usize) -> bool {
    b.column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<BooleanArray>())
        .is_some_and(|c| c.is_valid(i) && c.value(i))
}

impl Consent {
    pub fn of(input: &Input) -> Result<Self> {
        let b = &input.tables["sessions"];
        let ids = strings(b, "session", &input.index_path)?;
        let who = strings(b, "participant", &input.index_path)?;
        let mut participants = BTreeMap::new();
        let mut withdrawn_people = BTreeSet::new();
        let mut transcript_ok = BTreeSet::new();
        for i in 0..b.num_rows() {
            participants.insert(ids.value(i).to_owned(), who.value(i).to_owned());
            if flag(b, "consent_withdrawn", i) {
                withdrawn_people.insert(who.value(i).to_owned());
            }
            if flag(b, "consent_transcript_release", i) {
                transcript_ok.insert(ids.value(i).to_owned());
            }
        }
        let excluded = participants
            .iter()
            .filter(|(_, p)| withdrawn_people.contains(*p))
            .map(|(s, _)| s.clone())
            .collect();
        Ok(Self {
            participants,
            excluded,
            transcript_ok,
        })
    }

    /// The rows of `table` that may be released, and how many transcript rows consent held
    /// back (rows of excluded sessions are not counted: those sessions go whole).
    pub fn filter(&self, table: &str, b: &RecordBatch) -> Result<(RecordBatch, usize)> {
        let sessions = strings(b, "session", Path::new(table))?;
        let mut held_back = 0;
        let mask: BooleanArray = (0..b.num_rows())
            .map(|i| {
                let s = sessions.value(i);
                if self.excluded.contains(s) {
                    return Some(false);
                }
                let keep = table != "transcript" || self.transcript_ok.contains(s);
                held_back += usize::from(!keep);
                Some(keep)
            })
            .collect();
        let kept = arrow_select::filter::filter_record_batch(b, &mask)
            .map_err(arrow_err(Path::new(table)))?;
        Ok((kept, held_back))
    }
}

/// How ids become pseudonyms; a release records it so that pseudonyms of releases made
/// under another scheme (version 1 hashed `key ‖ kind ‖ 0 ‖ id` with SHA-256) are never
/// mistaken for the same participants.
pub const PSEUDONYM_SCHEME: &str = "hmac-sha256/2";

/// The keyed pseudonym of an id; `kind` is `participant` or `session`.
pub(crate) fn pseudonym(key: &[u8], kind: &str, id: &str) -> String {
    use hmac::Mac as _;
    // HMAC accepts keys of any length; the release refuses keys under 16 bytes.
    let mut mac = hmac::Hmac::<sha2::Sha256>::new_from_slice(key)
        .unwrap_or_else(|_| unreachable!("HMAC takes keys of any length"));
    mac.update(kind.as_bytes());
    mac.update(&[0]);
    mac.update(id.as_bytes());
    let h = mac
        .finalize()
        .into_bytes()
        .iter()
        .fold(String::new(), |mut s, b| {
            use std::fmt::Write as _;
            let _ = write!(s, "{b:02x}");
            s
        });
    format!(
        "{}{}",
        if kind == "participant" { "p" } else { "s" },
        &h[..10]
    )
}

/// Replaces session and participant ids by pseudonyms and drops [`DROPPED_COLUMNS`].
pub(crate) fn pseudonymize(b: &RecordBatch, table: &str, key: &[u8]) -> Result<RecordBatch> {
    let mut fields = Vec::new();
    let mut columns: Vec<ArrayRef> = Vec::new();
    for (f, c) in b.schema().fields().iter().zip(b.columns()) {
        let name = f.name().as_str();
        if DROPPED_COLUMNS.contains(&name) {
            continue;
        }
        if name == "session" || name == "participant" {
            let s = c
                .as_any()
                .downcast_ref::<StringArray>()
                .ok_or_else(|| Error::Schema {
                    path: table.into(),
                    detail: format!("`{name}` is not a string column"),
                })?;
            columns.push(Arc::new(
                s.iter()
                    .map(|v| v.map(|v| pseudonym(key, name, v)))
                    .collect::<StringArray>(),
            ));
        } else {
            columns.push(c.clone());
        }
        fields.push(f.as_ref().clone());
    }
    RecordBatch::try_new(
        Arc::new(Schema::new_with_metadata(
            fields,
            b.schema().metadata().clone(),
        )),
        columns,
    )
    .map_err(arrow_err(Path::new(table)))
}

#[cfg(test)]
mod tests {
    #[test]
    fn pseudonyms_are_hmac_sha256() {
        // Python: hmac.new(key, b"participant\0P01", hashlib.sha256).hexdigest()[:10];
        // the old sha256(key ‖ …) scheme gave p3f81a7f78b.
        assert_eq!(
            super::pseudonym(b"0123456789abcdef0123", "participant", "P01"),
            "p0dd22cb373"
        );
    }
}
