//! A physical sensor and where it was worn.

use crate::{BodyPosition, ChannelGroup};
use serde::{Deserialize, Serialize};

/// One IMU of a session: its identity, its body position and the channel groups it
/// provides (a stream may lack some, e.g. accelerometer only).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sensor {
    /// Device tag as the vendor app names it (Movella DOT's `DeviceTag`), or the MCAP topic.
    pub device_tag: String,
    /// Bluetooth MAC address, where known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mac: Option<String>,
    /// Where the sensor was worn.
    pub position: BodyPosition,
    /// Channel groups present, in canonical order.
    pub channels: Vec<ChannelGroup>,
}

impl Sensor {
    /// Whether the sensor provides `group`.
    #[must_use]
    pub fn has(&self, group: ChannelGroup) -> bool {
        self.channels.contains(&group)
    }
}
