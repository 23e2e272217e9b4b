//! Participants: body proportions and a personal motion style, so that leave-one-subject-
//! out evaluation meets genuinely different people.

use crate::activities::Style;
use crate::body::Anthropometry;
use narrated_dataset::rng::SplitMix64;
use serde::Serialize;

/// One simulated participant.
#[derive(Clone, Debug, Serialize)]
pub struct Participant {
    /// Pseudonymous id, `P01`, `P02`, ...
    pub id: String,
    /// Standing height, metres.
    pub height_m: f64,
    /// Leg length relative to the average proportion.
    pub leg_ratio: f64,
    /// Arm length relative to the average proportion.
    pub arm_ratio: f64,
    /// Right-handed?
    pub right_handed: bool,
    /// Tempo of cyclic movements.
    pub tempo: f64,
    /// Size of movements.
    pub amplitude: f64,
    /// Walking cadence, steps/s.
    pub cadence: f64,
    /// Running cadence, steps/s.
    pub run_cadence: f64,
    /// Step length / height.
    pub step_ratio: f64,
    /// Arm swing amplitude, rad.
    pub arm_swing: f64,
    /// Habitual trunk lean, rad.
    pub lean: f64,
}

impl Participant {
    /// Draws participant number `n` (1-based) from `rng`.
    #[must_use]
    pub fn draw(n: usize, rng: &mut SplitMix64) -> Self {
        Self {
            id: format!("P{n:02}"),
            height_m: rng.range(1.55, 1.95),
            leg_ratio: rng.range(0.95, 1.05),
            arm_ratio: rng.range(0.95, 1.05),
            right_handed: rng.chance(0.85),
            tempo: rng.range(0.85, 1.15),
            amplitude: rng.range(0.85, 1.15),
            cadence: rng.range(1.6, 2.0),
            run_cadence: rng.range(2.5, 3.0),
            step_ratio: rng.range(0.36, 0.44),
            arm_swing: rng.range(0.15, 0.4),
            lean: rng.range(-0.03, 0.08),
        }
    }

    /// The body's segment lengths.
    #[must_use]
    pub fn body(&self) -> Anthropometry {
        Anthropometry::from_height(self.height_m, self.leg_ratio, self.arm_ratio)
    }

    /// The motion style.
    #[must_use]
    pub fn style(&self) -> Style {
        Style {
            tempo: self.tempo,
            amplitude: self.amplitude,
            dominant: usize::from(self.right_handed),
            cadence: self.cadence,
            run_cadence: self.run_cadence,
            step_ratio: self.step_ratio,
            arm_swing: self.arm_swing,
            lean: self.lean,
            seat_height: 0.42 + 0.1 * (self.height_m - 1.55),
        }
    }
}
