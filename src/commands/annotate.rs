//! `narrated annotate`: edit a session's intervals, every edit journaled before it is
//! acknowledged.

use crate::output::Output;
use crate::settings::Settings;
use clap::Args;
use narrated_annotate::editor::{Editor, script};
use std::io::{BufRead as _, Write as _};
use std::path::PathBuf;
use std::process::ExitCode;

/// Edit a session's annotated intervals with the crash-safe editor.
///
/// Every edit is appended to annotations/journal.jsonl and fsync'd before it is
/// acknowledged; on open the journal is replayed over annotations/intervals.arrow, so a
/// kill -9 at any moment loses no acknowledged edit. `save` writes the snapshot
/// atomically and compacts the journal. A lock file (annotations/.lock) keeps a second
/// editor out; locks of dead processes are taken over. Each edit records the annotator
/// and the time.
///
/// Without --script the terminal UI opens: signals (acceleration magnitude per position,
/// min/max summaries), the expert / speech / weak-label tiers, the selected interval, and
/// a status line; `?` lists the keys (n new, e narrate, a paraphrase, c class picker, [ ]
/// boundaries, s split, m merge, u undo, ^R redo, w write snapshot, q quit).
///
/// --script runs the headless command language (one edit per line, `ok SEQ` printed
/// after each is on disk): create START END, delete ID, bounds ID START END,
/// narrate ID INDEX TEXT, unnarrate ID INDEX, class ID KEY|-, flag/unflag/reviewed ID,
/// note ID TEXT|-, split ID AT, merge ID, undo, redo, save.
///
/// Examples:
///   narrated annotate store/P01_s1 --annotator ana
///   narrated annotate store/P01_s1 --annotator ana --script edits.txt
///   printf 'create 10 12\nnarrate 1 0 pouring water\nsave\n' | narrated annotate store/P01_s1 --annotator ana --script -
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct AnnotateArgs {
    /// The session directory.
    session: PathBuf,
    /// Who is editing (recorded with every edit and narration).
    #[arg(long)]
    annotator: String,
    /// Run an edit script (`-` for standard input) instead of the terminal UI.
    #[arg(long, value_name = "FILE")]
    script: Option<PathBuf>,
    /// Save (snapshot + compaction) when the script ends.
    #[arg(long)]
    save: bool,
    /// Keymap overrides, TOML `[keys] action = "key"` (default: settings `[annotate]
    /// keymap`).
    #[arg(long, value_name = "FILE")]
    keymap: Option<PathBuf>,
    /// Taxonomy file (default: settings, else the bundled default).
    #[arg(long, value_name = "FILE")]
    taxonomy: Option<PathBuf>,
}

impl AnnotateArgs {
    pub fn run(&self, settings: &Settings, out: &Output) -> anyhow::Result<ExitCode> {
        let taxonomy = settings.taxonomy(self.taxonomy.as_deref())?;
        let Some(script_path) = &self.script else {
            use std::io::IsTerminal as _;
            anyhow::ensure!(
                std::io::stdout().is_terminal(),
                "the annotation UI needs a terminal; use --script FILE for headless edits"
            );
            let mut app = narrated_annotate::tui::load(&self.session, &self.annotator, taxonomy)?;
            if let Some(path) = self.keymap.as_ref().or(settings.annotate.keymap.as_ref()) {
                let text = fs_err::read_to_string(path)?;
                let keymap =
                    narrated_annotate::tui::keymap::Keymap::from_toml(&text).map_err(|source| {
                        narrated_annotate::Error::Format {
                            path: path.clone(),
                            source,
                        }
                    })?;
                app.set_keymap(keymap);
            }
            narrated_annotate::tui::run(app)?;
            return Ok(ExitCode::SUCCESS);
        };
        let mut editor = Editor::open(&self.session, &self.annotator, taxonomy)?;
        for w in &editor.warnings {
            tracing::warn!("{w}");
        }
        let input: Box<dyn std::io::BufRead> = if script_path.as_os_str() == "-" {
            Box::new(std::io::stdin().lock())
        } else {
            Box::new(std::io::BufReader::new(fs_err::File::open(script_path)?))
        };
        let mut stdout = std::io::stdout().lock();
        for (n, line) in input.lines().enumerate() {
            let line = line?;
            match script::run_line(&mut editor, &line) {
                Ok(Some(ack)) => {
                    writeln!(stdout, "{ack}")?;
                    stdout.flush()?;
                }
                Ok(None) => {}
                Err(e) => {
                    anyhow::bail!("{}:{}: {e}", script_path.display(), n + 1);
                }
            }
        }
        if self.save {
            editor.save()?;
        }
        drop(stdout);
        out.line(&format!(
            "{} intervals, {} edits not yet saved",
            editor.intervals().len(),
            editor.unsaved()
        ))?;
        Ok(ExitCode::SUCCESS)
    }
}
