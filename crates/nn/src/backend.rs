//! Which libtorch backends this process has: whether libtorch's CUDA backend
//! (`libtorch_cuda.so`) is loaded, and how many GPUs it sees.
//!
//! libtorch registers its CUDA backend when `libtorch_cuda.so` is loaded. Nothing in the
//! program calls into that library directly, so a linker that drops unused libraries
//! (`--as-needed`, the default for Rust binaries on Linux) would leave it out, and
//! `tch::Cuda::is_available()` would say "no" on a machine with a GPU. The `steerlab` and
//! `steerlab-bench` build scripts therefore link it with `--no-as-needed` whenever the libtorch
//! folder has one (a CPU-only libtorch has none and builds and runs unchanged).

/// The CUDA backend of this process: `Some(true)` when `libtorch_cuda.so` is mapped (Linux,
/// from `/proc/self/maps`), `Some(false)` when it is not, `None` where the maps cannot be
/// read (other systems).
pub fn cuda_backend_loaded() -> Option<bool> {
    let maps = std::fs::read_to_string("/proc/self/maps").ok()?;
    Some(maps_have_cuda_backend(&maps))
}

/// Whether the text of a `/proc/PID/maps` maps `libtorch_cuda.so`.
fn maps_have_cuda_backend(maps: &str) -> bool {
    maps.lines().any(|l| {
        l.split_whitespace()
            .nth(5)
            .and_then(|p| p.rsplit('/').next())
            .is_some_and(|f| f == "libtorch_cuda.so")
    })
}

/// Why the CPU is used when no device was asked for, or why `cuda` is refused: the CUDA
/// backend's state in words (e.g. "libtorch's CUDA backend is loaded but sees no GPU").
pub fn cuda_status() -> String {
    let n = tch::Cuda::device_count();
    match (n, cuda_backend_loaded()) {
        (n, _) if n > 0 => format!("{n} CUDA device(s)"),
        (_, Some(true)) => "libtorch's CUDA backend is loaded but sees no GPU; check the driver \
             with nvidia-smi, and CUDA_VISIBLE_DEVICES"
            .into(),
        (_, Some(false)) => {
            "this libtorch has no CUDA backend (libtorch_cuda.so is not loaded: a CPU-only build)"
                .into()
        }
        (_, None) => "libtorch sees no CUDA device".into(),
    }
}

/// The GPU `device` runs on, as `nvidia-smi` names it with its driver version (e.g.
/// `NVIDIA H100 80GB HBM3, driver 550.54.15`), for provenance; `None` for the CPU or where
/// `nvidia-smi` is missing or fails.
pub fn gpu_description(device: tch::Device) -> Option<String> {
    let tch::Device::Cuda(n) = device else {
        return None;
    };
    let line = nvidia_smi_query(n, "name,driver_version", false)?;
    let (name, driver) = line.rsplit_once(',')?;
    Some(format!("{}, driver {}", name.trim(), driver.trim()))
}

/// The first line of `nvidia-smi --query-gpu=FIELDS --format=csv,noheader[,nounits] --id=N`,
/// trimmed; `None` where `nvidia-smi` is missing or fails.
pub(crate) fn nvidia_smi_query(n: usize, fields: &str, no_units: bool) -> Option<String> {
    let format = if no_units {
        "--format=csv,noheader,nounits"
    } else {
        "--format=csv,noheader"
    };
    let out = std::process::Command::new("nvidia-smi")
        .args([
            &format!("--query-gpu={fields}"),
            format,
            &format!("--id={n}"),
        ])
        .output()
        .ok()
        .filter(|o| o.status.success())?;
    let text = String::from_utf8_lossy(&out.stdout);
    Some(text.lines().next()?.trim().to_string())
}

// The C++ shim `cpp/determinism.cpp`, compiled by build.rs against libtorch's headers.
#[cfg(steerlab_determinism)]
#[allow(unsafe_code)]
unsafe extern "C" {
    fn steerlab_set_deterministic(on: i32, err: *mut std::ffi::c_char, len: usize) -> i32;
    fn steerlab_deterministic() -> i32;
}

/// The cuBLAS workspace setting libtorch's deterministic mode needs on CUDA ≥ 10.2 (else
/// cuBLAS calls raise an error): the environment variable and the value PyTorch's
/// reproducibility notes give.
pub const CUBLAS_WORKSPACE_CONFIG: (&str, &str) = ("CUBLAS_WORKSPACE_CONFIG", ":4096:8");

/// Turns libtorch's deterministic mode on or off for this process: deterministic algorithms
/// (an operation without one is an error, not a silent non-reproducible result), cuDNN's
/// deterministic mode, and cuDNN's benchmark mode off (`--deterministic`; PyTorch's
/// `torch.use_deterministic_algorithms(True)` with `torch.backends.cudnn.deterministic = True`
/// and `benchmark = False`). On the CPU steerlab's training is reproducible without it (for a
/// given thread count); on a GPU it is what makes two runs, or a run and its resumption, give
/// the same bits, at a speed cost. On CUDA, cuBLAS also needs [`CUBLAS_WORKSPACE_CONFIG`] in
/// the environment before the first CUDA call (the CLI sets it when the flag is given).
///
/// Errors: libtorch's message, or a build without the shim (no libtorch headers were found).
pub fn set_deterministic(on: bool) -> Result<(), String> {
    #[cfg(steerlab_determinism)]
    {
        let mut err = vec![0 as std::ffi::c_char; 512];
        // SAFETY: the shim writes at most `err.len()` bytes (NUL-terminated) into `err`, and
        // catches every C++ exception.
        #[allow(unsafe_code)]
        let rc = unsafe { steerlab_set_deterministic(i32::from(on), err.as_mut_ptr(), err.len()) };
        if rc == 0 {
            Ok(())
        } else {
            // SAFETY: NUL-terminated by the shim.
            #[allow(unsafe_code)]
            let msg = unsafe { std::ffi::CStr::from_ptr(err.as_ptr()) };
            Err(msg.to_string_lossy().into_owned())
        }
    }
    #[cfg(not(steerlab_determinism))]
    {
        let _ = on;
        Err("this build has no determinism switch (libtorch's headers were not found)".into())
    }
}

/// `--deterministic` for this process: [`CUBLAS_WORKSPACE_CONFIG`] in the environment (unless
/// the user set it), then [`set_deterministic`]. Call it at the start of `main`, before any
/// thread is started and before the first CUDA call (cuBLAS reads the variable when CUDA
/// first creates a handle).
pub fn enable_deterministic() -> Result<(), String> {
    let (var, value) = CUBLAS_WORKSPACE_CONFIG;
    if std::env::var_os(var).is_none() {
        // SAFETY: documented precondition: no other thread exists yet to read the
        // environment concurrently.
        #[allow(unsafe_code)]
        unsafe {
            std::env::set_var(var, value)
        };
    }
    set_deterministic(true)
}

/// Whether libtorch's deterministic mode ([`set_deterministic`]) is on in this process (read
/// back from libtorch: deterministic algorithms and cuDNN's deterministic mode).
pub fn deterministic() -> bool {
    #[cfg(steerlab_determinism)]
    {
        // SAFETY: reads two flags of libtorch's global context.
        #[allow(unsafe_code)]
        let on = unsafe { steerlab_deterministic() };
        on != 0
    }
    #[cfg(not(steerlab_determinism))]
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_lines_name_the_cuda_backend_by_file_name() {
        let with = "7f00-7f10 r-xp 00000000 08:01 123 /venv/torch/lib/libtorch_cuda.so\n";
        let without = "7f00-7f10 r-xp 00000000 08:01 123 /venv/torch/lib/libtorch_cpu.so\n\
                       7f20-7f30 r--p 00000000 08:01 124 /tmp/libtorch_cuda.so.bak\n\
                       7f40-7f50 rw-p 00000000 00:00 0 \n";
        assert!(maps_have_cuda_backend(with));
        assert!(!maps_have_cuda_backend(without));
    }

    /// This test binary links libtorch like the `steerlab` binary only when its own crate's
    /// build script asks for it; here the point is that the query runs and agrees with the
    /// device count.
    #[test]
    fn cuda_status_agrees_with_the_device_count() {
        let s = cuda_status();
        assert_eq!(
            tch::Cuda::device_count() > 0,
            s.ends_with("CUDA device(s)"),
            "{s}"
        );
    }
}
