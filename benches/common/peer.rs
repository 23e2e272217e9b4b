//! Running a benchmark's PyTorch peer with the reference venv's Python (`make test-deps`
//! creates it; `NARRATED_REF_VENV` names another).

use std::process::Command;

/// Runs `benches/SCRIPT ARGS…`; its stdout as JSON, or `None` (with the peer's stderr
/// printed) when it cannot run.
pub fn run(script: &str, args: &[&str]) -> Option<serde_json::Value> {
    let venv = std::env::var("NARRATED_REF_VENV").unwrap_or_else(|_| {
        format!(
            "{}/.cache/narrated/ref-venv",
            std::env::var("HOME").unwrap_or_default()
        )
    });
    let path = format!("{}/benches/{script}", env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(format!("{venv}/bin/python"))
        .arg(path)
        .args(args)
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!("peer failed: {}", String::from_utf8_lossy(&out.stderr));
        return None;
    }
    serde_json::from_slice(&out.stdout).ok()
}

/// Mean wall time of one call of `step`, ms: three untimed warm-up calls, then `steps`
/// timed ones — how every benchmark here times a training step on both sides.
pub fn mean_step_ms(steps: usize, mut step: impl FnMut()) -> f64 {
    for _ in 0..3 {
        step();
    }
    let t0 = std::time::Instant::now();
    for _ in 0..steps {
        step();
    }
    t0.elapsed().as_secs_f64() / steps as f64 * 1e3
}
