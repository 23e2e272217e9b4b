//! Flags over configuration defaults: a flag the user did not give is `None`, and the
//! library's `Default` of its configuration decides — so every default lives in one
//! place (the library), the help shows it, and presets (`--quick`) sit between the
//! defaults and the flags given explicitly.

use std::fmt::Display;

/// Help text ending in the default the configuration gives, as clap shows its own.
#[must_use]
pub fn help(text: &str, default: impl Display) -> String {
    format!("{text} [default: {default}]")
}

/// Overrides `slot` with the flag's value when the flag was given.
pub fn set<T>(slot: &mut T, flag: Option<T>) {
    if let Some(v) = flag {
        *slot = v;
    }
}
