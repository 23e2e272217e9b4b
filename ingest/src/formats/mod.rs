//! IMU file formats, one module each.

pub mod dot_csv;
pub mod generic_csv;
pub mod labels;
pub mod mcap;
mod number;

pub(crate) use number::parse_f32;
