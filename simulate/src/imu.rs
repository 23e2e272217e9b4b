//! IMU synthesis: what a body-worn sensor measures, sampled on its own clock, with the
//! imperfections of real hardware.
//!
//! For a sensor on segment `s` with orientation `R` (sensor → world) and site position
//! `p(t)`:
//! - accelerometer `= Rᵀ (p̈ − g)`, `g = (0, 0, −9.81)`: specific force in the sensor frame,
//!   gravity included (9.81 m/s² upwards at rest);
//! - free acceleration `= p̈` in the sensor's earth frame (gravity removed);
//! - gyroscope = angular velocity in the sensor frame;
//! - orientation = sensor → earth quaternion.
//!
//! Each 30 Hz sample is the mean over its own sample period (a boxcar anti-alias
//! filter), computed by finite differences of the continuous motion at a 1 ms step —
//! so the gyroscope integrates exactly to the orientation change and a clap's impulse
//! lands in the sample that contains it.

use crate::activities::Style;
use crate::body::{self, Anthropometry};
use crate::math::{Quat, Vec3};
use crate::script::Script;
use narrated_dataset::BodyPosition;
use narrated_dataset::rng::SplitMix64;
use serde::Serialize;

/// Gravity, m/s².
pub const G: f64 = 9.81;
/// Output rate of every simulated sensor, Hz (a Movella DOT rate).
pub const RATE_HZ: f64 = 30.0;

/// A device clock: `device = offset + session · (1 + drift)` (the truth file's schema).
pub use narrated_dataset::truth::TrueClock as Clock;

/// How imperfect the hardware is.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Imperfections {
    /// Accelerometer white noise, m/s² per sample.
    pub acc_noise: f64,
    /// Accelerometer bias standard deviation per axis, m/s².
    pub acc_bias: f64,
    /// Gyroscope white noise, rad/s per sample.
    pub gyr_noise: f64,
    /// Gyroscope bias standard deviation per axis, rad/s.
    pub gyr_bias: f64,
    /// Free-acceleration noise, m/s².
    pub free_noise: f64,
    /// Largest placement misalignment of a sensor on its segment, degrees.
    pub placement_deg: f64,
    /// Packet-drop bursts per second.
    pub drop_rate: f64,
    /// Long outages per second.
    pub outage_rate: f64,
    /// Duplicated packets per second.
    pub duplicate_rate: f64,
}

impl Imperfections {
    /// Typical consumer-grade IMUs over Bluetooth.
    #[must_use]
    pub fn realistic() -> Self {
        Self {
            acc_noise: 0.03,
            acc_bias: 0.05,
            gyr_noise: 0.006,
            gyr_bias: 0.01,
            free_noise: 0.04,
            placement_deg: 8.0,
            drop_rate: 1.0 / 40.0,
            outage_rate: 1.0 / 1800.0,
            duplicate_rate: 1.0 / 600.0,
        }
    }

    /// No noise, no bias, no misplacement, no lost or repeated packets (physics tests).
    #[must_use]
    pub fn ideal() -> Self {
        Self {
            acc_noise: 0.0,
            acc_bias: 0.0,
            gyr_noise: 0.0,
            gyr_bias: 0.0,
            free_noise: 0.0,
            placement_deg: 0.0,
            drop_rate: 0.0,
            outage_rate: 0.0,
            duplicate_rate: 0.0,
        }
    }
}

/// One simulated sensor's identity and hidden truth.
#[derive(Clone, Debug, Serialize)]
pub struct SensorSpec {
    /// Where it is worn.
    pub position: BodyPosition,
    /// Device tag.
    pub tag: String,
    /// Bluetooth MAC.
    pub mac: String,
    /// Its clock.
    pub clock: Clock,
    /// Misalignment sensor → segment (rotation vector, rad).
    pub placement: [f64; 3],
    /// Heading of its earth frame relative to the room's, rad.
    pub earth_yaw: f64,
    /// Accelerometer bias, m/s².
    pub acc_bias: [f64; 3],
    /// Gyroscope bias, rad/s.
    pub gyr_bias: [f64; 3],
    /// Session time the recording starts.
    pub start_s: f64,
    /// Session time the recording ends (early when the sensor fails).
    pub end_s: f64,
    /// Whether the sensor failed (stopped early).
    pub failed: bool,
    /// First packet counter (unwrapped).
    pub first_counter: u64,
}

/// One measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Packet counter, unwrapped.
    pub counter: u64,
    /// Device time, microseconds, unwrapped.
    pub device_us: u64,
    /// Session time it was taken (truth).
    pub t: f64,
    /// Orientation sensor → earth.
    pub quat: Quat,
    /// Free acceleration, earth frame, m/s².
    pub free_acc: Vec3,
    /// Specific force, sensor frame, m/s².
    pub acc: Vec3,
    /// Angular velocity, sensor frame, rad/s.
    pub gyr: Vec3,
}

/// What a sensor recorded, in file order, and what went missing.
#[derive(Clone, Debug, Default)]
pub struct Recording {
    /// Samples as transmitted (a duplicated packet appears twice).
    pub samples: Vec<Sample>,
    /// Lost packets: (first counter, count).
    pub dropped: Vec<(u64, u64)>,
    /// Counters of packets received twice.
    pub duplicated: Vec<u64>,
}

/// Draws a sensor's hidden parameters.
#[must_use]
pub fn draw_spec(
    rng: &mut SplitMix64,
    position: BodyPosition,
    index: usize,
    duration: f64,
    imp: &Imperfections,
) -> SensorSpec {
    let sign = if rng.chance(0.5) { 1.0 } else { -1.0 };
    let drift = sign * rng.range(10.0, 80.0);
    let max = imp.placement_deg.to_radians();
    let mut axis = Vec3::new(rng.normal(), rng.normal(), rng.normal());
    axis = axis * (1.0 / axis.norm().max(1e-9));
    let angle = rng.range(0.3, 1.0) * max;
    let mac_tail = rng.next_u64() & 0xFF_FFFF;
    SensorSpec {
        position,
        tag: format!("DOT-{:02}-{:04X}", index + 1, mac_tail & 0xFFFF),
        mac: format!(
            "D4:22:CD:{:02X}:{:02X}:{:02X}",
            mac_tail >> 16,
            (mac_tail >> 8) & 0xFF,
            mac_tail & 0xFF
        ),
        clock: Clock {
            offset_s: rng.range(120.0, 4000.0),
            drift_ppm: drift,
        },
        placement: [axis.x * angle, axis.y * angle, axis.z * angle],
        earth_yaw: rng.range(-std::f64::consts::PI, std::f64::consts::PI),
        acc_bias: [
            rng.normal() * imp.acc_bias,
            rng.normal() * imp.acc_bias,
            rng.normal() * imp.acc_bias,
        ],
        gyr_bias: [
            rng.normal() * imp.gyr_bias,
            rng.normal() * imp.gyr_bias,
            rng.normal() * imp.gyr_bias,
        ],
        start_s: -rng.range(0.5, 2.0),
        end_s: duration + rng.range(0.5, 2.0),
        failed: false,
        first_counter: rng.below(60_000) as u64,
    }
}

/// Simulates one sensor over the whole session.
#[must_use]
pub fn record(
    script: &Script,
    style: &Style,
    body: &Anthropometry,
    spec: &SensorSpec,
    imp: &Imperfections,
    rng: &mut SplitMix64,
) -> Recording {
    let clock = spec.clock;
    let period_dev = 1.0 / RATE_HZ;
    // The device samples on its own grid; first tick at or after the start.
    let first_tick = (clock.device(spec.start_s) / period_dev).ceil();
    let last_tick = (clock.device(spec.end_s) / period_dev).floor();
    let n = (last_tick - first_tick).max(0.0) as u64;
    let placement = Quat::from_rotation_vector(Vec3::new(
        spec.placement[0],
        spec.placement[1],
        spec.placement[2],
    ));
    let yaw = Quat::rz(spec.earth_yaw);
    let idx = spec.position.index();
    let h = 1e-3;
    let w = period_dev / (1.0 + clock.drift_ppm * 1e-6);
    let state =
        |t: f64| body::forward_kinematics(&script.pose_at(t, style, body), body).segments[idx];
    let v3 = |a: [f64; 3]| Vec3::new(a[0], a[1], a[2]);
    let noise = |rng: &mut SplitMix64, s: f64| {
        Vec3::new(rng.normal() * s, rng.normal() * s, rng.normal() * s)
    };

    let mut rec = Recording::default();
    let mut drop_left = 0u64;
    let mut drop_start = 0u64;
    for k in 0..=n {
        let counter = spec.first_counter + k;
        // Bluetooth: bursts of lost packets, rare long outages.
        if drop_left == 0 && k > 0 {
            if rng.chance(imp.drop_rate / RATE_HZ) {
                drop_left = 1 + (rng.unit().ln() / 0.6f64.ln()).floor() as u64;
            } else if rng.chance(imp.outage_rate / RATE_HZ) {
                drop_left = (rng.range(1.0, 5.0) * RATE_HZ) as u64;
            }
            drop_start = counter;
        }
        if drop_left > 0 {
            drop_left -= 1;
            if drop_left == 0 || k == n {
                rec.dropped.push((drop_start, counter - drop_start + 1));
            }
            continue;
        }
        let tau = (first_tick + k as f64) * period_dev;
        let t = clock.session(tau);
        let (sa, sb, sc, sd) = (
            state(t - 0.5 * w - h),
            state(t - 0.5 * w + h),
            state(t + 0.5 * w - h),
            state(t + 0.5 * w + h),
        );
        let now = state(t);
        let v1 = (sb.position - sa.position) * (1.0 / (2.0 * h));
        let v2 = (sd.position - sc.position) * (1.0 / (2.0 * h));
        let a_world = (v2 - v1) * (1.0 / w);
        let r_now = now.orientation * placement;
        let rel = (sb.orientation * placement).conj() * (sd.orientation * placement);
        let gyr =
            rel.to_rotation_vector() * (1.0 / w) + v3(spec.gyr_bias) + noise(rng, imp.gyr_noise);
        let acc = r_now.conj().rotate(a_world + Vec3::new(0.0, 0.0, G))
            + v3(spec.acc_bias)
            + noise(rng, imp.acc_noise);
        let free_acc = yaw.rotate(a_world) + noise(rng, imp.free_noise);
        let sample = Sample {
            counter,
            device_us: (tau * 1e6).round() as u64,
            t,
            quat: (yaw * r_now).normalized(),
            free_acc,
            acc,
            gyr,
        };
        rec.samples.push(sample);
        if rng.chance(imp.duplicate_rate / RATE_HZ) {
            rec.samples.push(sample);
            rec.duplicated.push(counter);
        }
    }
    rec
}
