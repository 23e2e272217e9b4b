//! Writing results to stdout: plain text for people, JSON for programs.

use crate::cli::Color;
use std::io::{IsTerminal as _, Write as _};

pub struct Output {
    color: bool,
}

impl Output {
    pub fn new(color: Color) -> Self {
        Self {
            color: color.enabled(std::io::stdout().is_terminal()),
        }
    }

    /// Prints a line (propagating broken pipes so `main` can exit quietly).
    #[allow(clippy::unused_self)] // a method, so every write goes through the one sink
    pub fn line(&self, text: &str) -> anyhow::Result<()> {
        let mut out = std::io::stdout().lock();
        writeln!(out, "{text}")?;
        Ok(())
    }

    /// Writes bytes as they are (a generated script or page).
    #[allow(clippy::unused_self)] // a method, so every write goes through the one sink
    pub fn raw(&self, bytes: &[u8]) -> anyhow::Result<()> {
        let mut out = std::io::stdout().lock();
        out.write_all(bytes)?;
        out.flush()?;
        Ok(())
    }

    /// A heading, bold when colour is on.
    pub fn heading(&self, text: &str) -> anyhow::Result<()> {
        if self.color {
            self.line(&format!("\x1b[1m{text}\x1b[0m"))
        } else {
            self.line(text)
        }
    }

    /// Pretty JSON of `value`.
    pub fn json(&self, value: &impl serde::Serialize) -> anyhow::Result<()> {
        self.line(&serde_json::to_string_pretty(value)?)
    }
}

/// Formats an optional fraction as a percentage with two decimals (`n/a` when undefined).
pub fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "n/a".to_owned(), |v| format!("{:.2}", 100.0 * v))
}

/// Formats an optional value on its natural scale with four decimals.
pub fn num(v: Option<f64>) -> String {
    v.map_or_else(|| "n/a".to_owned(), |v| format!("{v:.4}"))
}
