//! Expert annotation of interval narrations and their 23-class mapping.
//!
//! The annotation [`validate`] rules — the checks the annotation UI's validation panel
//! lists and that export applies before a store may be shared —, the [`interchange`]
//! formats (ELAN EAF, Praat TextGrid, CSV, JSON lines, the simulator's truth), inter-rater
//! [`agreement`], the crash-safe [`editor`] core and the terminal UI ([`tui`]).
//!
//! ```
//! use narrated_annotate::{validate, Severity};
//! use narrated_dataset::{AnnotatedInterval, Interval, Taxonomy};
//!
//! let bad = AnnotatedInterval {
//!     id: 1, interval: Interval::from_secs(5.0, 5.0), narrations: vec![], root: None,
//!     class_key: None, class_override: false, review: Default::default(), note: None,
//! };
//! let issues = validate(&[bad], &Taxonomy::default_v1(), Interval::from_secs(0.0, 60.0));
//! assert!(issues.iter().all(|i| i.severity == Severity::Error));
//! assert_eq!(issues.len(), 3); // zero length, no narration, no class
//! ```

mod agreement;
pub mod editor;
mod error;
pub mod interchange;
pub mod tui;
mod validation;

pub use agreement::{Agreement, Disagreement, agreement, frame_labels};
pub use error::{At, Error, FormatError, Result};
pub use validation::{Issue, IssueKind, Severity, validate};
