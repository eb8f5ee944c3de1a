//! Embeds libtorch's library folder as an rpath, so binaries linking this crate run without
//! `LD_LIBRARY_PATH`. `torch-sys` (links = "tch") exports the folder as `DEP_TCH_LIBTORCH_LIB`
//! to crates that depend on it directly. Also compiles `cpp/determinism.cpp`, libtorch's
//! determinism switches that tch does not bind, against the same libtorch's headers.

fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    println!("cargo::rustc-check-cfg=cfg(steerlab_determinism)");
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
        // Re-exported for dependants (the binary) as DEP_STEERLAB_TORCH_RPATH_LIB.
        println!("cargo:lib={dir}");
        compile_determinism(std::path::Path::new(&dir));
    }
}

/// Builds the C++ shim against the headers beside libtorch's `lib` folder (`../include`, as in
/// both libtorch archives and PyTorch wheels), with torch-sys's language level.
fn compile_determinism(lib: &std::path::Path) {
    println!("cargo:rerun-if-changed=cpp/determinism.cpp");
    let include = lib.parent().map(|p| p.join("include"));
    let Some(include) = include.filter(|i| i.join("ATen/Context.h").exists()) else {
        // `--deterministic` then says it is unavailable (steerlab_nn::backend).
        println!(
            "cargo:warning=libtorch's headers were not found beside {} (../include/ATen/Context.h): \
             building without the determinism switch",
            lib.display()
        );
        return;
    };
    cc::Build::new()
        .cpp(true)
        .pic(true)
        .warnings(false)
        .include(&include)
        .include(include.join("torch/csrc/api/include"))
        .flag("-std=c++20")
        .flag("-DGLOG_USE_GLOG_EXPORT")
        .file("cpp/determinism.cpp")
        .compile("steerlab_determinism");
    println!("cargo:rustc-cfg=steerlab_determinism");
}
