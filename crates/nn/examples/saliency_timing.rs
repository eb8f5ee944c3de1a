//! Times saliency on randomly initialised models and random frames, and prints the
//! completeness of Integrated Gradients.
//!
//! ```text
//! cargo run --release -p steerlab-nn --example saliency_timing -- [PILOTNET_IMAGES] [RESNET_IMAGES] [STEPS] [BATCH]
//! ```
//!
//! Defaults: 20 PilotNet images, 2 ResNet-18 images, 50 steps, batch 50.

use std::time::Instant;

use steerlab_nn::model::{Arch, ModelConfig};
use steerlab_nn::saliency::{Method, SaliencyConfig, explain};
use tch::{Device, Kind, Tensor};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse())
        .collect::<Result<_, _>>()?;
    let arg = |i: usize, default: usize| args.get(i).copied().unwrap_or(default);
    let (n_pilot, n_resnet, steps, batch) = (arg(0, 20), arg(1, 2), arg(2, 50), arg(3, 50));
    println!(
        "libtorch threads: {}, steps {steps}, batch {batch}",
        steerlab_nn::libtorch_threads()
    );
    for (arch, n, methods) in [
        (
            Arch::PilotNet,
            n_pilot,
            &[
                Method::IntegratedGradients,
                Method::Gradient,
                Method::SmoothGrad,
                Method::VisualBackProp,
            ][..],
        ),
        (Arch::ResNet18, n_resnet, &[Method::IntegratedGradients][..]),
    ] {
        if n == 0 {
            continue;
        }
        tch::manual_seed(0);
        let model = ModelConfig::new(arch).init(Device::Cpu)?;
        let images = Tensor::randint(256, [n as i64, 3, 66, 200], (Kind::Uint8, Device::Cpu));
        for &method in methods {
            let cfg = SaliencyConfig {
                method,
                steps,
                batch,
                ..SaliencyConfig::default()
            };
            let t = Instant::now();
            let e = explain(&model, &images, &cfg)?;
            let s = t.elapsed().as_secs_f64();
            let sum = e.summary();
            println!(
                "{arch:>9} {method:>14}: {n} images in {s:.2} s ({:.2} maps/s, {:.3} s/map); mean |δ| {:?} deg, mean |δ|/|f(x)−f(x′)| {:?}, max {:?}",
                n as f64 / s,
                s / n as f64,
                sum.mean_abs_delta_deg,
                sum.mean_delta_rel,
                sum.max_delta_rel
            );
        }
    }
    Ok(())
}
