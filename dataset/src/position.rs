//! The 15 body positions an IMU can be strapped to.

use crate::Error;
use serde::{Deserialize, Serialize};
use std::str::FromStr;

crate::coded_enum! {
    /// A sensor placement on the body. Sessions may have any subset of the 15.
    ///
    /// The `code` is stable (it names Arrow columns and appears in every file); the
    /// display name is for people. `ALL` is the canonical order (top to bottom, left
    /// before right); Arrow columns follow it.
    #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
    #[serde(rename_all = "snake_case")]
    #[allow(missing_docs)] // the variants are the body parts their names say
    pub enum BodyPosition {
        Head = "head",
        Chest = "chest",
        Pelvis = "pelvis",
        #[serde(rename = "upper_arm_l")]
        UpperArmLeft = "upper_arm_l",
        #[serde(rename = "upper_arm_r")]
        UpperArmRight = "upper_arm_r",
        #[serde(rename = "forearm_l")]
        ForearmLeft = "forearm_l",
        #[serde(rename = "forearm_r")]
        ForearmRight = "forearm_r",
        #[serde(rename = "wrist_l")]
        WristLeft = "wrist_l",
        #[serde(rename = "wrist_r")]
        WristRight = "wrist_r",
        #[serde(rename = "thigh_l")]
        ThighLeft = "thigh_l",
        #[serde(rename = "thigh_r")]
        ThighRight = "thigh_r",
        #[serde(rename = "shin_l")]
        ShinLeft = "shin_l",
        #[serde(rename = "shin_r")]
        ShinRight = "shin_r",
        #[serde(rename = "foot_l")]
        FootLeft = "foot_l",
        #[serde(rename = "foot_r")]
        FootRight = "foot_r",
    }
}

impl BodyPosition {
    /// The same place on the other side of the body (the midline's head, chest and
    /// pelvis are their own): where a left-handed wearer's dominant-hand sensor is on a
    /// right-handed one.
    #[must_use]
    pub const fn mirror(self) -> Self {
        match self {
            Self::Head => Self::Head,
            Self::Chest => Self::Chest,
            Self::Pelvis => Self::Pelvis,
            Self::UpperArmLeft => Self::UpperArmRight,
            Self::UpperArmRight => Self::UpperArmLeft,
            Self::ForearmLeft => Self::ForearmRight,
            Self::ForearmRight => Self::ForearmLeft,
            Self::WristLeft => Self::WristRight,
            Self::WristRight => Self::WristLeft,
            Self::ThighLeft => Self::ThighRight,
            Self::ThighRight => Self::ThighLeft,
            Self::ShinLeft => Self::ShinRight,
            Self::ShinRight => Self::ShinLeft,
            Self::FootLeft => Self::FootRight,
            Self::FootRight => Self::FootLeft,
        }
    }

    /// The name people read, e.g. `wrist (right)`; the paper writes `wrist(r)`.
    #[must_use]
    pub const fn display_name(self) -> &'static str {
        match self {
            Self::Head => "head",
            Self::Chest => "chest",
            Self::Pelvis => "pelvis",
            Self::UpperArmLeft => "upper arm (left)",
            Self::UpperArmRight => "upper arm (right)",
            Self::ForearmLeft => "forearm (left)",
            Self::ForearmRight => "forearm (right)",
            Self::WristLeft => "wrist (left)",
            Self::WristRight => "wrist (right)",
            Self::ThighLeft => "thigh (left)",
            Self::ThighRight => "thigh (right)",
            Self::ShinLeft => "shin (left)",
            Self::ShinRight => "shin (right)",
            Self::FootLeft => "foot (left)",
            Self::FootRight => "foot (right)",
        }
    }

    /// Index in [`BodyPosition::ALL`] (the declaration order is the canonical order).
    #[must_use]
    pub const fn index(self) -> usize {
        self as usize
    }
}

impl FromStr for BodyPosition {
    type Err = Error;

    /// Accepts the code (`wrist_r`), the display name (`wrist (right)`) or the paper's
    /// short form (`wrist(r)`), case-insensitively.
    fn from_str(s: &str) -> Result<Self, Error> {
        let wanted: String = s
            .trim()
            .to_ascii_lowercase()
            .chars()
            .filter(|c| !c.is_whitespace())
            .collect();
        let squash = |name: &str| -> String {
            name.replace("(left)", "(l)")
                .replace("(right)", "(r)")
                .replace(' ', "")
        };
        Self::ALL
            .into_iter()
            .find(|p| p.code() == wanted || squash(p.display_name()) == squash(&wanted))
            .ok_or_else(|| Error::UnknownName {
                kind: "body position",
                value: s.to_owned(),
                expected: Self::ALL.map(BodyPosition::code).join(", "),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip_through_text_and_serde() {
        for p in BodyPosition::ALL {
            assert_eq!(p.code().parse::<BodyPosition>().unwrap(), p);
            assert_eq!(p.display_name().parse::<BodyPosition>().unwrap(), p);
            let json = serde_json::to_string(&p).unwrap();
            assert_eq!(json, format!("\"{}\"", p.code()));
            assert_eq!(
                p.index(),
                BodyPosition::ALL.iter().position(|q| *q == p).unwrap()
            );
        }
        assert_eq!(
            "Wrist(R)".parse::<BodyPosition>().unwrap(),
            BodyPosition::WristRight
        );
        assert_eq!(
            "thigh(l)".parse::<BodyPosition>().unwrap(),
            BodyPosition::ThighLeft
        );
        let err = "elbow".parse::<BodyPosition>().unwrap_err().to_string();
        assert!(err.contains("elbow") && err.contains("wrist_r"), "{err}");
    }

    /// The mirror swaps the sides by name and keeps the midline.
    #[test]
    fn the_mirror_swaps_left_and_right() {
        for p in BodyPosition::ALL {
            let m = p.mirror();
            assert_eq!(m.mirror(), p);
            let code = p.code();
            let expected = match code.strip_suffix("_l") {
                Some(base) => format!("{base}_r"),
                None => code
                    .strip_suffix("_r")
                    .map_or(code.to_owned(), |b| format!("{b}_l")),
            };
            assert_eq!(m.code(), expected);
        }
    }
}
