//! indicatif progress bars behind the libraries' `Progress` trait; hidden when stderr is
//! not a terminal (CI logs, pipes) or with `--quiet`.

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use narrated_dataset::Progress;
use std::io::IsTerminal as _;
use std::sync::Mutex;

pub struct Bars {
    visible: bool,
    bar: Mutex<Option<ProgressBar>>,
    /// Set for bars drawn together, one above the other (a grid and its current cell).
    multi: Option<MultiProgress>,
}

impl Bars {
    pub fn new(quiet: bool) -> Self {
        Self {
            visible: !quiet && std::io::stderr().is_terminal(),
            bar: Mutex::new(None),
            multi: None,
        }
    }

    /// Two bars drawn together: the outer (a grid's cells) above the inner (one cell).
    pub fn pair(quiet: bool) -> (Self, Self) {
        let multi = MultiProgress::new();
        let one = || Self {
            multi: Some(multi.clone()),
            ..Self::new(quiet)
        };
        (one(), one())
    }
}

impl Progress for Bars {
    fn start(&self, label: &str, total: Option<u64>) {
        let bar = match total {
            Some(n) => ProgressBar::new(n),
            None => ProgressBar::new_spinner(),
        };
        if let (true, Some(multi)) = (self.visible, &self.multi) {
            let bar = multi.add(bar.clone());
            bar.tick();
        } else if self.visible {
            bar.set_draw_target(ProgressDrawTarget::stderr());
        } else {
            bar.set_draw_target(ProgressDrawTarget::hidden());
        }
        if let Ok(style) = ProgressStyle::with_template("{msg:>12} [{bar:30}] {pos}/{len} ({eta})")
        {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_message(label.to_owned());
        if let Ok(mut slot) = self.bar.lock() {
            *slot = Some(bar);
        }
    }

    fn advance(&self, n: u64) {
        if let Ok(slot) = self.bar.lock()
            && let Some(bar) = slot.as_ref()
        {
            bar.inc(n);
        }
    }

    fn finish(&self) {
        if let Ok(mut slot) = self.bar.lock()
            && let Some(bar) = slot.take()
        {
            bar.finish_and_clear();
        }
    }
}
