//! `croissant.json`: the release described in Croissant 1.0 (the `MLCommons` JSON-LD dataset
//! format, read by `mlcroissant`, TFDS, Hugging Face and Kaggle), with the Responsible-AI
//! extension's fields.
//!
//! One `cr:FileObject` per file with its sha256 (Parquet tables, split files, and in a
//! private build the media); one `cr:RecordSet` per table whose fields follow the Arrow
//! schema (`repeated` for lists; a list of structs becomes a repeated field with
//! sub-fields), each extracting its column from the table's Parquet file.

use super::ReleaseReport;
use arrow_schema::{DataType, Field, Schema};
use serde_json::{Value, json};
use std::fmt::Write as _;

/// A file of the release and its checksum.
pub(crate) struct Described<'a> {
    /// Path relative to the release root.
    pub path: &'a str,
    /// Its sha256.
    pub sha256: &'a str,
    /// MIME type.
    pub format: &'a str,
}

/// A released table: name, Parquet file, schema.
pub(crate) struct TableDoc<'a> {
    pub name: &'a str,
    pub file: &'a str,
    pub schema: &'a Schema,
}

fn context() -> Value {
    json!({
        "@language": "en",
        "@vocab": "https://schema.org/",
        "citeAs": "cr:citeAs",
        "column": "cr:column",
        "conformsTo": "dct:conformsTo",
        "cr": "http://mlcommons.org/croissant/",
        "rai": "http://mlcommons.org/croissant/RAI/",
        "data": {"@id": "cr:data", "@type": "@json"},
        "dataType": {"@id": "cr:dataType", "@type": "@vocab"},
        "dct": "http://purl.org/dc/terms/",
        "equivalentProperty": "cr:equivalentProperty",
        "examples": {"@id": "cr:examples", "@type": "@json"},
        "extract": "cr:extract",
        "field": "cr:field",
        "fileProperty": "cr:fileProperty",
        "fileObject": "cr:fileObject",
        "fileSet": "cr:fileSet",
        "format": "cr:format",
        "includes": "cr:includes",
        "isLiveDataset": "cr:isLiveDataset",
        "jsonPath": "cr:jsonPath",
        "key": "cr:key",
        "md5": "cr:md5",
        "parentField": "cr:parentField",
        "path": "cr:path",
        "recordSet": "cr:recordSet",
        "references": "cr:references",
        "regex": "cr:regex",
        "repeated": "cr:repeated",
        "replace": "cr:replace",
        "samplingRate": "cr:samplingRate",
        "sc": "https://schema.org/",
        "separator": "cr:separator",
        "source": "cr:source",
        "subField": "cr:subField",
        "transform": "cr:transform"
    })
}

/// The schema.org type of a scalar Arrow type.
fn scalar_type(t: &DataType) -> &'static str {
    match t {
        DataType::Boolean => "sc:Boolean",
        DataType::Int8
        | DataType::Int16
        | DataType::Int32
        | DataType::Int64
        | DataType::UInt8
        | DataType::UInt16
        | DataType::UInt32
        | DataType::UInt64 => "sc:Integer",
        DataType::Float16 | DataType::Float32 | DataType::Float64 => "sc:Float",
        _ => "sc:Text",
    }
}

fn describe(f: &Field) -> String {
    let mut d = format!("`{}`", f.name());
    if let Some(u) = f.metadata().get(narrated_dataset::schema::META_UNIT) {
        let _ = write!(d, ", unit {u}");
    }
    if let Some(fr) = f.metadata().get(narrated_dataset::schema::META_FRAME) {
        let _ = write!(d, ", frame {fr}");
    }
    if f.is_nullable() {
        d.push_str(", may be null");
    }
    d
}

fn field(record_set: &str, file: &str, f: &Field) -> Value {
    let id = format!("{record_set}/{}", f.name());
    let source = json!({"fileObject": {"@id": file}, "extract": {"column": f.name()}});
    match f.data_type() {
        DataType::List(item) => match item.data_type() {
            DataType::Struct(children) => json!({
                "@type": "cr:Field", "@id": id, "name": f.name(),
                "description": describe(f), "repeated": true,
                "subField": children.iter().map(|c| json!({
                    "@type": "cr:Field", "@id": format!("{id}/{}", c.name()), "name": c.name(),
                    "description": describe(c), "dataType": scalar_type(c.data_type()),
                    "source": {"fileObject": {"@id": file}, "extract": {"column": f.name()},
                               "transform": {"jsonPath": c.name()}},
                })).collect::<Vec<_>>(),
            }),
            other => json!({
                "@type": "cr:Field", "@id": id, "name": f.name(), "description": describe(f),
                "dataType": scalar_type(other), "repeated": true, "source": source,
            }),
        },
        t => json!({
            "@type": "cr:Field", "@id": id, "name": f.name(), "description": describe(f),
            "dataType": scalar_type(t), "source": source,
        }),
    }
}

/// The Croissant document.
pub(crate) fn document(
    report: &ReleaseReport,
    tables: &[TableDoc<'_>],
    files: &[Described<'_>],
    taxonomy_version: &str,
) -> Value {
    let distribution: Vec<Value> = files
        .iter()
        .map(|f| {
            json!({
                "@type": "cr:FileObject", "@id": f.path, "name": f.path,
                "contentUrl": f.path, "encodingFormat": f.format, "sha256": f.sha256,
            })
        })
        .collect();
    let record_sets: Vec<Value> = tables
        .iter()
        .map(|t| {
            json!({
                "@type": "cr:RecordSet", "@id": t.name, "name": t.name,
                "description": format!("The `{}` table (data/{}/).", t.name, t.name),
                "field": t.schema.fields().iter().map(|f| field(t.name, t.file, f)).collect::<Vec<_>>(),
            })
        })
        .collect();
    let privacy = if report.private {
        "PRIVATE BUILD: contains raw audio and video of participants; for the lab and its ethics-approved collaborators only, never for public distribution. Participant and session identifiers are keyed pseudonyms; participants who withdrew consent are absent."
    } else {
        "Participant and session identifiers are keyed pseudonyms (the key stays with the lab). Participants who withdrew consent appear in no file; transcripts of spoken self-narration are included only where consent allows; raw audio and video are not included; provenance paths are removed."
    };
    json!({
        "@context": context(),
        "@type": "sc:Dataset",
        "conformsTo": "http://mlcommons.org/croissant/1.0",
        "name": "ActivityNarrated",
        "description": "Dense sensor-signal captioning data: synchronized body-worn IMU streams (30 Hz; acceleration, free acceleration, gyroscope, orientation) with time intervals, open-vocabulary narrations and the classes of a movement taxonomy.",
        "version": report.version,
        "datePublished": report.date,
        "license": "other",
        "url": "README.md",
        "citeAs": "Ray et al., ActivityNarrated: An Open-Ended Dense Signal Captioning Method for Wearable Sensor-based Human Activity Understanding.",
        "keywords": ["human activity recognition", "IMU", "dense captioning", "wearables"],
        "rai:dataCollection": "Participants wore up to 15 IMUs (Movella DOT class, about 30 Hz) and acted semi-naturalistically without a shared script, narrating what they did; a camera and an audio recorder ran alongside. Sessions begin and end with a double clap and a jump, from which every stream's clock is synchronized.",
        "rai:dataCollectionType": "Sensor recordings of consenting participants",
        "rai:dataPreprocessingProtocol": "Per-stream clock models fitted from the sync gestures; resampling onto a common 30 Hz session grid; gyroscopes in rad/s; gaps longer than the limit masked (validity columns), never interpolated.",
        "rai:dataAnnotationProtocol": format!("Experts mark time intervals over the synchronized signals and write one or more free-text narrations per interval; each interval is mapped to a class of the taxonomy (version {taxonomy_version}) by the head verb's lemma and a synonym table, with `other` intervals reviewed. Participant self-narration (transcribed) and automatic weak labels are kept as separate, lower-confidence sources."),
        "rai:dataAnnotationPlatform": "narrated (terminal annotation UI and interchange with ELAN EAF / Praat TextGrid)",
        "rai:personalSensitiveInformation": format!("{privacy} Pseudonym scheme: {}.", super::privacy::PSEUDONYM_SCHEME),
        "rai:dataLimitations": "Semi-naturalistic indoor sessions of a small cohort; sensor placement, firmware and clocks vary; some sensors fail or drop packets (see validity columns); narrations are open-vocabulary and uneven in detail; the closed-set taxonomy is a diagnostic, not the primary target.",
        "rai:dataUseCases": "Temporal localization, dense captioning, sensor-language retrieval, closed-set diagnostics, held-out activity generalization and timeline QA under the cross-subject, cross-position and missing-sensor protocols in splits/.",
        "rai:dataBiases": "Activities and their wording reflect the participants recruited and the home-like settings used.",
        "distribution": distribution,
        "recordSet": record_sets,
    })
}
