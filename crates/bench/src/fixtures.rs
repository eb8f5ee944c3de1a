//! The inputs both sides of the benchmark read, written once per run into a work folder:
//!
//! ```text
//! frames.steer              simulated right-hand drive (steerlab_sim::synth_steer), 3×66×200 YUV
//! frames.u8                 the same frames, raw: [N, 3, 66, 200] u8 (planar Y, U, V)
//! steering.f32              their steering_deg: [N] f32
//! jpeg/frames/NNNNNN.jpg    simulated 1920×1200 JPEG frames (steerlab_sim::synth_to_folder)
//! luma_full.u8              the luma of the decoded JPEGs: [J, 1200, 1920] u8 (BT.601 Y)
//! pilotnet.init.safetensors initial weights (steerlab_nn::export_safetensors), seed `seed`
//! resnet18.init.safetensors
//! fixtures.json             the counts and shapes above
//! ```

use std::path::Path;

use anyhow::{Context, Result};
use steerlab_data::SteerDataset;
use steerlab_nn::{Arch, ModelConfig, export_safetensors};
use steerlab_sim::{Domain, SimConfig};

/// Writes the fixtures into `work` (created if needed).
pub fn write(work: &Path, frames: usize, jpegs: usize, seed: u64) -> Result<()> {
    std::fs::create_dir_all(work).with_context(|| format!("creating {}", work.display()))?;
    let steer = work.join("frames.steer");
    steerlab_sim::synth_steer(Domain::RightHand, seed, frames, &steer)
        .with_context(|| format!("simulating {frames} frames into {}", steer.display()))?;
    let ds = SteerDataset::open(&steer).with_context(|| format!("opening {}", steer.display()))?;
    let mut raw = Vec::with_capacity(ds.len() * ds.meta().frame_bytes());
    for i in 0..ds.len() {
        raw.extend_from_slice(ds.image(i));
    }
    write_file(&work.join("frames.u8"), &raw)?;
    let steering: Vec<u8> = ds
        .steering_deg()
        .iter()
        .flat_map(|s| s.to_le_bytes())
        .collect();
    write_file(&work.join("steering.f32"), &steering)?;

    let jpeg_dir = work.join("jpeg");
    let cfg = SimConfig {
        domain: Domain::RightHand,
        seed,
        frames: jpegs,
        ..SimConfig::default()
    };
    steerlab_sim::synth_to_folder(&cfg, &jpeg_dir, &|_| {})
        .with_context(|| format!("simulating {jpegs} JPEG frames into {}", jpeg_dir.display()))?;
    let mut luma = Vec::new();
    let mut names = Vec::new();
    for i in 0..jpegs {
        let name = format!("jpeg/frames/{i:06}.jpg");
        let rgb = decode_jpeg(&work.join(&name))?;
        luma.extend(
            rgb.pixels()
                .map(|p| steerlab_data::color::rgb_to_yuv(p.0)[0]),
        );
        names.push(name);
    }
    write_file(&work.join("luma_full.u8"), &luma)?;

    for arch in Arch::ALL {
        tch::manual_seed(seed as i64);
        let model = ModelConfig::new(arch).init(tch::Device::Cpu)?;
        let path = work.join(format!("{arch}.init.safetensors"));
        export_safetensors(&model, &path)
            .with_context(|| format!("exporting {arch} weights to {}", path.display()))?;
    }
    let meta = serde_json::json!({
        "frames": ds.len(),
        "frame_shape": [3, 66, 200],
        "jpegs": names,
        "jpeg_size": [cfg.width, cfg.height],
        "target_scale_deg": steerlab_nn::model::DEFAULT_TARGET_SCALE_DEG,
        "seed": seed,
    });
    write_file(
        &work.join("fixtures.json"),
        serde_json::to_string_pretty(&meta)?.as_bytes(),
    )
}

/// Decodes a JPEG file as steerlab's `prepare` does (the `image` crate), to RGB.
pub fn decode_jpeg(path: &Path) -> Result<image::RgbImage> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    decode_jpeg_bytes(&bytes).with_context(|| format!("decoding {}", path.display()))
}

/// Decodes JPEG bytes to RGB (the `image` crate, as `prepare`).
pub fn decode_jpeg_bytes(bytes: &[u8]) -> Result<image::RgbImage> {
    Ok(image::load_from_memory_with_format(bytes, image::ImageFormat::Jpeg)?.to_rgb8())
}

/// Writes `bytes` to `path` with the path in the error.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// The fixtures' frames as a memory-mapped dataset.
pub fn open_frames(work: &Path) -> Result<SteerDataset> {
    let p = work.join("frames.steer");
    SteerDataset::open(&p).with_context(|| {
        format!(
            "opening {} (run `steerlab-bench fixtures` first)",
            p.display()
        )
    })
}

/// The JPEG files of the fixtures, as bytes.
pub fn read_jpegs(work: &Path) -> Result<Vec<Vec<u8>>> {
    let meta = read_meta(work)?;
    let names = meta["jpegs"]
        .as_array()
        .context("fixtures.json has no \"jpegs\"")?;
    names
        .iter()
        .map(|n| {
            let p = work.join(n.as_str().unwrap_or_default());
            std::fs::read(&p).with_context(|| format!("reading {}", p.display()))
        })
        .collect()
}

/// `fixtures.json`.
pub fn read_meta(work: &Path) -> Result<serde_json::Value> {
    let p = work.join("fixtures.json");
    let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))
}

/// The model of `arch` with the fixtures' initial weights (imported from the exported file, the
/// same file the peer loads), on the CPU.
pub fn initial_model(work: &Path, arch: Arch) -> Result<steerlab_nn::SteeringModel> {
    initial_model_on(work, arch, tch::Device::Cpu)
}

/// [`initial_model`] on `device`.
pub fn initial_model_on(
    work: &Path,
    arch: Arch,
    device: tch::Device,
) -> Result<steerlab_nn::SteeringModel> {
    let mut model = ModelConfig::new(arch).init(device)?;
    let path = work.join(format!("{arch}.init.safetensors"));
    steerlab_nn::import_safetensors(&mut model, &path)
        .with_context(|| format!("importing {}", path.display()))?;
    Ok(model)
}
