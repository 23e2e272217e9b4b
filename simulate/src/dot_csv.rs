//! Movella DOT CSV exports, as the DOT app writes them: a `sep=,` line and a preamble of
//! `Key:,value` lines, a header row starting with `PacketCounter`, then one row per
//! packet. `PacketCounter` is 16-bit and `SampleTimeFine` (µs on the device clock) 32-bit,
//! both wrapping; gyroscope in deg/s, accelerations in m/s².

use crate::imu::{Recording, Sample};
use std::fmt::Write as _;

/// Which orientation columns a firmware writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Orientation {
    /// `Quat_W,Quat_X,Quat_Y,Quat_Z`.
    Quaternion,
    /// `Euler_X,Euler_Y,Euler_Z` in degrees.
    Euler,
}

/// File-level details of one export.
#[derive(Clone, Debug)]
pub struct DotHeader {
    /// `DeviceTag`.
    pub tag: String,
    /// `FirmwareVersion`.
    pub firmware: String,
    /// `StartTime` text, e.g. `2026-03-02 09:00:00.000 (UTC)`.
    pub start_time: String,
    /// Orientation columns.
    pub orientation: Orientation,
    /// Whether the export begins with the all-zero row some firmware writes.
    pub zero_first_row: bool,
}

/// Renders a whole export.
#[must_use]
pub fn render(header: &DotHeader, rec: &Recording) -> String {
    let mut out = String::with_capacity(rec.samples.len() * 150 + 512);
    let _ = writeln!(
        out,
        "sep=,\nDeviceTag:,{}\nFirmwareVersion:,{}\nAppVersion:,2023.6.0\nSyncStatus:,Synced\nOutputRate:,30Hz\nFilterProfile:,General\nMeasurement Mode:,Custom Mode 4\nStartTime:,{}",
        header.tag, header.firmware, header.start_time
    );
    let orientation = match header.orientation {
        Orientation::Quaternion => "Quat_W,Quat_X,Quat_Y,Quat_Z",
        Orientation::Euler => "Euler_X,Euler_Y,Euler_Z",
    };
    let _ = writeln!(
        out,
        "PacketCounter,SampleTimeFine,{orientation},FreeAcc_X,FreeAcc_Y,FreeAcc_Z,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z"
    );
    if header.zero_first_row {
        let zeros = match header.orientation {
            Orientation::Quaternion => 4,
            Orientation::Euler => 3,
        } + 9;
        out.push_str("0,0");
        for _ in 0..zeros {
            out.push_str(",0.000000");
        }
        out.push('\n');
    }
    for s in &rec.samples {
        row(&mut out, s, header.orientation);
    }
    out
}

fn row(out: &mut String, s: &Sample, orientation: Orientation) {
    let _ = write!(out, "{},{}", s.counter % 65_536, s.device_us % (1u64 << 32));
    match orientation {
        Orientation::Quaternion => {
            let q = s.quat;
            let _ = write!(out, ",{:.6},{:.6},{:.6},{:.6}", q.w, q.x, q.y, q.z);
        }
        Orientation::Euler => {
            let e = s.quat.to_euler_deg();
            let _ = write!(out, ",{:.6},{:.6},{:.6}", e.x, e.y, e.z);
        }
    }
    let (f, a, g) = (s.free_acc, s.acc, s.gyr);
    let _ = writeln!(
        out,
        ",{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
        f.x,
        f.y,
        f.z,
        a.x,
        a.y,
        a.z,
        g.x.to_degrees(),
        g.y.to_degrees(),
        g.z.to_degrees()
    );
}
