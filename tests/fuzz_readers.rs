//! Every reader of outside and store files against mutated real inputs (see
//! `tests/common/fuzz.rs`): a few thousand cases here, a million in `make bench-fuzz`.

#[path = "common/fuzz.rs"]
mod fuzz;

#[test]
fn mutated_inputs_parse_or_are_refused_naming_the_file() {
    let (ws, seeds) = fuzz::seeds();
    // Every seed itself parses: a reader that refuses its own real input tests nothing.
    let refused = fuzz::unmutated(&ws, &seeds);
    assert!(refused.is_empty(), "{refused:?}");
    let cases = 4000;
    let (counts, findings) = fuzz::run(&ws, &seeds, cases, 2026);
    // Kept for replay (`narrated ingest` on a folder holding the file, say).
    let dump = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-findings");
    for (i, f) in findings.iter().enumerate() {
        fs_err::create_dir_all(&dump).unwrap();
        fs_err::write(dump.join(format!("{i:04}-{:?}.bin", f.reader)), &f.input).unwrap();
    }
    for f in findings.iter().take(5) {
        eprintln!(
            "{:?}: {}\n--- input ---\n{}",
            f.reader,
            f.problem,
            String::from_utf8_lossy(&f.input[..f.input.len().min(2000)])
        );
    }
    assert!(
        findings.is_empty(),
        "{} findings in {cases} cases",
        findings.len()
    );
    // Mutations that keep a file readable and ones that break it both occur for every
    // reader (a reader that refuses everything, or accepts everything, is not tested).
    for (reader, parsed, refused) in &counts {
        assert!(
            *refused > 0,
            "{reader:?}: nothing refused ({parsed} parsed)"
        );
    }
    let parsed: usize = counts.iter().map(|c| c.1).sum();
    assert!(parsed > cases / 10, "{counts:?}");
}
