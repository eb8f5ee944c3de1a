//! Steering models on libtorch (tch): NVIDIA's PilotNet and ResNet-18, the batcher that turns
//! `.steer` frames into tensors, Adam with Keras-style L2 regularisation, checkpoints and
//! PyTorch-compatible safetensors weight files.
//!
//! - [`backend`]: whether libtorch's CUDA backend is loaded, and why the CPU is used.
//! - [`model`]: [`model::SteeringModel`] of either [`model::Arch`], and the one input
//!   normalisation [`model::normalize_batch`].
//! - [`data`]: [`data::SteeringBatcher`] → [`data::SteeringBatch`].
//! - [`memory`]: libtorch's out-of-memory failures as an error naming the batch size.
//! - [`optim`]: [`optim::Adam`], whose state can be saved.
//! - [`checkpoint`]: atomic training checkpoints, and export / import of PyTorch `state_dict`
//!   weights.
//! - [`safetensors`]: the file format both use.
//! - [`saliency`]: Integrated Gradients, gradient, SmoothGrad and VisualBackProp saliency maps
//!   ([`saliency::explain`]), mean maps and `.npy` output.
//! - [`adapt`]: domain-adaptation building blocks: Deep CORAL loss, DANN's gradient reversal,
//!   domain classifier, domain loss and λ schedule, the L2-SP penalty, and AdaBN's batch-norm
//!   statistics.
//!
//! Steering angles are steering-wheel degrees, positive = left, everywhere.
//!
//! ## Reference
//!
//! - M. Bojarski et al., "End to End Learning for Self-Driving Cars", 2016,
//!   [arXiv:1604.07316](https://arxiv.org/abs/1604.07316).
//! - K. He, X. Zhang, S. Ren, J. Sun, "Deep Residual Learning for Image Recognition", CVPR
//!   2016, [arXiv:1512.03385](https://arxiv.org/abs/1512.03385).
//! - D. P. Kingma, J. Ba, "Adam: A Method for Stochastic Optimization", ICLR 2015,
//!   [arXiv:1412.6980](https://arxiv.org/abs/1412.6980).
#![deny(missing_docs)]

pub mod adapt;
pub mod backend;
pub mod checkpoint;
pub mod data;
pub mod device;
pub mod error;
pub mod eval;
mod eval_preprocessing;
mod eval_text;
pub mod memory;
pub mod model;
pub mod onnx;
pub mod optim;
mod predict;
pub mod run_folder;
pub mod safetensors;
pub mod saliency;
pub mod train;

pub use checkpoint::{
    CheckpointMeta, ImportReport, TrainState, export_safetensors, import_safetensors,
    load_checkpoint, load_model, read_checkpoint_meta, save_checkpoint,
};
pub use data::{BatchItem, SteeringBatch, SteeringBatcher};
pub use error::{NnError, Result};
pub use model::{
    Activation, Arch, ModelConfig, PilotNetConfig, Precision, PrecisionChoice, SteeringModel,
    normalize_batch,
};
pub use optim::{Adam, AdamConfig};
pub use predict::{BatchPredictor, DRIVE_BATCH};

/// Number of threads libtorch uses for intra-op parallelism.
pub fn libtorch_threads() -> i32 {
    tch::get_num_threads()
}

/// The environment variable that, set to anything, leaves glibc malloc's defaults alone
/// (see [`keep_freed_memory`]).
pub const SYSTEM_MALLOC_ENV: &str = "STEERLAB_SYSTEM_MALLOC";

/// Makes glibc's malloc keep freed memory for reuse instead of handing it back to the kernel:
/// every size is served from the heap (`M_MMAP_MAX = 0`) and the heap is never trimmed
/// (`M_TRIM_THRESHOLD` = 2 GiB, the largest value). Call it first thing in `main`; returns whether it applied
/// (glibc on Linux, and [`SYSTEM_MALLOC_ENV`] unset).
///
/// libtorch allocates every activation and gradient afresh at each training step, and with
/// glibc's defaults each allocation above 32 MiB is a new `mmap` whose pages fault in again
/// (b128 PilotNet: about 40,000 page faults a step). Measured on this project's 2-core Xeon,
/// PilotNet b128 training step at 2 threads: 787 → 1,051 img/s, page faults 1.94 M → 0.20 M
/// over the same 48 steps (`bench/compare`'s `pilotnet_train`; PyTorch run with the same two
/// settings through `GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=…`
/// speeds up the same way, 710 → 1,043 img/s). The cost: the process keeps its peak heap
/// until it exits, which for a training or evaluation process is its working set anyway.
pub fn keep_freed_memory() -> bool {
    if std::env::var_os(SYSTEM_MALLOC_ENV).is_some() {
        return false;
    }
    mallopt_keep()
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(unsafe_code)]
fn mallopt_keep() -> bool {
    // SAFETY: mallopt only changes glibc allocator parameters; it is called before any thread
    // that allocates is started and takes no pointers.
    unsafe {
        libc::mallopt(libc::M_MMAP_MAX, 0) == 1
            && libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX) == 1
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn mallopt_keep() -> bool {
    false
}

#[cfg(test)]
pub(crate) mod test_util {
    //! Tiny `.steer` fixtures for the unit tests.

    use steerlab_data::SteerDataset;
    use steerlab_data::test_util::TinySteer;

    /// A dataset of `n` 3×66×200 frames with pseudo-random pixels and steering
    /// `(i − 1.5)·3.5` degrees, in a temporary folder (kept alive by the returned guard).
    pub fn tiny_dataset(n: usize) -> (tempfile::TempDir, SteerDataset) {
        tiny_dataset_sized(n, 200, 66)
    }

    /// Like [`tiny_dataset`] with frames `width`×`height`.
    pub fn tiny_dataset_sized(
        n: usize,
        width: u32,
        height: u32,
    ) -> (tempfile::TempDir, SteerDataset) {
        TinySteer::new(n)
            .size(width, height)
            .source("unit test")
            .image(|i, img| {
                let mut state = 0x9E37_79B9_7F4A_7C15u64 ^ (i as u64 + 1);
                for b in img.iter_mut() {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    *b = (state >> 24) as u8;
                }
            })
            .steering(|i, _| (i as f32 - 1.5) * 3.5)
            .open_in_temp_dir("tiny.steer")
    }
}
