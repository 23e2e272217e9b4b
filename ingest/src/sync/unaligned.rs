//! Why a stream could not be put on the session clock: a recoverable outcome for every
//! stream but the reference (the stream is left out with a warning), fatal for it.

use std::path::PathBuf;

/// Why a stream (or a recorder, or a camera) was not aligned.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Unaligned {
    /// The reference has neither a sync jump nor a minute of motion to correlate with.
    #[error("no sync jump and too little motion in {}", file.display())]
    NoReferenceEvidence {
        /// The reference's file.
        file: PathBuf,
    },
    /// No window of the stream's motion matches the reference's.
    #[error("{}: its motion matches the reference nowhere", file.display())]
    NoMatch {
        /// The stream's file.
        file: PathBuf,
    },
    /// Matches were found, but no clock model their consistent subset supports.
    #[error("{}: no clear motion match with the reference", file.display())]
    NoClearMatch {
        /// The stream's file.
        file: PathBuf,
    },
    /// The arm IMUs felt no double clap in the opening block to hear in the audio.
    #[error("no sync claps found in the arm IMUs")]
    NoImuClaps,
    /// The recording's first 90 s hold no double clap spaced as one the arms felt.
    #[error("{}: no double clap heard in its first 90 s with the spacing of one the arm IMUs felt", file.display())]
    NoOpeningClaps {
        /// The audio or video file.
        file: PathBuf,
    },
    /// The heard claps admit no clock model.
    #[error("{}: the heard claps admit no clock model", file.display())]
    NoClapFit {
        /// The audio or video file.
        file: PathBuf,
    },
    /// The camera's motion energy does not overlap the opening sync gestures.
    #[error("the camera's motion does not overlap the opening sync gestures")]
    NoMotionOverlap,
    /// The camera's motion correlates too weakly with the body's.
    #[error("motion correlation {corr:.2} is too weak to trust")]
    WeakMotion {
        /// The peak correlation.
        corr: f64,
    },
    /// The motion anchors admit no clock model.
    #[error("no clock model from the motion anchors")]
    NoMotionFit,
}
