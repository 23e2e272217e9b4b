//! Streams read from one file — the devices of one recording, written side by side — were
//! timed by one clock. Aligning them to each other by motion would only add error (on a
//! public three-sensor recording it put them 6.5–8.9 ms apart), so each such group gets
//! one clock model: the reference's where the reference is among them, else the one
//! fitted for the first member that could be aligned.

use super::Unaligned;
use crate::raw::RawImu;
use narrated_dataset::BodyPosition;
use narrated_dataset::sync::StreamSync;

/// How a stream's clock was found, for the report.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SyncMethod {
    /// It is the session clock.
    Reference,
    /// Its own motion, against the body graph.
    Motion,
    /// Another stream of its file's clock.
    SharedClock,
}

impl SyncMethod {
    /// The report's word for it.
    #[must_use]
    pub const fn code(self) -> &'static str {
        match self {
            Self::Reference => "reference",
            Self::Motion => "motion",
            Self::SharedClock => "shared clock",
        }
    }
}

/// Gives every member of a shared clock its group's model (`aligned` in stream order);
/// returns how each stream's clock was found (`None`: it was not).
pub fn share_clocks(
    streams: &[(BodyPosition, &RawImu)],
    reference: usize,
    aligned: &mut [Result<StreamSync, Unaligned>],
) -> Vec<Option<SyncMethod>> {
    let mut methods: Vec<Option<SyncMethod>> = aligned
        .iter()
        .enumerate()
        .map(|(i, a)| match a {
            Ok(_) if i == reference => Some(SyncMethod::Reference),
            Ok(_) => Some(SyncMethod::Motion),
            Err(_) => None,
        })
        .collect();
    for (i, (_, raw)) in streams.iter().enumerate() {
        let Some(clock) = &raw.clock else { continue };
        let members: Vec<usize> = streams
            .iter()
            .enumerate()
            .filter(|(_, (_, r))| r.clock.as_ref() == Some(clock))
            .map(|(j, _)| j)
            .collect();
        // Each group once, from its first member.
        if members[0] != i {
            continue;
        }
        let leader = if members.contains(&reference) {
            Some(reference)
        } else {
            members.iter().copied().find(|&j| aligned[j].is_ok())
        };
        let Some(leader) = leader else { continue };
        let Ok(model) = aligned[leader].clone() else {
            continue;
        };
        for &j in members.iter().filter(|&&j| j != leader) {
            aligned[j] = Ok(StreamSync {
                device: streams[j].1.device.clone(),
                anchors: Vec::new(),
                notes: Vec::new(),
                correction: None,
                ..model.clone()
            });
            methods[j] = Some(SyncMethod::SharedClock);
        }
    }
    methods
}
