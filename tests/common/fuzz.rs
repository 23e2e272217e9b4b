//! Mutation fuzzing of every reader of outside and store files: real inputs (a simulated
//! session's DOT CSV and MCAP, a generic CSV, our own and a foreign ELAN file, `TextGrid`
//! files in both formats, interval CSV and JSON lines, the store's session.json, sync.json,
//! imu.arrow, a truth file, a taxonomy, sensor maps, the intervals `narrate --intervals`
//! reads) are mutated — bytes flipped, tokens
//! that parsers trip on spliced in, ranges deleted or repeated, the file cut short — and
//! each reader must either parse the result or return an error naming the file. A panic
//! or a case that runs past [`HANG_S`] is a finding.
//!
//! Used by `tests/fuzz_readers.rs` (a few thousand cases in the suite) and
//! `benches/fuzz.rs` (`make bench-fuzz`: a million).
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report
#![allow(dead_code)]

use narrated_annotate::interchange::tiers::TierChoice;
use narrated_annotate::interchange::{ImportFormat, eaf, import, table, textgrid};
use narrated_dataset::rng::SplitMix64;
use narrated_dataset::{
    AnnotatedInterval, Interval, Narration, ReviewState, SensorMap, SessionDir, Taxonomy,
};
use narrated_ingest::formats::{dot_csv, generic_csv, mcap};
use narrated_model::narrator::given;
use narrated_model::segmenter::data::{Timeline, Timelines};
use narrated_model::tokenizer::tokens::TokensMeta;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Where the last caught panic happened.
static PANIC_AT: std::sync::Mutex<String> = std::sync::Mutex::new(String::new());

/// A case slower than this is reported as a hang.
pub const HANG_S: f64 = 5.0;

/// The readers under test.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reader {
    DotCsv,
    GenericCsv,
    Mcap,
    Eaf,
    TextGrid,
    IntervalCsv,
    IntervalJsonl,
    Truth,
    SessionJson,
    SyncJson,
    ImuArrow,
    Taxonomy,
    SensorMapCsv,
    SensorMapToml,
    GivenIntervals,
}

/// One real input and the reader it feeds.
pub struct Seed {
    pub reader: Reader,
    /// The file name the reader sees (errors must name it).
    pub name: String,
    pub bytes: Vec<u8>,
}

/// What a reader made of one input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    Parsed,
    Refused,
}

/// A finding: the reader, the mutated input, what went wrong.
#[derive(Debug)]
pub struct Finding {
    pub reader: Reader,
    pub input: Vec<u8>,
    pub problem: String,
}

const TOKENS: &[&[u8]] = &[
    b"\"",
    b"\"\"",
    b"\n",
    b"\r\n",
    b",",
    b";",
    b"\t",
    b"-",
    b"NaN",
    b"inf",
    b"-1",
    b"0",
    b"1e309",
    b"99999999999999999999",
    b"-0.0",
    b"&#0;",
    b"&#xD800;",
    b"&#99999999;",
    b"&amp",
    b"&bogus;",
    b"<",
    b">",
    b"]]>",
    b"<!--",
    b"{",
    b"}",
    b"[",
    b"]",
    b"\\",
    b"\\u0000",
    b"\0",
    b"\xff\xfe",
    b"\xef\xbb\xbf",
    b"\xc3",
    b"<exists>",
    b"\" \"",
    b"null",
    b"true",
    b"1970-01-01 00:00:00",
    b"#",
    b"!",
    b"=",
];

/// One to four random mutations of `seed`.
pub fn mutate(seed: &[u8], rng: &mut SplitMix64) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..=rng.below(4) {
        let at = rng.below(b.len() + 1);
        match rng.below(6) {
            0 if !b.is_empty() => {
                let i = at.min(b.len() - 1);
                b[i] = rng.next_u64() as u8;
            }
            1 => {
                let t = *rng.pick(TOKENS);
                b.splice(at..at, t.iter().copied());
            }
            2 => {
                let end = (at + 1 + rng.below(16)).min(b.len());
                b.drain(at.min(end)..end);
            }
            3 => {
                let end = (at + 1 + rng.below(64)).min(b.len());
                let piece = b[at.min(end)..end].to_vec();
                let to = rng.below(b.len() + 1);
                b.splice(to..to, piece);
            }
            4 => b.truncate(at),
            _ => {
                // A number replaced by another.
                if let Some(i) = (at..b.len()).find(|&i| b[i].is_ascii_digit()) {
                    let j = (i..b.len())
                        .find(|&j| !b[j].is_ascii_digit())
                        .unwrap_or(b.len());
                    let t = *rng.pick(&TOKENS[8..15]);
                    b.splice(i..j, t.iter().copied());
                }
            }
        }
    }
    b
}

/// A folder holding one session store entry and room for the mutated files.
pub struct Workspace {
    pub root: tempfile::TempDir,
    pub session: PathBuf,
    /// The session, opened once (the truth import maps through its `sync.json`).
    pub dir: SessionDir,
    /// The generic CSV seed's column mapping, parsed once.
    pub mapping: generic_csv::CsvMapping,
}

fn interval(id: u64, a: f64, b: f64, text: &str, class: &str) -> AnnotatedInterval {
    AnnotatedInterval {
        id,
        interval: Interval::from_secs(a, b),
        narrations: vec![Narration::expert(text, "ana")],
        root: Some(class.into()),
        class_key: Some(class.into()),
        class_override: false,
        review: ReviewState::None,
        note: None,
    }
}

const FOREIGN_EAF: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<ANNOTATION_DOCUMENT AUTHOR="lab" DATE="2026-01-01T00:00:00Z" FORMAT="3.0" VERSION="3.0">
<HEADER MEDIA_FILE="" TIME_UNITS="milliseconds"><MEDIA_DESCRIPTOR MEDIA_URL="file:///x.wav" MIME_TYPE="audio/x-wav" TIME_ORIGIN="500"/></HEADER>
<TIME_ORDER><TIME_SLOT TIME_SLOT_ID="ts1" TIME_VALUE="1000"/><TIME_SLOT TIME_SLOT_ID="ts2" TIME_VALUE="4200"/><TIME_SLOT TIME_SLOT_ID="ts3" TIME_VALUE="5000"/></TIME_ORDER>
<TIER LINGUISTIC_TYPE_REF="free" TIER_ID="expert-narration"><ANNOTATION><ALIGNABLE_ANNOTATION ANNOTATION_ID="a1" TIME_SLOT_REF1="ts1" TIME_SLOT_REF2="ts2"><ANNOTATION_VALUE>caf&#233; &amp; walking &quot;fast&quot;</ANNOTATION_VALUE></ALIGNABLE_ANNOTATION></ANNOTATION>
<ANNOTATION><ALIGNABLE_ANNOTATION ANNOTATION_ID="a2" TIME_SLOT_REF1="ts2" TIME_SLOT_REF2="ts3"><ANNOTATION_VALUE>sitting down</ANNOTATION_VALUE></ALIGNABLE_ANNOTATION></ANNOTATION></TIER>
<TIER LINGUISTIC_TYPE_REF="cls" PARENT_REF="expert-narration" TIER_ID="expert-class"><ANNOTATION><REF_ANNOTATION ANNOTATION_ID="a3" ANNOTATION_REF="a1"><ANNOTATION_VALUE>walk</ANNOTATION_VALUE></REF_ANNOTATION></ANNOTATION></TIER>
<LINGUISTIC_TYPE LINGUISTIC_TYPE_ID="free" TIME_ALIGNABLE="true"/><LINGUISTIC_TYPE CONTROLLED_VOCABULARY_REF="classes" LINGUISTIC_TYPE_ID="cls" TIME_ALIGNABLE="false"/>
<CONTROLLED_VOCABULARY CV_ID="classes"><CV_ENTRY_ML CVE_ID="c1"><CVE_VALUE LANG_REF="und">walk</CVE_VALUE></CV_ENTRY_ML></CONTROLLED_VOCABULARY>
</ANNOTATION_DOCUMENT>
"#;

const SHORT_TEXTGRID: &str = "File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n\n0\n4\n<exists>\n2\n\"IntervalTier\"\n\"narration\"\n0\n4\n2\n0\n2.5\n\"lifting a \"\"heavy\"\"\nbox\"\n2.5\n4\n\"\"\n\"TextTier\"\n\"events\"\n0\n4\n1\n3.25\n\"clap\"\n";

const GENERIC_CSV: &str = "# exported by lab tool, v2\n\"t, ms\",ax,ay,az,gx,gy,gz\n0,0.01,0.02,1.0,1.5,-2.0,0.1\n20,0.02,0.01,0.99,1.4,-2.1,0.2\n40,0.03,0.0,1.01,1.3,-2.2,0.3\n60,0.02,-0.01,1.0,1.2,-2.0,0.2\n80,0.01,0.0,0.98,1.1,-1.9,0.1\n";

const GENERIC_MAPPING: &str = "delimiter = \",\"\nheader_row = 2\ntime_column = \"t, ms\"\ntime_unit = \"ms\"\n[channels.acc]\ncolumns = [\"ax\", \"ay\", \"az\"]\nunit = \"g\"\n[channels.gyr]\ncolumns = [\"gx\", \"gy\", \"gz\"]\nunit = \"deg/s\"\n";

/// The first `rows` lines of a text file (whole lines).
fn head(bytes: &[u8], rows: usize) -> Vec<u8> {
    let end = bytes
        .iter()
        .enumerate()
        .filter(|(_, b)| **b == b'\n')
        .nth(rows)
        .map_or(bytes.len(), |(i, _)| i + 1);
    bytes[..end].to_vec()
}

/// Simulates a short session (DOT CSV and MCAP) and ingests its CSV: the raw folder, the
/// store entry and the MCAP file's bytes (removed from the raw folder before ingest).
fn simulated(root: &Path) -> (PathBuf, PathBuf, Vec<u8>) {
    use narrated_simulate::session::{Format, Options, simulate};
    let opts = Options {
        participants: 1,
        minutes: 0.5,
        seed: 11,
        positions: vec![
            narrated_dataset::BodyPosition::Pelvis,
            narrated_dataset::BodyPosition::WristRight,
        ],
        format: Format::Both,
        imperfections: narrated_simulate::imu::Imperfections::realistic(),
        fail_probability: 0.0,
        audio: false,
        video: false,
    };
    let raw = simulate(&opts, &root.join("raw"), &narrated_dataset::NoProgress)
        .unwrap()
        .remove(0);
    let mcap_file = walk(&raw, "mcap").remove(0);
    let mcap_bytes = fs_err::read(&mcap_file).unwrap();
    fs_err::remove_file(&mcap_file).unwrap();
    let (session, _) = narrated_ingest::ingest(
        &raw,
        &root.join("store"),
        &narrated_ingest::IngestOptions::default(),
    )
    .unwrap();
    (raw, session, mcap_bytes)
}

/// Simulates and ingests one short session and collects every seed from it.
pub fn seeds() -> (Workspace, Vec<Seed>) {
    let root = tempfile::tempdir().unwrap();
    let (raw, session, mcap_bytes) = simulated(root.path());
    let dir = SessionDir::open(&session).unwrap();
    let rows = vec![
        interval(1, 1.0, 4.0, "walks, then \"stops\"", "walk"),
        interval(2, 3.0, 6.5, "two\nlines", "sit"),
        interval(3, 7.0, 9.0, "drinks", "drink"),
    ];
    let taxonomy = Taxonomy::default_v1();
    let dot = walk(&raw, "csv")
        .into_iter()
        .find(|p| !p.ends_with("sensors.csv"))
        .unwrap();
    let mut out = vec![
        Seed {
            reader: Reader::DotCsv,
            name: "dot.csv".into(),
            bytes: head(&fs_err::read(&dot).unwrap(), 120),
        },
        Seed {
            reader: Reader::GenericCsv,
            name: "wrist.csv".into(),
            bytes: GENERIC_CSV.into(),
        },
        Seed {
            reader: Reader::Mcap,
            name: "imu.mcap".into(),
            bytes: mcap_bytes,
        },
        Seed {
            reader: Reader::Truth,
            name: "truth.json".into(),
            bytes: fs_err::read(raw.join("truth.json")).unwrap(),
        },
        Seed {
            reader: Reader::Taxonomy,
            name: "taxonomy.toml".into(),
            bytes: taxonomy.to_toml_string().into_bytes(),
        },
        Seed {
            reader: Reader::SensorMapCsv,
            name: "sensors.csv".into(),
            bytes: b"# lab A\ntag,position,mac\n\"DOT, spare\",head,\nB,chest,00:11\n".to_vec(),
        },
        Seed {
            reader: Reader::SensorMapToml,
            name: "sensors.toml".into(),
            bytes: fs_err::read(raw.join("sensors.toml")).unwrap(),
        },
    ];
    out.extend(interval_seeds(&rows, &taxonomy));
    let store_files = [
        (Reader::SessionJson, "session.json"),
        (Reader::SyncJson, "sync.json"),
        (Reader::ImuArrow, "imu.arrow"),
    ];
    out.extend(store_files.map(|(reader, name)| Seed {
        reader,
        name: name.into(),
        bytes: fs_err::read(dir.path().join(name)).unwrap(),
    }));
    let ws = Workspace {
        root,
        session,
        dir,
        mapping: toml::from_str(GENERIC_MAPPING).unwrap(),
    };
    (ws, out)
}

/// The interval files' seeds: ours and foreign ELAN and `TextGrid`, interval CSV and JSON
/// lines, and the timeline `narrate --intervals` reads, of `rows`.
fn interval_seeds(rows: &[AnnotatedInterval], taxonomy: &Taxonomy) -> Vec<Seed> {
    vec![
        Seed {
            reader: Reader::Eaf,
            name: "own.eaf".into(),
            bytes: eaf::write(rows, taxonomy, "ana", &[]).into_bytes(),
        },
        Seed {
            reader: Reader::Eaf,
            name: "foreign.eaf".into(),
            bytes: FOREIGN_EAF.into(),
        },
        Seed {
            reader: Reader::TextGrid,
            name: "long.TextGrid".into(),
            bytes: textgrid::write(rows, 10.0).into_bytes(),
        },
        Seed {
            reader: Reader::TextGrid,
            name: "short.TextGrid".into(),
            bytes: SHORT_TEXTGRID.into(),
        },
        Seed {
            reader: Reader::IntervalCsv,
            name: "intervals.csv".into(),
            bytes: table::write_csv(rows).into_bytes(),
        },
        Seed {
            reader: Reader::IntervalJsonl,
            name: "intervals.jsonl".into(),
            bytes: table::write_jsonl(rows).into_bytes(),
        },
        Seed {
            reader: Reader::GivenIntervals,
            name: "given.jsonl".into(),
            bytes: table::write_timeline("S", rows).into_bytes(),
        },
    ]
}

fn walk(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in fs_err::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p, ext));
        } else if p.extension().is_some_and(|x| x == ext) {
            out.push(p);
        }
    }
    out.sort();
    out
}

/// The token timelines `narrate --intervals` checks a file against: session `S`, ten 2 s
/// chunks from its clock's zero.
fn given_timelines() -> Timelines {
    Timelines {
        meta: TokensMeta {
            codebook: 16,
            chunk_s: 2.0,
            ..TokensMeta::default()
        },
        sessions: vec![Timeline {
            session: "S".into(),
            participant: "P01".into(),
            origin_ns: 0,
            chunks: 10,
            tracks: Vec::new(),
            events: Vec::new(),
        }],
        classes: Vec::new(),
    }
}

/// Runs one reader on `bytes` (written where the reader expects its file).
fn read(ws: &Workspace, seed: &Seed, bytes: &[u8]) -> Result<(), String> {
    let case = ws.root.path().join("case");
    let path = case.join(&seed.name);
    let write = |p: &Path| fs_err::write(p, bytes).unwrap();
    let named = |e: String, p: &Path| {
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if e.contains(&name) {
            Err(String::new())
        } else {
            Err(format!("error does not name {name}: {e}"))
        }
    };
    #[rustfmt::skip]
    let r = match seed.reader {
        Reader::DotCsv => { write(&path); dot_csv::read(&path).map(drop).map_err(|e| e.to_string()) }
        Reader::GenericCsv => {
            write(&path);
            generic_csv::read(&path, &ws.mapping).map(drop).map_err(|e| e.to_string())
        }
        Reader::Mcap => { write(&path); mcap::read(&path).map(drop).map_err(|e| e.to_string()) }
        Reader::Eaf | Reader::TextGrid | Reader::IntervalCsv | Reader::IntervalJsonl | Reader::Truth => {
            write(&path);
            let format = match seed.reader {
                Reader::Eaf => ImportFormat::Eaf,
                Reader::TextGrid => ImportFormat::TextGrid,
                Reader::IntervalCsv => ImportFormat::Csv,
                Reader::IntervalJsonl => ImportFormat::JsonLines,
                _ => ImportFormat::Truth,
            };
            import(&path, format, &ws.dir, "ana", &TierChoice::default()).map(drop).map_err(|e| e.to_string())
        }
        Reader::SessionJson | Reader::SyncJson | Reader::ImuArrow => {
            // The copy of the session (see `prepare`) with the one file replaced, then
            // restored.
            let s = case.join("S");
            let p = s.join(&seed.name);
            let original = ws.session.join(&seed.name);
            let _restore = Restore(&original, p.clone());
            write(&p);
            let r = SessionDir::open(&s).and_then(|d| {
                d.read_imu()?;
                d.read_sync().map(drop)
            });
            return match r { Ok(()) => Ok(()), Err(e) => named(e.to_string(), &p) };
        }
        Reader::Taxonomy => {
            write(&path);
            Taxonomy::load(&path).map(drop).map_err(|e| e.to_string())
        }
        Reader::SensorMapCsv | Reader::SensorMapToml => {
            write(&path);
            SensorMap::load(&path).map(drop).map_err(|e| e.to_string())
        }
        Reader::GivenIntervals => {
            write(&path);
            given::read(&path, &given_timelines()).map(drop).map_err(|e| e.to_string())
        }
    };
    match r {
        Ok(()) => Ok(()),
        Err(e) => named(e, &path),
    }
}

/// The seeds' own readings: every one must parse (a reader that refuses its real input
/// tests nothing). Returns the refusals.
pub fn unmutated(ws: &Workspace, seeds: &[Seed]) -> Vec<(String, String)> {
    prepare(ws);
    seeds
        .iter()
        .filter_map(|s| read(ws, s, &s.bytes).err().map(|e| (s.name.clone(), e)))
        .collect()
}

/// Copies a store file back over its mutated copy when dropped, so that a reader that
/// panics does not leave the next case a mutated session.
struct Restore<'a>(&'a Path, PathBuf);

impl Drop for Restore<'_> {
    fn drop(&mut self) {
        let _ = fs_err::copy(self.0, &self.1);
    }
}

/// Prepares the case folder (once per run).
pub fn prepare(ws: &Workspace) {
    let s = ws.root.path().join("case/S");
    fs_err::create_dir_all(&s).unwrap();
    for f in ["session.json", "sync.json", "imu.arrow"] {
        fs_err::copy(ws.session.join(f), s.join(f)).unwrap();
    }
}

/// Runs `cases` mutations of every seed, round robin; returns outcome counts per reader
/// and the findings.
pub fn run(
    ws: &Workspace,
    seeds: &[Seed],
    cases: usize,
    rng_seed: u64,
) -> (Vec<(Reader, usize, usize)>, Vec<Finding>) {
    prepare(ws);
    let mut rng = SplitMix64::new(rng_seed);
    let mut counts: Vec<(Reader, usize, usize)> = seeds.iter().map(|s| (s.reader, 0, 0)).collect();
    let mut findings = Vec::new();
    let previous = std::panic::take_hook();
    // Quiet, but keep where it happened: the finding names the panicking line.
    std::panic::set_hook(Box::new(|info| {
        if let Some(l) = info.location() {
            *PANIC_AT.lock().unwrap() = format!("{}:{}", l.file(), l.line());
        }
    }));
    for k in 0..cases {
        let i = k % seeds.len();
        let input = mutate(&seeds[i].bytes, &mut rng);
        let t0 = Instant::now();
        let r =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| read(ws, &seeds[i], &input)));
        let slow = t0.elapsed() > Duration::from_secs_f64(HANG_S);
        match r {
            Ok(Ok(())) => counts[i].1 += 1,
            Ok(Err(e)) if e.is_empty() => counts[i].2 += 1,
            Ok(Err(e)) => findings.push(Finding {
                reader: seeds[i].reader,
                input: input.clone(),
                problem: e,
            }),
            Err(p) => findings.push(Finding {
                reader: seeds[i].reader,
                input: input.clone(),
                problem: format!(
                    "panic at {}: {}",
                    PANIC_AT.lock().unwrap(),
                    p.downcast_ref::<String>()
                        .cloned()
                        .or_else(|| p.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                        .unwrap_or_default()
                ),
            }),
        }
        if slow {
            findings.push(Finding {
                reader: seeds[i].reader,
                input,
                problem: format!("took {:.1} s", t0.elapsed().as_secs_f64()),
            });
        }
    }
    std::panic::set_hook(previous);
    (counts, findings)
}
