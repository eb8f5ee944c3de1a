//! Embeds libtorch's library folder (from `steerlab-nn`'s build script) as an rpath, so the
//! `steerlab-bench` binary runs without `LD_LIBRARY_PATH`, and links libtorch's CUDA backend
//! where the libtorch in use has one (`steerlab_nn::backend`).

fn main() {
    println!("cargo:rerun-if-env-changed=DEP_STEERLAB_TORCH_RPATH_LIB");
    if let Ok(dir) = std::env::var("DEP_STEERLAB_TORCH_RPATH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
        // libtorch registers its CUDA backend when libtorch_cuda.so is loaded. Nothing calls
        // into it, so the linker's --as-needed (Rust's default) would drop it and CUDA would
        // never be available: link it unconditionally where this libtorch has one.
        if std::path::Path::new(&dir).join("libtorch_cuda.so").exists() {
            println!("cargo:rustc-link-arg=-Wl,--no-as-needed,-ltorch_cuda,--as-needed");
        }
    }
}
