//! IMU channel groups, their axes, frames and units.

use serde::{Deserialize, Serialize};

crate::coded_enum! {
    /// A group of channels measured together by one sensor.
    ///
    /// A stream may lack groups (an accelerometer-only watch has only [`ChannelGroup::Acc`]);
    /// what a sensor provides is listed on its [`crate::Sensor`], never implied by zeros.
    /// The code names Arrow columns, e.g. `free_acc`; canonical column order is `ALL`'s.
    #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
    #[serde(rename_all = "snake_case")]
    pub enum ChannelGroup: "channel group" {
        /// Specific force in the sensor frame, gravity included (m/s²); what an accelerometer reads.
        Acc = "acc",
        /// Linear ("free") acceleration in the earth frame, gravity removed (m/s²).
        FreeAcc = "free_acc",
        /// Angular velocity in the sensor frame (rad/s).
        Gyr = "gyr",
        /// Orientation quaternion sensor → earth, Hamilton convention, (w, x, y, z), unitless.
        Quat = "quat",
        /// Magnetic field in the sensor frame, normalised to the local field (a.u.).
        Mag = "mag",
    }
}

/// One axis of a channel group.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[allow(missing_docs)] // the axis letters
pub enum Axis {
    W,
    X,
    Y,
    Z,
}

impl Axis {
    /// Lower-case letter used in column names.
    #[must_use]
    pub const fn code(self) -> &'static str {
        match self {
            Self::W => "w",
            Self::X => "x",
            Self::Y => "y",
            Self::Z => "z",
        }
    }
}

impl ChannelGroup {
    /// The three groups the paper's tokenizer consumes (9 channels).
    pub const MOTION: [ChannelGroup; 3] = [Self::Acc, Self::FreeAcc, Self::Gyr];

    /// Unit string stored in Arrow field metadata (UCUM-like ASCII).
    #[must_use]
    pub const fn unit(self) -> &'static str {
        match self {
            Self::Acc | Self::FreeAcc => "m/s^2",
            Self::Gyr => "rad/s",
            Self::Quat => "1",
            Self::Mag => "a.u.",
        }
    }

    /// Coordinate frame the values are expressed in.
    #[must_use]
    pub const fn frame(self) -> &'static str {
        match self {
            Self::Acc | Self::Gyr | Self::Mag => "sensor",
            Self::FreeAcc => "earth",
            Self::Quat => "sensor_to_earth",
        }
    }

    /// The axes of this group, in column order.
    #[must_use]
    pub const fn axes(self) -> &'static [Axis] {
        match self {
            Self::Quat => &[Axis::W, Axis::X, Axis::Y, Axis::Z],
            _ => &[Axis::X, Axis::Y, Axis::Z],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn groups_parse_and_know_their_units() {
        for g in ChannelGroup::ALL {
            assert_eq!(g.code().parse::<ChannelGroup>().unwrap(), g);
        }
        assert_eq!(ChannelGroup::Gyr.unit(), "rad/s");
        assert_eq!(ChannelGroup::Quat.axes().len(), 4);
        assert!("magnet".parse::<ChannelGroup>().is_err());
    }
}
