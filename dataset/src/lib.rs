//! The shared vocabulary of the ActivityNarrated tool chain.
//!
//! Everything above this crate (ingest, annotation, export, the model) speaks in these
//! types: one session clock in nanoseconds ([`Timestamp`], [`Duration`], [`Interval`]),
//! the 15 [`BodyPosition`]s, IMU [`ChannelGroup`]s with their units, [`Sensor`]s and
//! [`SessionMeta`], expert and weak [`Narration`]s on [`AnnotatedInterval`]s, the
//! editable 23-class [`Taxonomy`] with its narration → class mapping, the Arrow schemas of
//! every table, and the on-disk [`SessionDir`] that holds one synchronized session.
//!
//! ```
//! use narrated_dataset::{Taxonomy, BodyPosition};
//!
//! let taxonomy = Taxonomy::default_v1();
//! let mapping = taxonomy.map_narration("Picking up the cup from the table");
//! assert_eq!(mapping.root.as_deref(), Some("pick"));
//! assert_eq!(taxonomy.class(mapping.class_id).map(|c| c.key.as_str()), Some("pick"));
//! assert_eq!("wrist_r".parse::<BodyPosition>().unwrap(), BodyPosition::WristRight);
//! ```

mod atomic;
mod channel;
pub mod clock;
mod coded;
mod error;
mod ids;
mod narration;
mod position;
mod progress;
pub mod rng;
pub mod schema;
mod sensor;
mod sensor_map;
mod session;
mod store;
pub mod svg;
pub mod sync;
pub mod tables;
mod taxonomy;
mod text;
mod time;
pub mod truth;
pub mod wav;

pub use atomic::{AtomicFile, StagedDir, write_atomic};
pub use channel::{Axis, ChannelGroup};
pub use error::{Error, Result};
pub use ids::{ParticipantId, SessionId};
pub use narration::{AnnotatedInterval, Narration, NarrationSource, ReviewState};
pub use position::BodyPosition;
pub use progress::{NoProgress, Progress};
pub use sensor::Sensor;
pub use sensor_map::{SensorMap, SensorMapEntry};
pub use session::{Consent, FORMAT_VERSION, Provenance, SessionMeta};
pub use store::{SESSION_FILE, SessionDir, TableKind, read_ipc, write_ipc};
pub use sync::ClockModel;
pub use tables::imu::{ImuTable, PositionChannels};
pub use tables::predictions::{Prediction, Predictions};
pub use tables::transcript::{TranscriptEntry, TranscriptKind};
pub use tables::weak_labels::WeakLabel;
pub use taxonomy::{NarrationMapping, Taxonomy, TaxonomyClass, TaxonomyEdit};
pub use text::normalize_description;
pub use time::{Duration, Interval, Timestamp};
