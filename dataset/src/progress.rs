//! Progress reporting without a terminal dependency.
//!
//! Libraries call a [`Progress`]; the binary implements it with indicatif bars (hidden
//! when stderr is not a terminal), tests pass [`NoProgress`].

/// Receives progress of long-running library work.
pub trait Progress: Send + Sync {
    /// A new phase starts; `total` units are expected when known.
    fn start(&self, label: &str, total: Option<u64>);
    /// `n` more units are done.
    fn advance(&self, n: u64);
    /// The current phase is done.
    fn finish(&self);
}

/// Discards all progress.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn start(&self, _label: &str, _total: Option<u64>) {}
    fn advance(&self, _n: u64) {}
    fn finish(&self) {}
}
