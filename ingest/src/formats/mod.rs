//! IMU file formats, one module each.

pub mod dot_csv;
mod number;

pub(crate) use number::parse_f32;
