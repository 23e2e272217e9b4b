//! Just enough 3-D math for rigid-body kinematics: vectors and unit quaternions.

use std::ops::{Add, Mul, Neg, Sub};

/// A 3-vector (metres, m/s, m/s², rad/s depending on use).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vec3 {
    /// x: forward in the world's rest frame.
    pub x: f64,
    /// y: left.
    pub y: f64,
    /// z: up.
    pub z: f64,
}

impl Vec3 {
    /// The zero vector.
    pub const ZERO: Self = Self::new(0.0, 0.0, 0.0);

    /// `(x, y, z)`.
    #[must_use]
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x, y, z }
    }

    /// Dot product.
    #[must_use]
    pub fn dot(self, o: Self) -> f64 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// Euclidean norm.
    #[must_use]
    pub fn norm(self) -> f64 {
        self.dot(self).sqrt()
    }

    /// Cross product.
    #[must_use]
    pub fn cross(self, o: Self) -> Self {
        Self::new(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }
}

impl Add for Vec3 {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl Sub for Vec3 {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

impl Mul<f64> for Vec3 {
    type Output = Self;
    fn mul(self, s: f64) -> Self {
        Self::new(self.x * s, self.y * s, self.z * s)
    }
}

impl Neg for Vec3 {
    type Output = Self;
    fn neg(self) -> Self {
        Self::new(-self.x, -self.y, -self.z)
    }
}

/// A unit quaternion (Hamilton convention, `w + xi + yj + zk`) rotating body → world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quat {
    /// Scalar part.
    pub w: f64,
    /// i.
    pub x: f64,
    /// j.
    pub y: f64,
    /// k.
    pub z: f64,
}

impl Quat {
    /// No rotation.
    pub const IDENTITY: Self = Self {
        w: 1.0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };

    /// Rotation by `angle` (rad) about the unit `axis`.
    #[must_use]
    pub fn axis_angle(axis: Vec3, angle: f64) -> Self {
        let (s, c) = (0.5 * angle).sin_cos();
        Self {
            w: c,
            x: axis.x * s,
            y: axis.y * s,
            z: axis.z * s,
        }
    }

    /// About x (roll).
    #[must_use]
    pub fn rx(a: f64) -> Self {
        Self::axis_angle(Vec3::new(1.0, 0.0, 0.0), a)
    }

    /// About y (pitch).
    #[must_use]
    pub fn ry(a: f64) -> Self {
        Self::axis_angle(Vec3::new(0.0, 1.0, 0.0), a)
    }

    /// About z (yaw).
    #[must_use]
    pub fn rz(a: f64) -> Self {
        Self::axis_angle(Vec3::new(0.0, 0.0, 1.0), a)
    }

    /// The inverse rotation.
    #[must_use]
    pub fn conj(self) -> Self {
        Self {
            w: self.w,
            x: -self.x,
            y: -self.y,
            z: -self.z,
        }
    }

    /// Rotates `v` (body → world for a body orientation).
    #[must_use]
    pub fn rotate(self, v: Vec3) -> Vec3 {
        let u = Vec3::new(self.x, self.y, self.z);
        let t = u.cross(v) * 2.0;
        v + t * self.w + u.cross(t)
    }

    /// Renormalized (guards against drift from repeated products).
    #[must_use]
    pub fn normalized(self) -> Self {
        let n = (self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z).sqrt();
        Self {
            w: self.w / n,
            x: self.x / n,
            y: self.y / n,
            z: self.z / n,
        }
    }

    /// The rotation vector (axis × angle, rad) of this rotation, shortest way round.
    #[must_use]
    pub fn to_rotation_vector(self) -> Vec3 {
        let q = if self.w < 0.0 {
            Self {
                w: -self.w,
                x: -self.x,
                y: -self.y,
                z: -self.z,
            }
        } else {
            self
        };
        let s = (q.x * q.x + q.y * q.y + q.z * q.z).sqrt();
        if s < 1e-12 {
            return Vec3::new(2.0 * q.x, 2.0 * q.y, 2.0 * q.z);
        }
        let angle = 2.0 * s.atan2(q.w);
        Vec3::new(q.x, q.y, q.z) * (angle / s)
    }

    /// The rotation whose rotation vector is `v`.
    #[must_use]
    pub fn from_rotation_vector(v: Vec3) -> Self {
        let angle = v.norm();
        if angle < 1e-12 {
            return Self {
                w: 1.0,
                x: 0.5 * v.x,
                y: 0.5 * v.y,
                z: 0.5 * v.z,
            }
            .normalized();
        }
        Self::axis_angle(v * (1.0 / angle), angle)
    }

    /// Euler angles (roll x, pitch y, yaw z; ZYX convention, as Movella writes `Euler_X..Z`), degrees.
    #[must_use]
    pub fn to_euler_deg(self) -> Vec3 {
        let (w, x, y, z) = (self.w, self.x, self.y, self.z);
        let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
        let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
        let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
        Vec3::new(roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees())
    }
}

impl Mul for Quat {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        Self {
            w: self.w * o.w - self.x * o.x - self.y * o.y - self.z * o.z,
            x: self.w * o.x + self.x * o.w + self.y * o.z - self.z * o.y,
            y: self.w * o.y - self.x * o.z + self.y * o.w + self.z * o.x,
            z: self.w * o.z + self.x * o.y - self.y * o.x + self.z * o.w,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).norm() < 1e-12
    }

    #[test]
    fn rotations_compose_and_invert() {
        let q = Quat::rz(std::f64::consts::FRAC_PI_2);
        assert!(close(
            q.rotate(Vec3::new(1.0, 0.0, 0.0)),
            Vec3::new(0.0, 1.0, 0.0)
        ));
        let p = Quat::ry(0.3) * Quat::rx(-0.7);
        let v = Vec3::new(0.2, -1.0, 3.0);
        assert!(close(p.conj().rotate(p.rotate(v)), v));
        assert!(close((p * q).rotate(v), p.rotate(q.rotate(v))));
        let r = Vec3::new(0.1, -0.4, 0.25);
        assert!(close(Quat::from_rotation_vector(r).to_rotation_vector(), r));
        let e = (Quat::rz(0.5) * Quat::ry(0.2) * Quat::rx(-0.3)).to_euler_deg();
        assert!(close(
            e,
            Vec3::new(
                (-0.3f64).to_degrees(),
                0.2f64.to_degrees(),
                0.5f64.to_degrees()
            )
        ));
    }
}
