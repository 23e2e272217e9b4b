//! The terminal annotation UI (ratatui): signals, tiers and the selected interval over
//! the crash-safe [`crate::editor::Editor`]. Keyboard first; `?` shows the keymap.

pub mod app;
mod audio;
pub mod component;
pub mod draw;
pub mod keymap;
pub mod modes;
pub mod proposals;
pub mod signals;
pub mod state;
pub mod view;

use crate::editor::{Editor, Result};
use app::App;
use narrated_dataset::Taxonomy;
use ratatui::crossterm::event::{self, Event, KeyEventKind};
use std::path::Path;

/// Opens `session` for `annotator` (lock, snapshot, journal replay) with everything the
/// screen shows: the IMU overview, the transcript, the weak labels and the last model
/// run's proposals.
pub fn load(session: &Path, annotator: &str, taxonomy: Taxonomy) -> Result<App> {
    let editor = Editor::open(session, annotator, taxonomy)?;
    let dir = editor.session().clone();
    let imu = dir.read_imu()?;
    let duration = dir.meta().duration_ns;
    let mut app = App::new(state::State::new(
        editor,
        signals::Signals::from_imu(&imu),
        dir.read_transcript()?,
        dir.read_weak_labels()?,
        duration,
    ));
    app.set_proposals(dir.read_predictions()?);
    app.set_audio(session.join("audio.wav"));
    Ok(app)
}

/// Runs the UI on the terminal until `q`. Every edit is on disk when it is shown, so
/// leaving (or being killed) never loses work.
pub fn run(mut app: App) -> std::io::Result<()> {
    let mut terminal = ratatui::init();
    // Pasted text arrives as one event instead of a storm of keys.
    let _ = ratatui::crossterm::execute!(
        std::io::stdout(),
        ratatui::crossterm::event::EnableBracketedPaste
    );
    let result = (|| {
        while !app.quit() {
            terminal.draw(|f| draw::draw(f, &mut app))?;
            match event::read()? {
                Event::Key(k) if k.kind == KeyEventKind::Press => app.key(k),
                Event::Paste(text) => app.paste(&text),
                _ => {}
            }
        }
        Ok(())
    })();
    let _ = ratatui::crossterm::execute!(
        std::io::stdout(),
        ratatui::crossterm::event::DisableBracketedPaste
    );
    ratatui::restore();
    result
}

#[cfg(test)]
mod tests;
