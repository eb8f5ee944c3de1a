//! Closed-loop driving speed: camera frames per second of a model driving the simulator,
//! everything included (physics, traffic, rendering the prepared frame as `synth_to_steer`
//! does, YUV, normalisation, the model's forward pass at batch 1), on one libtorch thread.
//!
//! Run: `cargo bench -p steerlab-experiment --bench drive` (inside `. scripts/env.sh`); the
//! figure is frames per second (criterion's "elem/s"). Issue target on the 2-core CI machine:
//! PilotNet ≥ 200 frames/s per thread. The weights are random (speed does not depend on them).

use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use steerlab_data::PreprocessConfig;
use steerlab_nn::{Arch, ModelConfig};
use steerlab_sim::{ClosedLoop, Domain, DriveOptions, Pilot, SimConfig};

/// Camera frames per measured iteration.
const FRAMES: usize = 26;

fn bench(c: &mut Criterion) {
    tch::set_num_threads(1);
    tch::manual_seed(0);
    let mut g = c.benchmark_group("closed-loop");
    g.throughput(Throughput::Elements(FRAMES as u64));
    g.measurement_time(Duration::from_secs(8));
    g.sample_size(10);
    let sim = SimConfig {
        domain: Domain::LeftHand,
        seed: 1001,
        fps: 26.0,
        ..SimConfig::default()
    };
    let pre = PreprocessConfig::default();
    let opts = DriveOptions {
        km: 50.0,
        // No resets: the random model would be reset at every step.
        intervention_threshold_m: f64::INFINITY,
        ..DriveOptions::default()
    };
    for arch in [Arch::PilotNet, Arch::ResNet18] {
        let model = ModelConfig::new(arch).init(tch::Device::Cpu).unwrap();
        let mut cl = ClosedLoop::new(&sim, &pre, &opts, Pilot::Model).unwrap();
        g.bench_function(format!("{arch} frame (render + inference)"), |b| {
            b.iter(|| {
                for _ in 0..FRAMES {
                    cl.next_frame()
                        .expect("a 50 km route outlasts the benchmark");
                    let f = cl.render().unwrap();
                    let x = tch::Tensor::from_slice(&f.yuv).view([1, 3, 66, 200]);
                    let deg = model
                        .predict_deg(&steerlab_nn::normalize_batch(&x))
                        .unwrap()
                        .double_value(&[0, 0]);
                    // Keep the car on the road whatever the random weights say.
                    cl.command(deg.clamp(-1.0, 1.0));
                }
            })
        });
    }
    let mut cl = ClosedLoop::new(&sim, &pre, &opts, Pilot::Model).unwrap();
    g.bench_function("render only", |b| {
        b.iter(|| {
            for _ in 0..FRAMES {
                cl.next_frame().unwrap();
                std::hint::black_box(cl.render().unwrap());
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
