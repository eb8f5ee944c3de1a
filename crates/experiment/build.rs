//! Embeds libtorch's library folder (from `steerlab-nn`'s build script) as an rpath, so the
//! tests of this crate run without `LD_LIBRARY_PATH`.

fn main() {
    println!("cargo:rerun-if-env-changed=DEP_STEERLAB_TORCH_RPATH_LIB");
    if let Ok(dir) = std::env::var("DEP_STEERLAB_TORCH_RPATH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
