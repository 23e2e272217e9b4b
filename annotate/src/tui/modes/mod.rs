//! The UI's modes, one [`Component`](super::component::Component) each: the timeline
//! and the inputs and panels it opens.

pub mod class;
mod panels;
mod prompt;
mod text;
mod timeline;

pub use class::ClassPicker;
pub use panels::{Help, Positions, Preview, Validation};
pub use prompt::{Prompt, PromptKind};
pub use text::TextEdit;
pub use timeline::Timeline;
