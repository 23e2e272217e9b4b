//! `narrated man`: man pages from the command definitions.

use crate::output::Output;
use clap::{Args, CommandFactory as _};
use std::path::PathBuf;

/// Write man pages: narrated.1 and one page per command (narrated-ingest.1, …).
///
/// Without --out, prints narrated.1 to stdout.
///
/// Examples:
///   narrated man --out ~/.local/share/man/man1/
///   narrated man | man -l -
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct ManArgs {
    /// Folder to write every page into (created if missing).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

impl ManArgs {
    pub fn run(&self, out: &Output) -> anyhow::Result<()> {
        let cmd = crate::cli::Cli::command();
        let Some(dir) = &self.out else {
            let mut buf = Vec::new();
            clap_mangen::Man::new(cmd).render(&mut buf)?;
            out.raw(&buf)?;
            return Ok(());
        };
        fs_err::create_dir_all(dir)?;
        let mut pages = vec![("narrated".to_owned(), cmd.clone())];
        pages.extend(cmd.get_subcommands().map(|s| {
            let name = format!("narrated-{}", s.get_name());
            (name.clone(), s.clone().name(name))
        }));
        for (name, page) in pages {
            let mut buf = Vec::new();
            clap_mangen::Man::new(page).render(&mut buf)?;
            let path = dir.join(format!("{name}.1"));
            narrated_dataset::write_atomic(&path, &buf)?;
            out.line(&path.display().to_string())?;
        }
        Ok(())
    }
}
