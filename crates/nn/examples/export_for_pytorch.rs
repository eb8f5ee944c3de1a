//! Writes, for each architecture, an exported weights file, an input batch and the model's
//! outputs on it, for `tests/pytorch/check_export.py` to compare against PyTorch:
//!
//! ```text
//! . scripts/env.sh && cargo run -p steerlab-nn --example export_for_pytorch -- /tmp/x
//! python crates/nn/tests/pytorch/check_export.py /tmp/x
//! ```

use std::collections::BTreeMap;

use steerlab_nn::model::{Arch, ModelConfig, normalize_batch};
use steerlab_nn::{export_safetensors, safetensors};
use tch::{Device, Kind, Tensor};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).ok_or("usage: OUT_DIR")?);
    std::fs::create_dir_all(&dir)?;
    tch::manual_seed(7);
    let bytes = Tensor::randint(256, [4, 3, 66, 200], (Kind::Uint8, Device::Cpu));
    let xs = normalize_batch(&bytes);
    for arch in Arch::ALL {
        let model = ModelConfig::new(arch).init(Device::Cpu)?;
        // Move the batch-norm running statistics away from their defaults.
        let _ = tch::no_grad(|| model.forward_t(&xs, true));
        export_safetensors(&model, dir.join(format!("{arch}.safetensors")))?;
        let out = tch::no_grad(|| model.forward_t(&xs, false));
        safetensors::write_atomic(
            dir.join(format!("{arch}-io.safetensors")),
            &[
                ("input_u8".to_string(), bytes.shallow_clone()),
                ("output".to_string(), out),
            ],
            &BTreeMap::new(),
        )?;
    }
    println!("wrote {}", dir.display());
    Ok(())
}
