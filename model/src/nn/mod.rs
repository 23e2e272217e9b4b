//! The tensor foundation every ActNarrator stage stands on: libtorch through `tch`.
//!
//! Why libtorch: PyTorch's own kernels and autograd, measured here within ~1.2× of PyTorch
//! per training step on 2 CPU cores (candle was 6–8× slower and its fused norms dropped
//! gradients), and the same code trains on a GPU. What lives here is what every stage
//! needs and `tch` does not give in a resumable, deterministic form:
//!
//! - [`device`]: `--device auto|cpu|cuda[:N]`, seeding, thread count;
//! - [`adam`]: Adam with PyTorch's exact update (L2 weight decay folded into the
//!   gradient, as `torch.optim.Adam(weight_decay=…)`), whose moments are saved with the
//!   checkpoint so a resumed run continues bit for bit;
//! - [`checkpoint`]: safetensors + JSON written atomically (temp file, fsync, rename);
//! - [`run`]: the resumable run folder (config, best weights, last checkpoint, state, log);
//! - [`tensor`]: conversions between tensors and Rust vectors;
//! - [`attention`]: multi-head attention and the pre-norm encoder and decoder layers.

pub mod adam;
pub mod attention;
pub mod checkpoint;
pub mod device;
pub mod inputs;
pub mod run;
pub mod tensor;

pub use adam::Adam;
pub use device::DeviceChoice;
/// The tensor device type the commands pass around (re-exported so callers need no `tch`).
pub use tch::Device;
