//! Physics checks of the synthesized IMU signals on ideal (noise-free) sensors.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is the failure report

use narrated_dataset::BodyPosition;
use narrated_dataset::rng::SplitMix64;
use narrated_simulate::activities::Kind;
use narrated_simulate::imu::{self, G, Imperfections, RATE_HZ};
use narrated_simulate::math::{Quat, Vec3};
use narrated_simulate::participant::Participant;
use narrated_simulate::script;

struct Fixture {
    participant: Participant,
    script: script::Script,
}

fn fixture(seed: u64, minutes: f64) -> Fixture {
    let mut rng = SplitMix64::new(seed);
    let participant = Participant::draw(1, &mut rng);
    let script = script::generate(seed, &participant.style(), &participant.body(), minutes);
    Fixture {
        participant,
        script,
    }
}

fn record(f: &Fixture, position: BodyPosition) -> imu::Recording {
    let imp = Imperfections::ideal();
    let mut rng = SplitMix64::new(3);
    let spec = imu::draw_spec(&mut rng, position, 0, f.script.duration, &imp);
    imu::record(
        &f.script,
        &f.participant.style(),
        &f.participant.body(),
        &spec,
        &imp,
        &mut rng,
    )
}

fn samples_within(rec: &imu::Recording, a: f64, b: f64) -> Vec<imu::Sample> {
    rec.samples
        .iter()
        .copied()
        .filter(|s| s.t >= a && s.t < b)
        .collect()
}

#[test]
fn static_segments_read_gravity_only() {
    let f = fixture(11, 3.0);
    let lie = f
        .script
        .segments
        .iter()
        .find(|s| matches!(s.kind, Kind::Stand | Kind::Lie | Kind::Sit) && s.setting.duration > 2.5)
        .unwrap();
    for pos in [
        BodyPosition::Chest,
        BodyPosition::ThighLeft,
        BodyPosition::Head,
    ] {
        let rec = record(&f, pos);
        let window = samples_within(&rec, lie.start + 0.8, lie.end() - 0.8);
        assert!(!window.is_empty());
        for s in &window {
            assert!(
                (s.acc.norm() - G).abs() < 0.15,
                "{pos}: |acc| = {} during {:?}",
                s.acc.norm(),
                lie.kind
            );
            assert!(
                s.free_acc.norm() < 0.15,
                "{pos}: free acc {} during {:?}",
                s.free_acc.norm(),
                lie.kind
            );
            // acc − Rᵀ(−g)… : acc = Rᵀ(free + g_up), with R the sensor→earth quaternion.
            let predicted = s.quat.conj().rotate(s.free_acc + Vec3::new(0.0, 0.0, G));
            assert!((predicted - s.acc).norm() < 1e-6);
        }
    }
}

#[test]
fn accelerometer_equals_free_acceleration_plus_gravity_in_the_sensor_frame() {
    let f = fixture(5, 3.0);
    let rec = record(&f, BodyPosition::WristRight);
    let mut worst: f64 = 0.0;
    for s in &rec.samples {
        let predicted = s.quat.conj().rotate(s.free_acc + Vec3::new(0.0, 0.0, G));
        worst = worst.max((predicted - s.acc).norm());
    }
    // Not exact: the orientation is instantaneous, the accelerations are period means.
    assert!(worst < 0.5, "worst mismatch {worst} m/s²");
    let mean_err: f64 = rec
        .samples
        .iter()
        .map(|s| (s.quat.conj().rotate(s.free_acc + Vec3::new(0.0, 0.0, G)) - s.acc).norm())
        .sum::<f64>()
        / rec.samples.len() as f64;
    assert!(mean_err < 0.02, "mean mismatch {mean_err} m/s²");
}

#[test]
fn gyroscope_integrates_to_the_orientation_change() {
    let f = fixture(9, 2.0);
    for pos in [
        BodyPosition::ForearmRight,
        BodyPosition::ShinLeft,
        BodyPosition::Pelvis,
    ] {
        let rec = record(&f, pos);
        let s = &rec.samples;
        let dt = 1.0 / RATE_HZ;
        // Integrate 10 s of body rates and compare with the reported orientations.
        for start in [100usize, 1500, 2500] {
            let mut q = s[start].quat;
            for k in start + 1..start + 300 {
                // Sample k's rate is the mean over [t_k − T/2, t_k + T/2].
                let w = s[k].gyr;
                let half = Quat::from_rotation_vector(w * (0.5 * dt));
                let prev_half = Quat::from_rotation_vector(s[k - 1].gyr * (0.5 * dt));
                q = (q * prev_half * half).normalized();
            }
            let err = (q.conj() * s[start + 299].quat)
                .to_rotation_vector()
                .norm()
                .to_degrees();
            assert!(
                err < 2.0,
                "{pos}: orientation error {err}° after 10 s from sample {start}"
            );
        }
    }
}

#[test]
fn walking_shows_the_scripted_cadence_in_shin_spectra() {
    let f = fixture(21, 4.0);
    let cadence = f.participant.cadence;
    let walk = f
        .script
        .segments
        .iter()
        .filter(|s| s.kind == Kind::Walk)
        .max_by(|a, b| a.setting.duration.total_cmp(&b.setting.duration))
        .unwrap();
    assert!(
        walk.setting.duration > 3.0,
        "a walk long enough: {}",
        walk.setting.duration
    );
    let rec = record(&f, BodyPosition::ShinLeft);
    let win = samples_within(&rec, walk.start + 0.6, walk.end() - 0.6);
    // The shin swings once per stride: its pitch rate peaks at cadence / 2.
    let x: Vec<f64> = win.iter().map(|s| s.gyr.y).collect();
    let n = x.len();
    let mean = x.iter().sum::<f64>() / n as f64;
    let power = |freq: f64| {
        let (mut re, mut im) = (0.0, 0.0);
        for (k, v) in x.iter().enumerate() {
            let ph = std::f64::consts::TAU * freq * k as f64 / RATE_HZ;
            re += (v - mean) * ph.cos();
            im += (v - mean) * ph.sin();
        }
        re * re + im * im
    };
    let freqs: Vec<f64> = (20..=300).map(|i| f64::from(i) * 0.01).collect();
    let peak = freqs
        .iter()
        .copied()
        .max_by(|a, b| power(*a).total_cmp(&power(*b)))
        .unwrap();
    let stride = cadence / 2.0;
    assert!(
        (peak - cadence).abs() < 0.06 || (peak - stride).abs() < 0.06,
        "shin peak at {peak} Hz; cadence {cadence} steps/s, stride {stride} Hz"
    );
    let mut sorted: Vec<f64> = freqs.iter().map(|f| power(*f)).collect();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    for f0 in [stride, cadence] {
        let local = [f0 - 0.02, f0, f0 + 0.02]
            .map(power)
            .into_iter()
            .fold(0.0, f64::max);
        assert!(
            local > 10.0 * median,
            "no spectral peak at {f0} Hz ({local} vs median {median})"
        );
    }
}

#[test]
fn claps_and_jumps_leave_sharp_spikes_at_the_scripted_instants() {
    let f = fixture(4, 2.0);
    let wrist = record(&f, BodyPosition::WristLeft);
    for &c in &f.script.claps {
        let near = samples_within(&wrist, c - 0.15, c + 0.15);
        let peak = near
            .iter()
            .max_by(|a, b| a.free_acc.norm().total_cmp(&b.free_acc.norm()))
            .unwrap();
        assert!(
            (peak.t - c).abs() < 1.0 / RATE_HZ,
            "clap at {c}, wrist peak at {}",
            peak.t
        );
        assert!(
            peak.free_acc.norm() > 30.0,
            "clap impulse {}",
            peak.free_acc.norm()
        );
    }
    let pelvis = record(&f, BodyPosition::Pelvis);
    for &j in &f.script.jumps {
        let near = samples_within(&pelvis, j - 0.8, j + 0.5);
        let peak = near
            .iter()
            .max_by(|a, b| a.acc.norm().total_cmp(&b.acc.norm()))
            .unwrap();
        assert!(
            (peak.t - j).abs() < 1.0 / RATE_HZ,
            "jump impact at {j}, pelvis peak at {}",
            peak.t
        );
        // Free fall before the impact: the accelerometer reads ~0.
        let flight = near
            .iter()
            .filter(|s| s.t > j - 0.2 && s.t < j - 0.05)
            .map(|s| s.acc.norm())
            .fold(0.0, f64::max);
        assert!(flight < 1.0, "free fall reads {flight} m/s²");
    }
}
