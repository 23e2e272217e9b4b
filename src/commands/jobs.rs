//! Cells of a grid trained side by side, each in a child process of this binary:
//! `narrated benchmark --jobs N`, `narrated train segmenter-ablation --jobs N` and
//! `narrated train narrator-ablation --jobs N`. Each child is the same command with
//! `--cell NAME`, which trains that one cell to its report and writes no table; the
//! parent then runs the grid as usual and reads every finished cell back.
//!
//! Processes rather than threads: libtorch's random generator (initialization, dropout)
//! is process-global, so cells trained side by side in one process would draw from it in
//! an order the scheduler decides, and a cell's bytes would stop depending on its seed
//! alone. In its own process a cell is trained exactly as the sequential grid trains it.

use narrated_dataset::Progress;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// Trains the `pending` cells `n` at a time, each in a child process of this binary run
/// with this command's arguments and `--cell NAME`, its stderr in `logs/<cell>.log`
/// (`what` names them on the progress bar). The first failure stops new starts, lets the
/// running ones finish (they resume anyway) and is reported with its log.
///
/// # Errors
/// Spawning a child, writing a log, or a cell that failed.
pub fn in_processes(
    pending: Vec<String>,
    logs: &Path,
    n: usize,
    what: &str,
    bar: &dyn Progress,
) -> anyhow::Result<()> {
    if pending.is_empty() {
        return Ok(());
    }
    fs_err::create_dir_all(logs)?;
    let args = child_args(std::env::args().skip(1).collect(), n);
    let exe = std::env::current_exe()?;
    bar.start(
        &format!("{what}, {n} at a time"),
        Some(pending.len() as u64),
    );
    let mut queue = pending.into_iter();
    let mut running: Vec<(String, PathBuf, Child)> = Vec::new();
    let mut failed: Option<(String, PathBuf)> = None;
    loop {
        while running.len() < n && failed.is_none() {
            let Some(name) = queue.next() else { break };
            let log = logs.join(format!(
                "{}.log",
                Path::new(&name)
                    .file_name()
                    .unwrap_or_default()
                    .to_string_lossy()
            ));
            let child = Command::new(&exe)
                .args(&args)
                .args(["--cell", &name])
                .stdout(Stdio::null())
                .stderr(fs_err::File::create(&log)?.into_parts().0)
                .spawn()?;
            running.push((name, log, child));
        }
        if running.is_empty() {
            break;
        }
        let mut i = 0;
        while i < running.len() {
            if let Some(status) = running[i].2.try_wait()? {
                let (name, log, _) = running.swap_remove(i);
                if !status.success() && failed.is_none() {
                    failed = Some((name, log));
                }
                bar.advance(1);
            } else {
                i += 1;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    bar.finish();
    if let Some((name, log)) = failed {
        let text = fs_err::read_to_string(&log).unwrap_or_default();
        anyhow::bail!(
            "cell {name} failed ({}):\n{}",
            log.display(),
            text.trim_end()
        );
    }
    Ok(())
}

/// This command's arguments for a child: without `--jobs`, quiet (so not verbose), and on
/// cores / `n` threads unless `--threads` was given.
fn child_args(args: Vec<String>, n: usize) -> Vec<String> {
    let mut out = Vec::with_capacity(args.len() + 3);
    let mut it = args.into_iter();
    while let Some(a) = it.next() {
        let verbose = a == "--verbose"
            || a.strip_prefix('-')
                .is_some_and(|r| !r.is_empty() && r.chars().all(|c| c == 'v'));
        if a == "--jobs" {
            it.next();
        } else if !a.starts_with("--jobs=") && !verbose {
            out.push(a);
        }
    }
    if !out.iter().any(|a| a == "-q" || a == "--quiet") {
        out.insert(0, "-q".into());
    }
    if !out
        .iter()
        .any(|a| a == "--threads" || a.starts_with("--threads="))
    {
        let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
        out.extend(["--threads".into(), (cores / n).max(1).to_string()]);
    }
    out
}
