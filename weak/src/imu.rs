//! Weak labels from the IMUs: the classic Acti4-style rules (Skotte et al. 2014), per 1 s
//! epoch over a centred 2 s window.
//!
//! | tier | label | rule |
//! |---|---|---|
//! | `imu.locomotion` | `walk` / `run` | a leg sensor (shin, foot, else thigh) moves periodically: std of its acceleration magnitude ≥ 0.8 m/s² with a normalized autocorrelation ≥ 0.4 at a step or stride lag of 0.3–1.6 s (≥ 0.25 when the std ≥ 2 m/s², so that the first and last steps of a short walk, whose window also holds standing, still count); `run` when the std ≥ 9 m/s² (≈ 0.9 g; walking stays below 7 m/s² on the shin, running above 11) |
//! | `imu.posture` | `lie` / `sit` / `stand` | not moving on: trunk (chest, else pelvis) inclination ≥ 60° → `lie`; else thigh inclination ≥ 45° → `sit`; else `stand` |
//! | `imu.activity` | `static` / `dynamic` | the largest std of any sensor's acceleration magnitude < 0.6 m/s² → `static` |
//! | `imu.jump` | `jump` | the trunk's magnitude below 0.35 g for ≥ 3 samples, then above 2 g within 0.6 s |
//!
//! Inclinations are angles between the window's mean acceleration (gravity, mostly) and
//! the sensor's *upright reference*: its mean direction over the epochs found walking
//! (Acti4 calibrates on walking: the body is upright then, whatever the strap did), else
//! over the session's first 2 s (the sync protocol starts standing still). Thresholds are
//! those of Acti4 (45° thigh, 60–65° trunk) and, for the motion levels, chosen on
//! simulated sessions and documented here; confidences grow with the margin to the
//! threshold, from 0.5 at it to 1.0 twenty degrees (or a doubling) away.

use narrated_dataset::{
    BodyPosition, ChannelGroup, ImuTable, Interval, PositionChannels, WeakLabel,
};

/// Standard gravity, m/s².
const G: f64 = 9.806_65;
/// Epoch hop and window, s.
const HOP_S: f64 = 1.0;
const WINDOW_S: f64 = 2.0;
/// Thresholds (see the module docs).
const THIGH_SIT_DEG: f64 = 45.0;
const TRUNK_LIE_DEG: f64 = 60.0;
const WALK_STD: f64 = 0.8;
const VIGOROUS_STD: f64 = 2.0;
const VIGOROUS_R: f64 = 0.25;
const RUN_STD: f64 = 9.0;
const PERIODIC_R: f64 = 0.4;
const STATIC_STD: f64 = 0.6;
const FREE_FALL_G: f64 = 0.35;
const IMPACT_G: f64 = 2.0;

/// Acceleration of one sensor, NaN where masked.
struct Acc<'a> {
    x: &'a [f32],
    y: &'a [f32],
    z: &'a [f32],
}

impl<'a> Acc<'a> {
    fn of(p: &'a PositionChannels) -> Option<Self> {
        Some(Self {
            x: p.channel(ChannelGroup::Acc, 0)?,
            y: p.channel(ChannelGroup::Acc, 1)?,
            z: p.channel(ChannelGroup::Acc, 2)?,
        })
    }

    fn magnitude(&self, i: usize) -> f64 {
        let (x, y, z) = (
            f64::from(self.x[i]),
            f64::from(self.y[i]),
            f64::from(self.z[i]),
        );
        (x * x + y * y + z * z).sqrt()
    }

    /// Mean vector over `[a, b)`, unit length; `None` when fewer than half are valid.
    fn mean_direction(&self, a: usize, b: usize) -> Option<[f64; 3]> {
        let (mut s, mut n) = ([0.0; 3], 0usize);
        for i in a..b {
            if self.x[i].is_finite() && self.y[i].is_finite() && self.z[i].is_finite() {
                s[0] += f64::from(self.x[i]);
                s[1] += f64::from(self.y[i]);
                s[2] += f64::from(self.z[i]);
                n += 1;
            }
        }
        let norm = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
        (2 * n >= b - a && norm > 0.0).then(|| [s[0] / norm, s[1] / norm, s[2] / norm])
    }

    /// Valid magnitudes over `[a, b)`.
    fn magnitudes(&self, a: usize, b: usize) -> Vec<f64> {
        (a..b)
            .map(|i| self.magnitude(i))
            .filter(|m| m.is_finite())
            .collect()
    }
}

fn std(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return 0.0;
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
}

/// The best normalized autocorrelation of `v` over lags `[lo, hi]` samples, and its lag.
fn periodicity(v: &[f64], lo: usize, hi: usize) -> (f64, usize) {
    let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
    let d: Vec<f64> = v.iter().map(|x| x - m).collect();
    let e0: f64 = d.iter().map(|x| x * x).sum();
    if e0 <= 0.0 {
        return (0.0, 0);
    }
    (lo..=hi.min(d.len().saturating_sub(1)))
        .map(|lag| {
            let r: f64 = d.iter().zip(&d[lag..]).map(|(a, b)| a * b).sum();
            (r / e0 * d.len() as f64 / (d.len() - lag) as f64, lag)
        })
        .fold((0.0, 0), |best, x| if x.0 > best.0 { x } else { best })
}

fn angle_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    (a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

/// Confidence from a margin relative to a scale: 0.5 at the threshold, 1.0 a scale away.
fn confidence(margin: f64, scale: f64) -> f32 {
    (0.5 + 0.5 * (margin.abs() / scale).min(1.0)) as f32
}

fn first<'a>(imu: &'a ImuTable, positions: &[BodyPosition]) -> Option<(BodyPosition, Acc<'a>)> {
    positions
        .iter()
        .find_map(|p| imu.at(*p).and_then(Acc::of).map(|a| (*p, a)))
}

/// One epoch's findings.
#[derive(Clone, Debug, Default)]
struct Epoch {
    locomotion: Option<(&'static str, f32)>,
    posture: Option<(&'static str, f32)>,
    activity: Option<(&'static str, f32)>,
}

/// Which sensors the rules used, for the report.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ImuRuleSensors {
    /// Sensor for locomotion.
    pub leg: Option<BodyPosition>,
    /// Sensor for sitting.
    pub thigh: Option<BodyPosition>,
    /// Sensor for lying and jumps.
    pub trunk: Option<BodyPosition>,
    /// Where the upright reference came from: `walking` or `initial stand`.
    pub reference: String,
}

/// Derives the IMU weak labels of a session; consecutive epochs with one label merge.
#[must_use]
pub fn label(imu: &ImuTable) -> (Vec<WeakLabel>, ImuRuleSensors) {
    let fs = imu.sample_rate_hz;
    let n = imu.t_ns.len();
    let (hop, win) = (
        (HOP_S * fs).round() as usize,
        (WINDOW_S * fs).round() as usize,
    );
    if n < win || hop == 0 {
        return (Vec::new(), ImuRuleSensors::default());
    }
    let leg = first(
        imu,
        &[
            BodyPosition::ShinRight,
            BodyPosition::ShinLeft,
            BodyPosition::FootRight,
            BodyPosition::FootLeft,
            BodyPosition::ThighRight,
            BodyPosition::ThighLeft,
        ],
    );
    let thigh = first(imu, &[BodyPosition::ThighRight, BodyPosition::ThighLeft]);
    let trunk = first(imu, &[BodyPosition::Chest, BodyPosition::Pelvis]);
    let all: Vec<Acc<'_>> = imu.positions.iter().filter_map(Acc::of).collect();
    let centres: Vec<usize> = (win / 2..=n - win / 2).step_by(hop).collect();
    let window = |c: usize| (c - win / 2, (c + win / 2).min(n));
    let (mut epochs, walking) = motion(leg.as_ref().map(|l| &l.1), &all, &centres, &window, fs);
    // Upright references.
    let reference = |acc: &Acc<'_>| -> (Option<[f64; 3]>, &'static str) {
        let walk: Vec<[f64; 3]> = centres
            .iter()
            .zip(&walking)
            .filter(|(_, w)| **w)
            .filter_map(|(&c, _)| {
                let (a, b) = window(c);
                acc.mean_direction(a, b)
            })
            .collect();
        if walk.len() >= 3 {
            let s = walk
                .iter()
                .fold([0.0; 3], |s, d| [s[0] + d[0], s[1] + d[1], s[2] + d[2]]);
            let norm = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
            return (Some([s[0] / norm, s[1] / norm, s[2] / norm]), "walking");
        }
        (acc.mean_direction(0, win), "initial stand")
    };
    let thigh_ref = thigh.as_ref().map(|(_, a)| reference(a));
    let trunk_ref = trunk.as_ref().map(|(_, a)| reference(a));
    let sensors = ImuRuleSensors {
        leg: leg.as_ref().map(|l| l.0),
        thigh: thigh.as_ref().map(|l| l.0),
        trunk: trunk.as_ref().map(|l| l.0),
        reference: thigh_ref.or(trunk_ref).map_or("none", |r| r.1).to_owned(),
    };
    for (k, &c) in centres.iter().enumerate() {
        if epochs[k].locomotion.is_some() {
            continue;
        }
        let (a, b) = window(c);
        let incl = |s: &Option<(BodyPosition, Acc<'_>)>, r: Option<(Option<[f64; 3]>, &str)>| {
            let (_, acc) = s.as_ref()?;
            let r = r?.0?;
            acc.mean_direction(a, b).map(|d| angle_deg(d, r))
        };
        let trunk_deg = incl(&trunk, trunk_ref);
        let thigh_deg = incl(&thigh, thigh_ref);
        epochs[k].posture = match (trunk_deg, thigh_deg) {
            (Some(t), _) if t >= TRUNK_LIE_DEG => {
                Some(("lie", confidence(t - TRUNK_LIE_DEG, 20.0)))
            }
            (_, Some(h)) if h >= THIGH_SIT_DEG => {
                Some(("sit", confidence(h - THIGH_SIT_DEG, 20.0)))
            }
            (_, Some(h)) => Some(("stand", confidence(THIGH_SIT_DEG - h, 20.0))),
            _ => None,
        };
    }
    let t = |i: usize| imu.t_ns[i.min(n - 1)];
    let span = |k: usize| {
        let c = centres[k];
        (t(c.saturating_sub(hop / 2)), t(c + hop - hop / 2))
    };
    let mut out = Vec::new();
    merge(&epochs, |e| e.locomotion, "imu.locomotion", &span, &mut out);
    merge(&epochs, |e| e.posture, "imu.posture", &span, &mut out);
    merge(&epochs, |e| e.activity, "imu.activity", &span, &mut out);
    if let Some((_, acc)) = &trunk {
        out.extend(jumps(acc, &imu.t_ns, fs));
    }
    out.sort_by(|a, b| (a.interval.start, &a.source).cmp(&(b.interval.start, &b.source)));
    (out, sensors)
}

/// Activity level and locomotion per epoch, and which epochs are walking.
fn motion(
    leg: Option<&Acc<'_>>,
    all: &[Acc<'_>],
    centres: &[usize],
    window: &impl Fn(usize) -> (usize, usize),
    fs: f64,
) -> (Vec<Epoch>, Vec<bool>) {
    let (lag_lo, lag_hi) = ((0.3 * fs) as usize, (1.6 * fs) as usize);
    let mut epochs = vec![Epoch::default(); centres.len()];
    let mut walking = vec![false; centres.len()];
    for (k, &c) in centres.iter().enumerate() {
        let (a, b) = window(c);
        let stds: Vec<f64> = all.iter().map(|s| std(&s.magnitudes(a, b))).collect();
        let level = stds.iter().copied().fold(0.0, f64::max);
        if !stds.is_empty() {
            epochs[k].activity = Some(if level < STATIC_STD {
                ("static", confidence(STATIC_STD - level, STATIC_STD))
            } else {
                ("dynamic", confidence(level - STATIC_STD, STATIC_STD))
            });
        }
        if let Some(acc) = leg {
            let m = acc.magnitudes(a, b);
            let s = std(&m);
            if m.len() * 2 >= b - a && s >= WALK_STD {
                let (r, lag) = periodicity(&m, lag_lo, lag_hi);
                let periodic = r >= PERIODIC_R || (s >= VIGOROUS_STD && r >= VIGOROUS_R);
                if periodic && lag > 0 {
                    // Cadence from the lag is ambiguous (a leg's magnitude repeats every
                    // step or every stride), so running is told by intensity alone.
                    let run = s >= RUN_STD;
                    epochs[k].locomotion = Some(if run {
                        ("run", confidence(s - RUN_STD, RUN_STD))
                    } else {
                        ("walk", confidence(r - PERIODIC_R, 0.3))
                    });
                    walking[k] = !run;
                }
            }
        }
    }
    (epochs, walking)
}

/// Merges runs of equal labels into weak labels (mean confidence).
fn merge(
    epochs: &[Epoch],
    get: impl Fn(&Epoch) -> Option<(&'static str, f32)>,
    source: &str,
    span: &impl Fn(usize) -> (i64, i64),
    out: &mut Vec<WeakLabel>,
) {
    let mut k = 0;
    while k < epochs.len() {
        let Some((label, _)) = get(&epochs[k]) else {
            k += 1;
            continue;
        };
        let mut j = k;
        let mut conf = 0.0;
        while j < epochs.len() && get(&epochs[j]).is_some_and(|(l, _)| l == label) {
            conf += get(&epochs[j]).map_or(0.0, |(_, c)| c);
            j += 1;
        }
        let class_key = match label {
            "static" | "dynamic" => None,
            l => Some(l.to_owned()),
        };
        out.push(WeakLabel {
            source: source.to_owned(),
            interval: Interval::new(
                narrated_dataset::Timestamp::from_ns(span(k).0),
                narrated_dataset::Timestamp::from_ns(span(j - 1).1),
            ),
            label: label.to_owned(),
            class_key,
            confidence: conf / (j - k) as f32,
        });
        k = j;
    }
}

/// Free fall then impact on the trunk.
fn jumps(acc: &Acc<'_>, t_ns: &[i64], fs: f64) -> Vec<WeakLabel> {
    let n = t_ns.len();
    let within = (0.6 * fs) as usize;
    let mut out = Vec::new();
    let mut i = 0;
    while i < n {
        let low = |i: usize| acc.magnitude(i) < FREE_FALL_G * G;
        if !low(i) {
            i += 1;
            continue;
        }
        let start = i;
        while i < n && low(i) {
            i += 1;
        }
        if i - start < 3 {
            continue;
        }
        let peak = (i..(i + within).min(n))
            .map(|k| (acc.magnitude(k), k))
            .filter(|(m, _)| m.is_finite())
            .fold((0.0, i), |b, x| if x.0 > b.0 { x } else { b });
        if peak.0 >= IMPACT_G * G {
            let end = (peak.1 + (0.2 * fs) as usize).min(n - 1);
            out.push(WeakLabel {
                source: "imu.jump".into(),
                interval: Interval::new(
                    narrated_dataset::Timestamp::from_ns(t_ns[start]),
                    narrated_dataset::Timestamp::from_ns(t_ns[end]),
                ),
                label: "jump".into(),
                class_key: Some("jump".into()),
                confidence: confidence(peak.0 / G - IMPACT_G, IMPACT_G),
            });
            i = end + 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use narrated_dataset::Sensor;

    /// A sensor at rest whose gravity direction turns from `a` to `b` halfway.
    fn sensor(position: BodyPosition, n: usize, a: [f32; 3], b: [f32; 3]) -> PositionChannels {
        let g = 9.81;
        let cols = (0..3)
            .map(|k| {
                (0..n)
                    .map(|i| g * if i < n / 2 { a[k] } else { b[k] })
                    .collect()
            })
            .collect();
        PositionChannels {
            sensor: Sensor {
                device_tag: "x".into(),
                mac: None,
                position,
                channels: vec![ChannelGroup::Acc],
            },
            columns: cols,
            valid: vec![true; n],
        }
    }

    #[test]
    fn thigh_tilt_is_sitting_and_trunk_tilt_is_lying() {
        let n = 30 * 20;
        let imu = |positions| ImuTable {
            sample_rate_hz: 30.0,
            t_ns: (0..n as i64).map(|i| i * 1_000_000_000 / 30).collect(),
            positions,
        };
        // Upright, then the thigh horizontal (sitting).
        let (labels, used) = label(&imu(vec![
            sensor(BodyPosition::ThighLeft, n, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]),
            sensor(BodyPosition::Chest, n, [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]),
        ]));
        assert_eq!(used.reference, "initial stand");
        let posture: Vec<&str> = labels
            .iter()
            .filter(|l| l.source == "imu.posture")
            .map(|l| l.label.as_str())
            .collect();
        assert_eq!(posture, ["stand", "sit"]);
        assert!(
            labels
                .iter()
                .all(|l| l.source != "imu.locomotion" && l.source != "imu.jump")
        );
        assert!(
            labels
                .iter()
                .any(|l| l.source == "imu.activity" && l.label == "static")
        );
        // Then the trunk horizontal too (lying).
        let (labels, _) = label(&imu(vec![
            sensor(BodyPosition::ThighLeft, n, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]),
            sensor(BodyPosition::Chest, n, [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]),
        ]));
        let last = labels
            .iter()
            .rev()
            .find(|l| l.source == "imu.posture")
            .unwrap();
        assert_eq!(last.label, "lie");
        assert!(last.confidence > 0.99);
    }
}
