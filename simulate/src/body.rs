//! The body: a skeleton of the 15 sensor segments driven by joint angles, and forward
//! kinematics from a [`Pose`] to every segment's position and orientation.
//!
//! Frames: world x forward (at heading 0), y left, z up. Every segment's frame equals the
//! world frame in the neutral standing pose at heading 0; bones hang along −z (limbs),
//! rise along +z (trunk, head) or point along +x (feet). Flexion is rotation about the
//! segment's y axis, abduction about x, twist about the bone.

use crate::math::{Quat, Vec3};
use narrated_dataset::BodyPosition;

/// Segment lengths of one participant, from body height (Winter's anthropometric ratios).
#[derive(Clone, Debug, PartialEq)]
pub struct Anthropometry {
    /// Standing height, metres.
    pub height_m: f64,
    /// Hip joint centre to knee.
    pub thigh: f64,
    /// Knee to ankle.
    pub shin: f64,
    /// Ankle height above the sole.
    pub ankle: f64,
    /// Ankle to toe tip.
    pub foot: f64,
    /// Pelvis centre to lumbar joint.
    pub lumbar: f64,
    /// Lumbar joint to the base of the neck.
    pub trunk: f64,
    /// Base of the neck to head centre.
    pub neck: f64,
    /// Half the shoulder width.
    pub shoulder_half: f64,
    /// Half the hip width.
    pub hip_half: f64,
    /// Shoulder to elbow.
    pub upper_arm: f64,
    /// Elbow to wrist.
    pub forearm: f64,
    /// Wrist to the hand's centre.
    pub hand: f64,
}

impl Anthropometry {
    /// Segment lengths for a body of `height_m`, with small per-person proportions
    /// (`leg_ratio` ≈ 1 scales the legs against the trunk).
    #[must_use]
    pub fn from_height(height_m: f64, leg_ratio: f64, arm_ratio: f64) -> Self {
        let h = height_m;
        Self {
            height_m,
            thigh: 0.245 * h * leg_ratio,
            shin: 0.246 * h * leg_ratio,
            ankle: 0.039 * h,
            foot: 0.152 * h,
            lumbar: 0.10 * h,
            trunk: 0.19 * h,
            neck: 0.09 * h,
            shoulder_half: 0.129 * h,
            hip_half: 0.055 * h,
            upper_arm: 0.186 * h * arm_ratio,
            forearm: 0.146 * h * arm_ratio,
            hand: 0.054 * h,
        }
    }
}

/// Joint angles and the root (pelvis) placement at one instant. Angles in radians;
/// index 0 is the left side, 1 the right.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    /// Pelvis centre, x and y (z is derived from the support, see [`Support`]).
    pub root_xy: (f64, f64),
    /// Extra height of the pelvis above its support (jump flight), metres.
    pub lift: f64,
    /// Heading (yaw about z), rad.
    pub heading: f64,
    /// Whole-body pitch about y (positive tips forward; lying supine is −π/2).
    pub body_pitch: f64,
    /// Whole-body roll about x.
    pub body_roll: f64,
    /// Trunk flexion at the lumbar joint (forward +).
    pub spine: f64,
    /// Trunk axial rotation.
    pub spine_twist: f64,
    /// Neck flexion (forward +).
    pub neck: f64,
    /// Shoulder flexion (arm forward/up +).
    pub shoulder_flex: [f64; 2],
    /// Shoulder abduction (arm sideways, away from the body +).
    pub shoulder_abd: [f64; 2],
    /// Horizontal adduction (arm swung across the front of the body +).
    pub shoulder_horiz: [f64; 2],
    /// Elbow flexion.
    pub elbow: [f64; 2],
    /// Forearm pronation (+) / supination.
    pub forearm_twist: [f64; 2],
    /// Wrist flexion.
    pub wrist: [f64; 2],
    /// Hip flexion (thigh forward +).
    pub hip_flex: [f64; 2],
    /// Hip abduction.
    pub hip_abd: [f64; 2],
    /// Knee flexion.
    pub knee: [f64; 2],
    /// Ankle dorsiflexion (toes up +).
    pub ankle: [f64; 2],
    /// What carries the body's weight.
    pub support: Support,
}

/// What the pelvis height follows.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Support {
    /// Standing or moving on the feet: the lowest foot point touches the floor.
    #[default]
    Feet,
    /// Sitting on a seat of this height (pelvis centre above the floor, metres), blended
    /// with standing by the weight (0 = feet, 1 = seat) for sitting down / standing up.
    Seat(f64, f64),
    /// Lying on a surface of this height.
    Lying(f64),
}

/// Linear interpolation of every field of two poses (for smooth transitions).
#[must_use]
pub fn blend(a: &Pose, b: &Pose, w: f64) -> Pose {
    let l = |x: f64, y: f64| x + (y - x) * w;
    let l2 = |x: [f64; 2], y: [f64; 2]| [l(x[0], y[0]), l(x[1], y[1])];
    let support = match (a.support, b.support) {
        (Support::Feet, Support::Feet) => Support::Feet,
        (Support::Seat(h, u), Support::Seat(h2, v)) => Support::Seat(l(h, h2), l(u, v)),
        (Support::Feet, Support::Seat(h, v)) => Support::Seat(h, v * w),
        (Support::Seat(h, u), Support::Feet) => Support::Seat(h, u * (1.0 - w)),
        (_, s) => {
            if w < 0.5 {
                a.support
            } else {
                s
            }
        }
    };
    // Headings blend the short way round.
    let mut dh = b.heading - a.heading;
    dh = (dh + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    Pose {
        root_xy: (l(a.root_xy.0, b.root_xy.0), l(a.root_xy.1, b.root_xy.1)),
        lift: l(a.lift, b.lift),
        heading: a.heading + dh * w,
        body_pitch: l(a.body_pitch, b.body_pitch),
        body_roll: l(a.body_roll, b.body_roll),
        spine: l(a.spine, b.spine),
        spine_twist: l(a.spine_twist, b.spine_twist),
        neck: l(a.neck, b.neck),
        shoulder_flex: l2(a.shoulder_flex, b.shoulder_flex),
        shoulder_abd: l2(a.shoulder_abd, b.shoulder_abd),
        shoulder_horiz: l2(a.shoulder_horiz, b.shoulder_horiz),
        elbow: l2(a.elbow, b.elbow),
        forearm_twist: l2(a.forearm_twist, b.forearm_twist),
        wrist: l2(a.wrist, b.wrist),
        hip_flex: l2(a.hip_flex, b.hip_flex),
        hip_abd: l2(a.hip_abd, b.hip_abd),
        knee: l2(a.knee, b.knee),
        ankle: l2(a.ankle, b.ankle),
        support,
    }
}

/// Position and orientation of one segment's sensor site.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentState {
    /// Sensor site in the world, metres.
    pub position: Vec3,
    /// Segment orientation, segment → world.
    pub orientation: Quat,
}

/// Every segment (in [`BodyPosition::ALL`] order) plus the joint points a stick figure needs.
#[derive(Clone, Debug)]
pub struct BodyState {
    /// Sensor sites and orientations, indexed by [`BodyPosition::index`].
    pub segments: [SegmentState; 15],
    /// Joint points for drawing: head, neck, shoulders, elbows, wrists, hands, pelvis,
    /// hips, knees, ankles, toes.
    pub joints: Joints,
}

/// Joint points of the skeleton, world coordinates.
#[derive(Clone, Copy, Debug, Default)]
#[allow(missing_docs)] // named by the joint
pub struct Joints {
    pub head: Vec3,
    pub neck: Vec3,
    pub pelvis: Vec3,
    pub shoulder: [Vec3; 2],
    pub elbow: [Vec3; 2],
    pub wrist: [Vec3; 2],
    pub hand: [Vec3; 2],
    pub hip: [Vec3; 2],
    pub knee: [Vec3; 2],
    pub ankle: [Vec3; 2],
    pub toe: [Vec3; 2],
}

const SIDE: [f64; 2] = [1.0, -1.0]; // left is +y

/// Forward kinematics: segment poses for `pose` on a body of `body`'s proportions.
#[must_use]
#[allow(clippy::too_many_lines)] // the skeleton, joint by joint, top to bottom
pub fn forward_kinematics(pose: &Pose, body: &Anthropometry) -> BodyState {
    let down = |l: f64| Vec3::new(0.0, 0.0, -l);
    let up = |l: f64| Vec3::new(0.0, 0.0, l);
    let r_pelvis = Quat::rz(pose.heading) * Quat::ry(pose.body_pitch) * Quat::rx(pose.body_roll);
    let r_chest = r_pelvis * Quat::ry(pose.spine) * Quat::rz(pose.spine_twist);
    let r_head = r_chest * Quat::ry(pose.neck);
    let mut r_upper = [Quat::IDENTITY; 2];
    let mut r_fore = [Quat::IDENTITY; 2];
    let mut r_hand = [Quat::IDENTITY; 2];
    let mut r_thigh = [Quat::IDENTITY; 2];
    let mut r_shin = [Quat::IDENTITY; 2];
    let mut r_foot = [Quat::IDENTITY; 2];
    for s in 0..2 {
        r_upper[s] = r_chest
            * Quat::rz(-SIDE[s] * pose.shoulder_horiz[s])
            * Quat::rx(SIDE[s] * pose.shoulder_abd[s])
            * Quat::ry(-pose.shoulder_flex[s]);
        r_fore[s] =
            r_upper[s] * Quat::ry(-pose.elbow[s]) * Quat::rz(SIDE[s] * pose.forearm_twist[s]);
        r_hand[s] = r_fore[s] * Quat::ry(-pose.wrist[s]);
        r_thigh[s] = r_pelvis * Quat::rx(SIDE[s] * pose.hip_abd[s]) * Quat::ry(-pose.hip_flex[s]);
        r_shin[s] = r_thigh[s] * Quat::ry(pose.knee[s]);
        r_foot[s] = r_shin[s] * Quat::ry(-pose.ankle[s]);
    }

    // Legs relative to the pelvis, to find how high the pelvis must be.
    let mut rel = Joints::default();
    for s in 0..2 {
        rel.hip[s] = r_pelvis.rotate(Vec3::new(
            0.0,
            SIDE[s] * body.hip_half,
            -0.03 * body.height_m,
        ));
        rel.knee[s] = rel.hip[s] + r_thigh[s].rotate(down(body.thigh));
        rel.ankle[s] = rel.knee[s] + r_shin[s].rotate(down(body.shin));
        rel.toe[s] = rel.ankle[s] + r_foot[s].rotate(Vec3::new(0.75 * body.foot, 0.0, -body.ankle));
    }
    let heel =
        |s: usize| rel.ankle[s] + r_foot[s].rotate(Vec3::new(-0.25 * body.foot, 0.0, -body.ankle));
    let lowest = (0..2)
        .map(|s| rel.toe[s].z.min(heel(s).z))
        .fold(f64::INFINITY, f64::min);
    let feet_z = -lowest;
    let z = match pose.support {
        Support::Feet => feet_z,
        Support::Seat(h, w) => feet_z + (h - feet_z) * w,
        Support::Lying(h) => h,
    } + pose.lift;
    let root = Vec3::new(pose.root_xy.0, pose.root_xy.1, z);

    let mut j = Joints {
        pelvis: root,
        ..Joints::default()
    };
    let lumbar = root + r_pelvis.rotate(up(body.lumbar));
    j.neck = lumbar + r_chest.rotate(up(body.trunk));
    j.head = j.neck + r_head.rotate(up(body.neck));
    for s in 0..2 {
        j.shoulder[s] = j.neck
            + r_chest.rotate(Vec3::new(
                0.0,
                SIDE[s] * body.shoulder_half,
                -0.02 * body.height_m,
            ));
        j.elbow[s] = j.shoulder[s] + r_upper[s].rotate(down(body.upper_arm));
        j.wrist[s] = j.elbow[s] + r_fore[s].rotate(down(body.forearm));
        j.hand[s] = j.wrist[s] + r_hand[s].rotate(down(body.hand));
        j.hip[s] = root + rel.hip[s];
        j.knee[s] = root + rel.knee[s];
        j.ankle[s] = root + rel.ankle[s];
        j.toe[s] = root + rel.toe[s];
    }

    // Sensor sites: on the surface of each segment, mid-bone where that is where straps go.
    let site = |origin: Vec3, r: Quat, local: Vec3| SegmentState {
        position: origin + r.rotate(local),
        orientation: r,
    };
    let mut segments = [SegmentState {
        position: Vec3::ZERO,
        orientation: Quat::IDENTITY,
    }; 15];
    let mut set = |p: BodyPosition, s: SegmentState| segments[p.index()] = s;
    set(
        BodyPosition::Head,
        site(j.head, r_head, Vec3::new(0.0, 0.0, 0.06 * body.height_m)),
    );
    set(
        BodyPosition::Chest,
        site(
            lumbar,
            r_chest,
            Vec3::new(0.07 * body.height_m, 0.0, 0.6 * body.trunk),
        ),
    );
    set(
        BodyPosition::Pelvis,
        site(
            root,
            r_pelvis,
            Vec3::new(-0.06 * body.height_m, 0.0, 0.02 * body.height_m),
        ),
    );
    let sides = [
        (
            BodyPosition::UpperArmLeft,
            BodyPosition::ForearmLeft,
            BodyPosition::WristLeft,
            BodyPosition::ThighLeft,
            BodyPosition::ShinLeft,
            BodyPosition::FootLeft,
        ),
        (
            BodyPosition::UpperArmRight,
            BodyPosition::ForearmRight,
            BodyPosition::WristRight,
            BodyPosition::ThighRight,
            BodyPosition::ShinRight,
            BodyPosition::FootRight,
        ),
    ];
    for (s, (ua, fa, wr, th, sh, ft)) in sides.into_iter().enumerate() {
        let lateral = SIDE[s] * 0.02 * body.height_m;
        set(
            ua,
            site(
                j.shoulder[s],
                r_upper[s],
                Vec3::new(0.0, lateral, -0.5 * body.upper_arm),
            ),
        );
        set(
            fa,
            site(
                j.elbow[s],
                r_fore[s],
                Vec3::new(0.0, lateral, -0.5 * body.forearm),
            ),
        );
        set(
            wr,
            site(
                j.wrist[s],
                r_hand[s],
                Vec3::new(0.0, 0.0, -0.01 * body.height_m),
            ),
        );
        set(
            th,
            site(
                j.hip[s],
                r_thigh[s],
                Vec3::new(0.04 * body.height_m, 0.0, -0.5 * body.thigh),
            ),
        );
        set(
            sh,
            site(
                j.knee[s],
                r_shin[s],
                Vec3::new(0.03 * body.height_m, 0.0, -0.4 * body.shin),
            ),
        );
        set(
            ft,
            site(j.ankle[s], r_foot[s], Vec3::new(0.3 * body.foot, 0.0, 0.0)),
        );
    }
    BodyState {
        segments,
        joints: j,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neutral_pose_stands_on_the_floor() {
        let body = Anthropometry::from_height(1.75, 1.0, 1.0);
        let state = forward_kinematics(&Pose::default(), &body);
        let j = state.joints;
        assert!(
            (j.toe[0].z).abs() < 1e-9,
            "toes on the floor: {}",
            j.toe[0].z
        );
        assert!(j.head.z > 1.5 && j.head.z < 1.75, "head at {}", j.head.z);
        assert!(j.hip[0].y > 0.0 && j.hip[1].y < 0.0, "left is +y");
        for s in state.segments {
            assert!((s.orientation.w - 1.0).abs() < 1e-12);
        }
        // Flexing the hip moves the knee forward; flexing the shoulder lifts the hand.
        let p = Pose {
            hip_flex: [0.5, 0.0],
            shoulder_flex: [0.0, 1.5],
            ..Pose::default()
        };
        let moved = forward_kinematics(&p, &body).joints;
        assert!(moved.knee[0].x > 0.1);
        assert!(moved.hand[1].x > 0.3 && moved.hand[1].z > j.hand[1].z + 0.3);
    }
}
