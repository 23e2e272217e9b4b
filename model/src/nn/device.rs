//! Where tensors live, and the process-wide settings that make runs repeatable.

use crate::{Error, Result};
use std::str::FromStr;

/// `--device`: `auto` takes the first CUDA device when libtorch has one, else the CPU.
///
/// CUDA needs a CUDA build of libtorch (the full `torch==2.13.0` wheel and its NVIDIA
/// dependencies) and the `cuda` cargo feature, which links `libtorch_cuda` (see
/// `model/build.rs`); the CPU-only libtorch that set-up installs reports no device.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DeviceChoice {
    /// CUDA when available, else CPU.
    #[default]
    Auto,
    /// The CPU.
    Cpu,
    /// A CUDA device by index.
    Cuda(usize),
}

impl FromStr for DeviceChoice {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(Self::Auto),
            "cpu" => Ok(Self::Cpu),
            "cuda" => Ok(Self::Cuda(0)),
            _ => s
                .strip_prefix("cuda:")
                .and_then(|n| n.parse().ok())
                .map(Self::Cuda)
                .ok_or_else(|| {
                    Error::Invalid(format!("device `{s}`: expected auto, cpu, cuda or cuda:N"))
                }),
        }
    }
}

impl DeviceChoice {
    /// The libtorch device, or an error when CUDA was asked for and is not there.
    pub fn resolve(self) -> Result<tch::Device> {
        match self {
            Self::Auto => Ok(tch::Device::cuda_if_available()),
            Self::Cpu => Ok(tch::Device::Cpu),
            Self::Cuda(i) => {
                let n = tch::Cuda::device_count();
                if (i as i64) < n {
                    Ok(tch::Device::Cuda(i))
                } else {
                    Err(Error::Invalid(format!(
                        "cuda:{i} asked for, libtorch sees {n} CUDA device(s) (a CPU-only libtorch, \
                         or a build without the `cuda` feature, sees none)"
                    )))
                }
            }
        }
    }
}

/// Seeds libtorch's generators (CPU and CUDA) so initialisation and sampling repeat.
pub fn seed(seed: u64) {
    tch::manual_seed(seed as i64);
    if tch::Cuda::is_available() {
        tch::Cuda::manual_seed_all(seed);
    }
}

/// Intra-op threads for CPU kernels (`--threads`; 0 keeps libtorch's default, one per core).
pub fn set_threads(threads: usize) {
    if threads > 0 {
        tch::set_num_threads(threads as i32);
    }
}
