//! `make bench-fuzz` — a million mutated inputs across every reader of outside and store
//! files (the harness of `tests/common/fuzz.rs`; the suite runs 4,000 of them).
//!
//! ```sh
//! cargo bench --bench fuzz --profile dev -- [--cases 1000000] [--seed 7] [--only Mcap,Eaf]
//! ```
//! Prints per reader how many mutated inputs parsed and how many were refused (with an
//! error naming the file), then every finding: a panic, an error that does not name its
//! file, or a case slower than `HANG_S`. Findings are written to `target/fuzz-findings/`
//! for replay, and the bench exits 1 when there are any.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a bench: a panic is the report

#[path = "../tests/common/fuzz.rs"]
mod fuzz;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--list") {
        return; // nextest lists every target; nothing to list here
    }
    let value = |flag: &str, default: u64| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .map_or(default, |v| v.parse().unwrap())
    };
    let (cases, seed) = (value("--cases", 1_000_000) as usize, value("--seed", 7));
    let (ws, mut seeds) = fuzz::seeds();
    if let Some(only) = args
        .iter()
        .position(|a| a == "--only")
        .and_then(|i| args.get(i + 1))
    {
        seeds.retain(|s| only.split(',').any(|r| format!("{:?}", s.reader) == r));
    }
    let refused = fuzz::unmutated(&ws, &seeds);
    assert!(refused.is_empty(), "seeds refused: {refused:?}");
    let t0 = std::time::Instant::now();
    // In chunks, so that progress shows and memory stays flat.
    let chunk = 50_000.min(cases.max(1));
    let mut totals: Vec<(fuzz::Reader, String, usize, usize)> = seeds
        .iter()
        .map(|s| (s.reader, s.name.clone(), 0, 0))
        .collect();
    let mut findings = Vec::new();
    let mut done = 0;
    while done < cases {
        let n = chunk.min(cases - done);
        let (counts, f) = fuzz::run(&ws, &seeds, n, seed.wrapping_add(done as u64));
        for (t, c) in totals.iter_mut().zip(&counts) {
            t.2 += c.1;
            t.3 += c.2;
        }
        findings.extend(f);
        done += n;
        eprintln!(
            "{done} cases, {} findings, {:.0} s",
            findings.len(),
            t0.elapsed().as_secs_f64()
        );
    }
    println!("| reader | seed file | parsed | refused (file named) |\n|---|---|---|---|");
    for (reader, name, parsed, refused) in &totals {
        println!("| {reader:?} | {name} | {parsed} | {refused} |");
    }
    println!(
        "\n{cases} cases in {:.0} s, {} findings",
        t0.elapsed().as_secs_f64(),
        findings.len()
    );
    if !findings.is_empty() {
        let dir = std::path::Path::new("target/fuzz-findings");
        fs_err::create_dir_all(dir).unwrap();
        for (i, f) in findings.iter().enumerate() {
            println!("- {:?}: {}", f.reader, f.problem);
            fs_err::write(dir.join(format!("{i:04}-{:?}.bin", f.reader)), &f.input).unwrap();
        }
        std::process::exit(1);
    }
}
