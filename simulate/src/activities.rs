//! Activities as parameterized motion programs: each maps local time to a [`Pose`].
//!
//! Every root of the default taxonomy has at least one program; `Type` and `Read` stand
//! for the `other` class. Programs are smooth (C¹) except where physics is not: clap
//! contacts and jump landings have velocity kinks, which is what makes their sharp
//! acceleration spikes — the sync events ingest aligns on.

use crate::body::{Pose, Support};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// One motion program.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[allow(missing_docs)] // the variants are the activities their names say
pub enum Kind {
    Stand,
    Walk,
    Run,
    SitDown,
    Sit,
    StandUp,
    LieDown,
    Lie,
    GetUp,
    Jump,
    Bend,
    Squat,
    Reach,
    Pick,
    Place,
    Lift,
    Carry,
    Drink,
    Eat,
    Pour,
    Open,
    Clean,
    Stretch,
    Turn,
    Gesture,
    Adjust,
    Clap,
    Type,
    Read,
}

impl Kind {
    /// The taxonomy class key of the activity.
    #[must_use]
    pub const fn class_key(self) -> &'static str {
        match self {
            Self::Stand | Self::StandUp | Self::GetUp => "stand",
            Self::Walk => "walk",
            Self::Run => "run",
            Self::SitDown | Self::Sit => "sit",
            Self::LieDown | Self::Lie => "lie",
            Self::Jump => "jump",
            Self::Bend => "bend",
            Self::Squat => "squat",
            Self::Reach => "reach",
            Self::Pick => "pick",
            Self::Place => "place",
            Self::Lift => "lift",
            Self::Carry => "carry",
            Self::Drink => "drink",
            Self::Eat => "eat",
            Self::Pour => "pour",
            Self::Open => "open",
            Self::Clean => "clean",
            Self::Stretch => "stretch",
            Self::Turn => "turn",
            Self::Gesture | Self::Clap => "gesture",
            Self::Adjust => "adjust",
            Self::Type | Self::Read => "other",
        }
    }

    /// Whether the program moves the body through the room.
    #[must_use]
    pub const fn is_locomotion(self) -> bool {
        matches!(self, Self::Walk | Self::Run | Self::Carry)
    }
}

/// Per-participant motion style.
#[derive(Clone, Debug, PartialEq)]
pub struct Style {
    /// Speed of cyclic movements (1 = typical).
    pub tempo: f64,
    /// Size of movements (1 = typical).
    pub amplitude: f64,
    /// 0 = left-handed, 1 = right-handed.
    pub dominant: usize,
    /// Walking cadence, steps per second (1.6–2.0).
    pub cadence: f64,
    /// Running cadence, steps per second.
    pub run_cadence: f64,
    /// Step length as a fraction of height.
    pub step_ratio: f64,
    /// Arm swing while walking, rad.
    pub arm_swing: f64,
    /// Habitual forward lean of the trunk, rad.
    pub lean: f64,
    /// Seat height of chairs and the sofa (pelvis centre), metres.
    pub seat_height: f64,
}

/// Where an activity starts and how it is parameterized.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setting {
    /// Pelvis position at the start.
    pub start_xy: (f64, f64),
    /// Heading at the start.
    pub heading: f64,
    /// Duration, seconds.
    pub duration: f64,
    /// Whether the activity is done sitting (eating at the table, typing).
    pub seated: bool,
    /// Free parameter in [0, 1) (reach height, turn angle, speed...).
    pub p: f64,
    /// A second free parameter in [0, 1).
    pub q: f64,
    /// Heading change of a turn, rad.
    pub turn: f64,
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Rises over `ramp` seconds at the start and falls over `ramp` at the end.
fn envelope(u: f64, d: f64, ramp: f64) -> f64 {
    let r = ramp.min(0.5 * d).max(1e-6);
    smoothstep(u / r).min(smoothstep((d - u) / r))
}

/// The neutral standing pose of a participant.
#[must_use]
pub fn stand_pose(s: &Style) -> Pose {
    Pose {
        spine: s.lean,
        shoulder_abd: [0.08, 0.08],
        elbow: [0.15, 0.15],
        knee: [0.03, 0.03],
        ..Pose::default()
    }
}

/// The neutral sitting pose.
#[must_use]
pub fn sit_pose(s: &Style) -> Pose {
    Pose {
        spine: 0.1 + s.lean,
        hip_flex: [1.5, 1.5],
        knee: [1.5, 1.5],
        ankle: [0.05, 0.05],
        shoulder_flex: [0.3, 0.3],
        elbow: [1.0, 1.0],
        support: Support::Seat(s.seat_height, 1.0),
        ..Pose::default()
    }
}

/// The lying pose (supine on the sofa).
#[must_use]
pub fn lie_pose(s: &Style) -> Pose {
    Pose {
        body_pitch: -FRAC_PI_2,
        hip_flex: [0.1, 0.1],
        knee: [0.1, 0.1],
        shoulder_abd: [0.2, 0.2],
        elbow: [0.5, 0.5],
        neck: 0.3,
        support: Support::Lying(s.seat_height),
        ..Pose::default()
    }
}

/// Distance walked `u` seconds into a locomotion of `d` seconds at `speed`, with 0.5 s
/// acceleration and deceleration ramps (C¹).
fn distance(u: f64, d: f64, speed: f64) -> f64 {
    let r = 0.5f64.min(0.25 * d);
    let cruise = d - 2.0 * r;
    let ramp = |x: f64| speed * x * x / (2.0 * r);
    if u < r {
        ramp(u)
    } else if u < r + cruise {
        speed * r / 2.0 + speed * (u - r)
    } else {
        let x = d - u;
        speed * r / 2.0 + speed * cruise + (speed * r / 2.0 - ramp(x.max(0.0)))
    }
}

/// Walking speed of a participant, m/s.
#[must_use]
pub fn walk_speed(s: &Style, height: f64) -> f64 {
    s.cadence * s.step_ratio * height
}

/// The pose of `kind` at local time `u` in `setting`.
#[must_use]
#[allow(clippy::too_many_lines)] // one arm per activity; splitting would scatter the catalogue
pub fn pose(kind: Kind, u: f64, set: &Setting, s: &Style, height: f64) -> Pose {
    let d = set.duration;
    let a = s.amplitude;
    let dom = s.dominant;
    let base = if set.seated {
        sit_pose(s)
    } else {
        stand_pose(s)
    };
    let mut p = Pose {
        root_xy: set.start_xy,
        heading: set.heading,
        ..base
    };
    let e = envelope(u, d, 0.6);
    let dir = (set.heading.cos(), set.heading.sin());
    let advance = |p: &mut Pose, dist: f64| {
        p.root_xy = (set.start_xy.0 + dist * dir.0, set.start_xy.1 + dist * dir.1);
    };
    match kind {
        Kind::Stand => {
            p.body_roll = 0.01 * (TAU * 0.25 * u).sin();
            p.spine += 0.01 * (TAU * 0.17 * u).sin();
        }
        Kind::Walk | Kind::Carry => {
            let speed = walk_speed(s, height) * (0.85 + 0.3 * set.p);
            advance(&mut p, distance(u, d, speed));
            let go = envelope(u, d, 0.5);
            let phase = TAU * 0.5 * s.cadence * u;
            gait(&mut p, phase, go * a, 0.35, 0.6);
            if kind == Kind::Walk {
                p.shoulder_flex = [
                    go * s.arm_swing * (phase + PI).sin(),
                    go * s.arm_swing * phase.sin(),
                ];
                p.elbow = [
                    0.25 + 0.1 * go * (phase + PI).sin(),
                    0.25 + 0.1 * go * phase.sin(),
                ];
            } else {
                p.shoulder_flex = [0.35, 0.35];
                p.elbow = [1.5, 1.5];
                p.spine -= 0.05;
            }
        }
        Kind::Run => {
            // Jogging, mostly on the spot (the room is small).
            advance(&mut p, distance(u, d, 0.4 + 0.4 * set.p));
            let go = envelope(u, d, 0.6);
            let phase = TAU * 0.5 * s.run_cadence * u;
            gait(&mut p, phase, go * a, 0.5, 1.1);
            p.shoulder_flex = [go * 0.5 * (phase + PI).sin(), go * 0.5 * phase.sin()];
            p.elbow = [1.2 + 0.2 * go, 1.2 + 0.2 * go];
            p.spine += 0.12 * go;
            // Flight phases: twice per stride, C¹ bumps.
            p.lift = go * 0.04 * (2.0 * phase).sin().max(0.0).powi(2);
        }
        Kind::Sit | Kind::Type | Kind::Read => {
            p = Pose {
                root_xy: set.start_xy,
                heading: set.heading,
                ..sit_pose(s)
            };
            match kind {
                Kind::Type => {
                    p.shoulder_flex = [0.45, 0.45];
                    p.elbow = [1.4, 1.4];
                    p.wrist = [
                        0.1 + 0.06 * (TAU * 4.1 * s.tempo * u).sin(),
                        0.1 + 0.06 * (TAU * 3.7 * s.tempo * u + 1.0).sin(),
                    ];
                    p.neck = 0.3;
                }
                Kind::Read => {
                    p.shoulder_flex = [0.35, 0.35];
                    p.elbow = [1.9, 1.9];
                    p.neck = 0.45;
                    p.wrist[dom] = 0.2 * smoothstep(((u % 20.0) - 18.0) / 1.0); // page turns
                }
                _ => p.spine += 0.02 * (TAU * 0.2 * u).sin(),
            }
        }
        Kind::SitDown | Kind::StandUp => {
            let w = smoothstep(if kind == Kind::SitDown {
                u / d
            } else {
                1.0 - u / d
            });
            let stand = Pose {
                root_xy: set.start_xy,
                heading: set.heading,
                ..stand_pose(s)
            };
            let sit = Pose {
                root_xy: set.start_xy,
                heading: set.heading,
                ..sit_pose(s)
            };
            p = crate::body::blend(&stand, &sit, w);
            p.spine += 0.5 * (PI * w).sin();
        }
        Kind::LieDown | Kind::GetUp => {
            // Through sitting: stand → sit → recline (and back for getting up). Lying down
            // from a seat only reclines.
            let x = if kind == Kind::LieDown {
                u / d
            } else {
                1.0 - u / d
            };
            let x = if set.seated && kind == Kind::LieDown {
                0.5 + 0.5 * x
            } else {
                x
            };
            let stand = Pose {
                root_xy: set.start_xy,
                heading: set.heading,
                ..stand_pose(s)
            };
            let sit = Pose {
                root_xy: set.start_xy,
                heading: set.heading,
                ..sit_pose(s)
            };
            let lie = Pose {
                root_xy: set.start_xy,
                heading: set.heading,
                ..lie_pose(s)
            };
            p = if x < 0.5 {
                let w = smoothstep(x / 0.5);
                let mut q = crate::body::blend(&stand, &sit, w);
                q.spine += 0.5 * (PI * w).sin();
                q
            } else {
                let w = smoothstep((x - 0.5) / 0.5);
                let mut q = crate::body::blend(&sit, &lie, w);
                q.support = Support::Lying(s.seat_height);
                q
            };
        }
        Kind::Lie => {
            p = Pose {
                root_xy: set.start_xy,
                heading: set.heading,
                ..lie_pose(s)
            };
            p.body_roll = 0.05 * (TAU * 0.05 * u).sin(); // shifting on the sofa
            p.spine_twist = 0.05 * (TAU * 0.1 * u).sin().powi(3); // breathing-scale motion
        }
        Kind::Jump => jump(&mut p, u, set, s),
        Kind::Bend => {
            p.spine += 1.1 * a * e;
            p.neck = 0.3 * e;
            p.shoulder_flex = [0.3 * e, 0.3 * e];
            p.knee = [0.15 * e, 0.15 * e];
        }
        Kind::Squat => {
            let reps = (d / 3.0).floor().max(1.0);
            let c = 0.5 - 0.5 * (TAU * reps * u / d).cos();
            p.hip_flex = [1.5 * c * a, 1.5 * c * a];
            p.knee = [1.9 * c * a, 1.9 * c * a];
            p.ankle = [0.45 * c, 0.45 * c];
            p.spine += 0.45 * c;
            p.shoulder_flex = [1.3 * c, 1.3 * c];
        }
        Kind::Reach => {
            let high = set.p > 0.4;
            p.shoulder_flex[dom] = (if high { 2.4 } else { 1.4 }) * e * a;
            p.elbow[dom] = 0.1;
            p.neck = if high { -0.25 * e } else { 0.1 * e };
            p.ankle = if high {
                [-0.15 * e, -0.15 * e]
            } else {
                [0.0, 0.0]
            };
        }
        Kind::Pick | Kind::Place => {
            let low = set.p > 0.5;
            p.spine += (if low { 0.8 } else { 0.25 }) * e;
            p.knee = if low {
                [0.4 * e, 0.4 * e]
            } else {
                [0.05, 0.05]
            };
            p.hip_flex = if low { [0.4 * e, 0.4 * e] } else { [0.0, 0.0] };
            p.shoulder_flex[dom] = 0.9 * e * a + if set.seated { 0.3 } else { 0.0 };
            p.elbow[dom] = 0.3 + 0.2 * (1.0 - e);
            // The grasp (or release) itself: a wrist flick in the middle.
            p.wrist[dom] = 0.3 * (-((u - 0.5 * d) / 0.25).powi(2)).exp();
        }
        Kind::Lift => {
            let up = smoothstep((u - 0.3 * d) / (0.4 * d));
            p.spine += 0.7 * e * (1.0 - up);
            p.knee = [0.5 * e * (1.0 - up), 0.5 * e * (1.0 - up)];
            p.hip_flex = [0.4 * e * (1.0 - up), 0.4 * e * (1.0 - up)];
            p.shoulder_flex = [e * (0.6 + 0.8 * up), e * (0.6 + 0.8 * up)];
            p.elbow = [0.5 + 0.6 * up * e, 0.5 + 0.6 * up * e];
        }
        Kind::Drink => {
            let hold = envelope(u, d, (0.35 * d).min(1.2));
            p.shoulder_flex[dom] = 0.55 * hold + p.shoulder_flex[dom] * (1.0 - hold);
            p.elbow[dom] = 0.3 + 1.95 * hold;
            p.wrist[dom] = -0.35 * hold;
            p.neck = -0.2 * hold;
        }
        Kind::Eat => {
            let c = 0.5 - 0.5 * (TAU * u / (2.8 / s.tempo)).cos();
            p.shoulder_flex[dom] = 0.35 + 0.35 * c * e;
            p.elbow[dom] = 0.9 + 1.3 * c * e;
            p.shoulder_flex[1 - dom] = 0.4;
            p.elbow[1 - dom] = 1.3;
            p.neck = 0.25 - 0.1 * c;
        }
        Kind::Pour => {
            p.shoulder_flex[dom] = 0.8 * e;
            p.elbow[dom] = 1.0 * e + 0.15;
            p.forearm_twist[dom] = 1.3
                * smoothstep((u - 0.25 * d) / (0.3 * d))
                * smoothstep((0.9 * d - u) / (0.15 * d));
            p.shoulder_flex[1 - dom] = 0.6 * e;
            p.elbow[1 - dom] = 1.2 * e;
        }
        Kind::Open => {
            let pull = smoothstep((u - 0.35 * d) / (0.3 * d)) * e;
            p.shoulder_flex[dom] = 1.1 * e - 0.3 * pull;
            p.elbow[dom] = 0.5 + 0.9 * pull;
            p.forearm_twist[dom] = 0.8 * smoothstep((u - 0.2 * d) / (0.15 * d)) * e;
            p.spine_twist = 0.15 * pull * if dom == 1 { -1.0 } else { 1.0 };
        }
        Kind::Clean => {
            let f = 1.3 * s.tempo;
            p.spine += 0.3 * e;
            p.shoulder_flex[dom] = 0.9 * e;
            p.elbow[dom] = 0.8 * e + 0.2;
            p.shoulder_horiz[dom] = 0.45 * a * e * (TAU * f * u).sin();
            p.forearm_twist[dom] = 0.2 * e * (TAU * f * u + 0.5).sin();
        }
        Kind::Stretch => {
            let e2 = envelope(u, d, (0.3 * d).min(2.5));
            p.shoulder_flex = [2.8 * e2, 2.8 * e2];
            p.elbow = [0.1, 0.1];
            p.spine -= 0.15 * e2;
            p.body_roll = 0.15 * e2 * (TAU * u / d.max(4.0)).sin();
            p.ankle = [-0.1 * e2, -0.1 * e2];
        }
        Kind::Turn => {
            p.heading = set.heading + set.turn * smoothstep(u / d);
            let phase = TAU * 0.5 * s.cadence * u;
            gait(&mut p, phase, 0.35 * e, 0.35, 0.6);
        }
        Kind::Gesture => gesture_arms(&mut p, u, d, s),
        Kind::Adjust => {
            let touch_head = set.p > 0.5;
            p.shoulder_flex[dom] = (if touch_head { 1.3 } else { 0.5 }) * e;
            p.shoulder_abd[dom] = 0.3 * e;
            p.elbow[dom] = (if touch_head { 2.2 } else { 1.7 }) * e + 0.15;
            p.wrist[dom] = 0.15 * e * (TAU * 2.7 * u).sin();
            p.forearm_twist[dom] = 0.3 * e * (TAU * 1.1 * u).sin();
        }
        Kind::Clap => clap(&mut p, u, set, s),
    }
    p
}

/// Leg motion of a gait cycle at `phase` (0..2π per stride, left leg), scaled by `go`.
fn gait(p: &mut Pose, phase: f64, go: f64, hip_amp: f64, knee_amp: f64) {
    for (side, offset) in [(0usize, 0.0), (1, PI)] {
        let ph = phase + offset;
        p.hip_flex[side] = go * (hip_amp * ph.sin() + 0.05);
        p.knee[side] = 0.05 + go * (0.1 + knee_amp * (ph - 0.6).sin().max(0.0).powi(2));
        p.ankle[side] = go * 0.15 * (ph - 1.0).sin();
    }
}

/// Talking with the hands / waving.
pub(crate) fn gesture_arms(p: &mut Pose, u: f64, d: f64, s: &Style) {
    let e = envelope(u, d, 0.5);
    let dom = s.dominant;
    let f = 1.7 * s.tempo;
    p.shoulder_flex[dom] = 0.7 * e;
    p.shoulder_abd[dom] = 0.08 + 0.35 * e + 0.25 * e * (TAU * f * u).sin();
    p.elbow[dom] = 1.2 * e + 0.4 * e * (TAU * f * u + 0.7).sin() + 0.15;
    p.forearm_twist[dom] = 0.4 * e * (TAU * 0.6 * f * u).sin();
    p.shoulder_flex[1 - dom] = 0.35 * e;
    p.elbow[1 - dom] = 0.8 * e + 0.2 * e * (TAU * 0.8 * f * u).sin() + 0.15;
}

/// Instants (local seconds) of the two clap contacts of a double clap lasting `d`.
#[must_use]
pub fn clap_times(d: f64) -> [f64; 2] {
    [0.42 * d, 0.42 * d + 0.4]
}

fn clap(p: &mut Pose, u: f64, set: &Setting, _s: &Style) {
    let d = set.duration;
    let raise = envelope(u, d, 0.5);
    p.shoulder_flex = [1.35 * raise, 1.35 * raise];
    p.elbow = [0.35 * raise + 0.15, 0.35 * raise + 0.15];
    // Hands meet in front of the chest at the contact angle; |sin| bounces off it with a
    // velocity reversal (the impact).
    let [t1, _] = clap_times(d);
    let contact = 0.24;
    let open = -0.45;
    let swing = if u > t1 - 0.2 && u < t1 + 0.6 {
        contact - (contact - open) * 0.5 * ((PI * (u - t1) / 0.4).sin()).abs()
    } else {
        contact - (contact - open) * 0.5
    };
    let h = open + (swing - open) * raise;
    p.shoulder_horiz = [h, h];
}

/// A counter-movement jump: crouch, push off, ballistic flight, impact, recover.
fn jump(p: &mut Pose, u: f64, set: &Setting, s: &Style) {
    let (crouch_end, push_end) = (JUMP_CROUCH_END, JUMP_PUSH_END);
    let land = jump_impact(set);
    let crouch = if u < crouch_end {
        smoothstep(u / crouch_end)
    } else if u < push_end {
        1.0 - smoothstep((u - crouch_end) / (push_end - crouch_end))
    } else if u < land {
        0.0
    } else {
        // Absorb the landing, then stand.
        let x = (u - land) / 0.25;
        if x < 1.0 {
            0.7 * (PI * 0.5 * x).sin()
        } else {
            0.7 * (1.0 - smoothstep((x - 1.0) / 2.0))
        }
    };
    p.hip_flex = [0.9 * crouch, 0.9 * crouch];
    p.knee = [1.2 * crouch + 0.03, 1.2 * crouch + 0.03];
    p.ankle = [0.35 * crouch, 0.35 * crouch];
    p.spine += 0.4 * crouch;
    let arms = if u < crouch_end {
        -0.5 * crouch
    } else if u < land {
        1.6 * smoothstep((u - crouch_end) / 0.3)
    } else {
        1.6 * (1.0 - smoothstep((u - land) / 0.6))
    };
    p.shoulder_flex = [arms, arms];
    p.lift = jump_lift(u, set);
    let _ = s;
}

const JUMP_CROUCH_END: f64 = 0.55;
const JUMP_PUSH_END: f64 = 0.75;

/// Take-off speed of a jump, m/s (a 10–20 cm jump).
fn jump_speed(set: &Setting) -> f64 {
    1.4 + 0.6 * set.q
}

/// Extra pelvis height of a jump: a constant push (from the crouch's end) to the take-off
/// speed, then ballistic flight until the feet are back on the floor.
fn jump_lift(u: f64, set: &Setting) -> f64 {
    let v0 = jump_speed(set);
    let push = JUMP_PUSH_END - JUMP_CROUCH_END;
    if u < JUMP_CROUCH_END || u >= jump_impact(set) {
        return 0.0;
    }
    if u < JUMP_PUSH_END {
        let t = u - JUMP_CROUCH_END;
        return 0.5 * v0 / push * t * t;
    }
    let t = u - JUMP_PUSH_END;
    (0.5 * v0 * push + v0 * t - 0.5 * crate::imu::G * t * t).max(0.0)
}

/// The impact instant (local seconds) of a jump: when the flight returns to the floor.
#[must_use]
pub fn jump_impact(set: &Setting) -> f64 {
    let v0 = jump_speed(set);
    let push = JUMP_PUSH_END - JUMP_CROUCH_END;
    let g = crate::imu::G;
    JUMP_PUSH_END + (v0 + (v0 * v0 + g * v0 * push).sqrt()) / g
}
