//! Conversions between tensors and plain Rust data.

use crate::{Error, Result};
use tch::{Device, Kind, Tensor};

/// An f32 tensor of `shape` from row-major `data` on `device`.
pub fn from_f32(data: &[f32], shape: &[i64], device: Device) -> Tensor {
    Tensor::from_slice(data).reshape(shape).to_device(device)
}

/// All values of `t` (any shape, any device) as f32, row-major.
pub fn to_f32(t: &Tensor) -> Result<Vec<f32>> {
    let flat = t
        .detach()
        .to_device(Device::Cpu)
        .to_kind(Kind::Float)
        .contiguous()
        .view(-1);
    Vec::<f32>::try_from(&flat).map_err(|e| Error::Invalid(format!("tensor to f32: {e}")))
}

/// All values of an integer tensor as i64.
pub fn to_i64(t: &Tensor) -> Result<Vec<i64>> {
    let flat = t
        .detach()
        .to_device(Device::Cpu)
        .to_kind(Kind::Int64)
        .contiguous()
        .view(-1);
    Vec::<i64>::try_from(&flat).map_err(|e| Error::Invalid(format!("tensor to i64: {e}")))
}

/// A scalar tensor's value.
#[must_use]
pub fn scalar(t: &Tensor) -> f64 {
    t.detach().to_device(Device::Cpu).double_value(&[])
}
