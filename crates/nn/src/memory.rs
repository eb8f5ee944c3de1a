//! libtorch's out-of-memory failures as an error that names the batch size and the free
//! memory, instead of a panic.
//!
//! tch's infallible tensor operations turn a C++ exception into a Rust panic, so a CUDA
//! allocation failure (`CUDA out of memory. Tried to allocate …`) or the CPU allocator's
//! (`DefaultCPUAllocator: can't allocate memory …`) in the middle of a forward or backward
//! pass would otherwise end the program with a panic message and a backtrace hint.
//! [`guard`] runs such a step, catches exactly these failures and returns
//! [`NnError::OutOfMemory`]; any other panic continues unchanged (with its usual message).
//! The checkpoint on disk is untouched: a training step that runs out of memory has not
//! changed it, and the run can be resumed with a smaller batch or on another device.

use std::any::Any;
use std::cell::Cell;
use std::panic::{self, AssertUnwindSafe};
use std::sync::Once;

use tch::Device;

use crate::error::{NnError, Result};

thread_local! {
    /// Whether this thread is inside [`guard`]: its out-of-memory panics are reported as
    /// errors, so the panic hook stays silent about them.
    static GUARDED: Cell<bool> = const { Cell::new(false) };
}

static HOOK: Once = Once::new();

/// Runs `step` (a forward/backward pass of `batch_size` frames on `device`; `what` says which,
/// e.g. "training step") and turns libtorch's out-of-memory failure into
/// [`NnError::OutOfMemory`], with the memory free on the device at that moment. An error
/// `step` returns that is an out-of-memory [`NnError::Torch`] becomes the same error; every
/// other error and panic passes through unchanged.
pub fn guard<T>(
    device: Device,
    what: &str,
    batch_size: usize,
    step: impl FnOnce() -> Result<T>,
) -> Result<T> {
    install_hook();
    let outer = GUARDED.replace(true);
    let r = panic::catch_unwind(AssertUnwindSafe(step));
    GUARDED.set(outer);
    let oom = |message: &str| NnError::OutOfMemory {
        device: crate::train::device_name(device),
        what: what.to_string(),
        batch_size,
        free: free_memory(device),
        message: first_sentence(message),
    };
    match r {
        Ok(Err(NnError::Torch { source, .. })) if is_out_of_memory(&source.to_string()) => {
            Err(oom(&source.to_string()))
        }
        Ok(r) => r,
        Err(payload) => match payload_text(payload.as_ref()) {
            Some(text) if is_out_of_memory(&text) => Err(oom(&text)),
            _ => panic::resume_unwind(payload),
        },
    }
}

/// Whether a libtorch message is an allocation failure (CUDA's caching allocator, the CUDA
/// runtime, or the CPU allocator).
pub fn is_out_of_memory(message: &str) -> bool {
    let m = message.to_ascii_lowercase();
    m.contains("out of memory") || m.contains("can't allocate memory")
}

/// The memory free on `device`, in words: `"1.2 GiB of 79.1 GiB free"` (CUDA: from
/// `nvidia-smi`; CPU: `MemAvailable` of `/proc/meminfo`), or `"free memory unknown"`.
pub fn free_memory(device: Device) -> String {
    match free_bytes(device) {
        Some((free, total)) => format!("{} of {} free", gib(free), gib(total)),
        None => "free memory unknown".into(),
    }
}

/// `(free, total)` bytes of `device` (as [`free_memory`]), when known.
pub fn free_bytes(device: Device) -> Option<(u64, u64)> {
    match device {
        Device::Cuda(n) => cuda_free_mib(n).map(|(f, t)| (f * 1024 * 1024, t * 1024 * 1024)),
        _ => std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|s| meminfo_free_bytes(&s)),
    }
}

/// `bytes` in GiB with one decimal: `"1.2 GiB"`.
pub fn gib(bytes: u64) -> String {
    format!("{:.1} GiB", bytes as f64 / (1u64 << 30) as f64)
}

/// `(MemAvailable, MemTotal)` in bytes from the text of `/proc/meminfo`.
fn meminfo_free_bytes(meminfo: &str) -> Option<(u64, u64)> {
    let field = |name: &str| {
        meminfo
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|rest| {
                rest.trim()
                    .trim_end_matches("kB")
                    .trim()
                    .parse::<u64>()
                    .ok()
            })
            .map(|kib| kib * 1024)
    };
    Some((field("MemAvailable:")?, field("MemTotal:")?))
}

/// Free and total MiB of GPU `n` from `nvidia-smi`.
fn cuda_free_mib(n: usize) -> Option<(u64, u64)> {
    let line = crate::backend::nvidia_smi_query(n, "memory.free,memory.total", true)?;
    let (free, total) = line.split_once(',')?;
    Some((free.trim().parse().ok()?, total.trim().parse().ok()?))
}

/// libtorch's message up to its first sentence break after the allocation size (its CUDA
/// message goes on with allocator advice over several lines).
fn first_sentence(message: &str) -> String {
    // tch's panic wraps the C++ message as `Torch("…")`, newlines escaped; keep the inside,
    // up to the first line break (libtorch's C++ stack follows it).
    let inner = message
        .split_once("Torch(\"")
        .map_or(message, |(_, rest)| rest);
    let line = inner.split("\\n").next().unwrap_or("");
    let line = line
        .lines()
        .next()
        .unwrap_or("")
        .trim()
        .trim_end_matches("\")");
    let mut s: String = line.chars().take(300).collect();
    if s.len() < line.len() {
        s.push('…');
    }
    s
}

/// The text of a panic payload (`panic!` with a literal or a formatted message).
fn payload_text(payload: &(dyn Any + Send)) -> Option<String> {
    payload
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
}

/// Wraps the panic hook once: inside [`guard`], out-of-memory panics print nothing (they
/// become an error the caller reports); every other panic prints as before.
fn install_hook() {
    HOOK.call_once(|| {
        let previous = panic::take_hook();
        panic::set_hook(Box::new(move |info| {
            let quiet =
                GUARDED.get() && payload_text(info.payload()).is_some_and(|t| is_out_of_memory(&t));
            if !quiet {
                previous(info);
            }
        }));
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Kind, Tensor};

    /// A real allocation failure of libtorch's CPU allocator: 2^48 bytes is more than the
    /// x86-64 (and arm64) user address space, so it fails whatever the overcommit policy.
    fn allocate_too_much() -> Tensor {
        Tensor::zeros([1i64 << 46], (Kind::Float, Device::Cpu))
    }

    #[test]
    fn an_allocation_failure_is_an_error_naming_the_batch_and_the_free_memory() {
        let e = guard(Device::Cpu, "training step", 4096, || {
            Ok(allocate_too_much())
        })
        .expect_err("2^48 bytes cannot be allocated");
        let NnError::OutOfMemory {
            batch_size, free, ..
        } = &e
        else {
            panic!("not an out-of-memory error: {e}");
        };
        assert_eq!(*batch_size, 4096);
        let text = e.to_string();
        assert!(text.contains("batch size 4096"), "{text}");
        assert!(text.contains("training step"), "{text}");
        assert!(text.contains("can't allocate memory"), "{text}");
        if std::path::Path::new("/proc/meminfo").exists() {
            assert!(free.ends_with("GiB free"), "{free}");
        }
    }

    #[test]
    fn the_fallible_path_gives_the_same_error() {
        let e = guard(Device::Cpu, "evaluation", 8, || {
            Tensor::f_zeros([1i64 << 46], (Kind::Float, Device::Cpu))
                .map_err(|e| NnError::torch("allocating", e))
        })
        .expect_err("cannot be allocated");
        assert!(
            matches!(e, NnError::OutOfMemory { batch_size: 8, .. }),
            "{e}"
        );
    }

    #[test]
    fn other_panics_and_errors_pass_through() {
        let p = panic::catch_unwind(|| {
            guard(Device::Cpu, "step", 1, || -> Result<()> { panic!("a bug") })
        });
        assert_eq!(
            payload_text(p.expect_err("resumed").as_ref()).as_deref(),
            Some("a bug")
        );
        let e = guard(Device::Cpu, "step", 1, || -> Result<()> {
            Err(NnError::EmptyBatch)
        });
        assert!(matches!(e, Err(NnError::EmptyBatch)));
        // The flag is reset: a later panic outside a guard prints as usual.
        assert!(!GUARDED.get());
    }

    #[test]
    fn meminfo_and_messages_parse() {
        let m = "MemTotal:       24000000 kB\nMemFree: 1 kB\nMemAvailable:   12000000 kB\n";
        assert_eq!(
            meminfo_free_bytes(m),
            Some((12_000_000 * 1024, 24_000_000 * 1024))
        );
        assert_eq!(meminfo_free_bytes("MemTotal: 1 kB\n"), None);
        assert!(is_out_of_memory(
            "CUDA out of memory. Tried to allocate 2.00 GiB"
        ));
        assert!(is_out_of_memory("CUDA error: out of memory"));
        assert!(!is_out_of_memory("shape mismatch"));
        let wrapped = "called `Result::unwrap()` on an `Err` value: Torch(\"CUDA out of memory. \
                       Tried to allocate 2.00 GiB\\nException raised from …\")";
        assert_eq!(
            first_sentence(wrapped),
            "CUDA out of memory. Tried to allocate 2.00 GiB"
        );
    }
}
