//! `narrated`: the ActivityNarrated tool chain's one binary.

// Doc comments of the command structs are the CLI's help text, printed verbatim:
// Markdown backticks would show up in `--help`.
#![allow(clippy::doc_markdown)]

mod cli;
mod commands;
mod input;
mod logging;
mod output;
mod progress;
mod settings;

use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = <cli::Cli as clap::Parser>::parse();
    logging::init(&cli.global);
    match cli.run() {
        Ok(code) => code,
        Err(err) => {
            // A closed pipe (`narrated ... | head`) is not an error.
            if err.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
            }) {
                return ExitCode::SUCCESS;
            }
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
