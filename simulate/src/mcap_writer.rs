//! ROS 2 `sensor_msgs/msg/Imu` recordings in MCAP: one topic per sensor (`/imu/<tag>`),
//! a `ros2msg` schema, CDR-encoded messages, log times on each device's own clock.
//! `sensor_msgs/Imu` has no free-acceleration field, so MCAP streams carry acc, gyro and
//! orientation only — the reader must say so, not invent zeros.

use crate::imu::{Recording, SensorSpec};
use crate::{Error, Result};
use mcap::records::MessageHeader;
use std::collections::BTreeMap;
use std::path::Path;

/// The `ros2msg` schema text of `sensor_msgs/msg/Imu` with its dependencies.
pub const IMU_SCHEMA: &str = "std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
";

/// Little-endian CDR with alignment relative to the payload start (after the 4-byte
/// encapsulation header), as ROS 2 serializes it.
struct Cdr {
    buf: Vec<u8>,
}

impl Cdr {
    fn new() -> Self {
        Self {
            buf: vec![0x00, 0x01, 0x00, 0x00],
        }
    }

    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }

    fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
}

/// Serializes one `sensor_msgs/msg/Imu` message.
#[must_use]
pub fn imu_message(
    stamp_ns: u64,
    frame_id: &str,
    quat_xyzw: [f64; 4],
    gyr: [f64; 3],
    acc: [f64; 3],
) -> Vec<u8> {
    let mut c = Cdr::new();
    c.i32((stamp_ns / 1_000_000_000) as i32);
    c.u32((stamp_ns % 1_000_000_000) as u32);
    c.string(frame_id);
    for v in quat_xyzw {
        c.f64(v);
    }
    let diag = |c: &mut Cdr, v: f64| {
        for i in 0..9 {
            c.f64(if i % 4 == 0 { v } else { 0.0 });
        }
    };
    diag(&mut c, 1e-4);
    for v in gyr {
        c.f64(v);
    }
    diag(&mut c, 3.6e-5);
    for v in acc {
        c.f64(v);
    }
    diag(&mut c, 9e-4);
    c.buf
}

/// Writes every sensor's recording into one MCAP file, messages in log-time order.
pub fn write(path: &Path, sensors: &[(SensorSpec, Recording)]) -> Result<()> {
    let err = |e: mcap::McapError| Error::Output {
        path: path.to_owned(),
        message: e.to_string(),
    };
    let file = std::io::BufWriter::with_capacity(1 << 20, fs_err::File::create(path)?);
    let options = mcap::WriteOptions::new()
        .profile("ros2")
        .library("narrated-simulate");
    let mut writer = options.create(file).map_err(err)?;
    let schema = writer
        .add_schema("sensor_msgs/msg/Imu", "ros2msg", IMU_SCHEMA.as_bytes())
        .map_err(err)?;
    let mut channels = Vec::with_capacity(sensors.len());
    for (spec, _) in sensors {
        let meta = BTreeMap::from([("frame_id".to_owned(), spec.tag.clone())]);
        channels.push(
            writer
                .add_channel(schema, &format!("/imu/{}", spec.tag), "cdr", &meta)
                .map_err(err)?,
        );
    }
    let mut order: Vec<(u64, usize, usize)> = sensors
        .iter()
        .enumerate()
        .flat_map(|(i, (_, rec))| {
            rec.samples
                .iter()
                .enumerate()
                .map(move |(k, s)| (s.device_us * 1000, i, k))
        })
        .collect();
    order.sort_unstable();
    let mut sequence = vec![0u32; sensors.len()];
    for (log_time, i, k) in order {
        let (spec, rec) = &sensors[i];
        let s = &rec.samples[k];
        let data = imu_message(
            log_time,
            &spec.tag,
            [s.quat.x, s.quat.y, s.quat.z, s.quat.w],
            [s.gyr.x, s.gyr.y, s.gyr.z],
            [s.acc.x, s.acc.y, s.acc.z],
        );
        let header = MessageHeader {
            channel_id: channels[i],
            sequence: sequence[i],
            log_time,
            publish_time: log_time,
        };
        sequence[i] = sequence[i].wrapping_add(1);
        writer.write_to_known_channel(&header, &data).map_err(err)?;
    }
    writer.finish().map_err(err)?;
    Ok(())
}
