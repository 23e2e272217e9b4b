//! `narrated completions`: shell completions from the command definitions.

use crate::output::Output;
use clap::{Args, CommandFactory as _};
use clap_complete::Shell;

/// Print a shell completion script for narrated.
///
/// Examples:
///   narrated completions bash > ~/.local/share/bash-completion/completions/narrated
///   narrated completions zsh > "${fpath[1]}/_narrated"
///   narrated completions fish > ~/.config/fish/completions/narrated.fish
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct CompletionsArgs {
    /// The shell.
    #[arg(value_enum)]
    shell: Shell,
}

impl CompletionsArgs {
    pub fn run(&self, out: &Output) -> anyhow::Result<()> {
        let mut cmd = crate::cli::Cli::command();
        let mut buf = Vec::new();
        clap_complete::generate(self.shell, &mut cmd, "narrated", &mut buf);
        out.raw(&buf)?;
        Ok(())
    }
}
