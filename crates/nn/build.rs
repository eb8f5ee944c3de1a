//! Embeds libtorch's library folder as an rpath, so binaries linking this crate run without
//! `LD_LIBRARY_PATH`. `torch-sys` (links = "tch") exports the folder as `DEP_TCH_LIBTORCH_LIB`
//! to crates that depend on it directly.

fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
        // Re-exported for dependants (the binary) as DEP_STEERLAB_TORCH_RPATH_LIB.
        println!("cargo:lib={dir}");
    }
}
