//! Closed-loop driving speed: camera frames per second, summed over the cars, of a model
//! driving the simulator in lockstep ([`steerlab_experiment::lockstep`]), everything included
//! (physics, traffic, rendering the prepared frame as `synth_to_steer` does, YUV, copying
//! into the padded batch, normalisation, the forward passes of
//! [`steerlab_nn::DRIVE_BATCH`] rows, the commands), one car alone, K = 20 cars (the study's
//! routes) and K = 32, PilotNet and ResNet-18 side by side, at fp32 on 2 threads (libtorch
//! and the rendering threads; `STEERLAB_BENCH_THREADS=1` for a study job's one thread).
//!
//! Run: `cargo bench -p steerlab-experiment --bench drive` (inside `. scripts/env.sh`); the
//! figure is frames per second (criterion's "elem/s"). Issue 32's targets on the 2-core CI
//! machine, K = 32: PilotNet ≥ 400 frames/s, ResNet-18 ≥ 60. The weights are random (speed
//! does not depend on them); the interventions they cause cost a reset each.

use std::time::Duration;

use criterion::{Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use steerlab_data::PreprocessConfig;
use steerlab_experiment::lockstep::LockstepDrives;
use steerlab_nn::{Arch, ModelConfig};
use steerlab_sim::{ClosedLoop, Domain, DriveOptions, Pilot, SimConfig};

/// Threads of libtorch and of the rendering (`STEERLAB_BENCH_THREADS`, default 2).
fn threads() -> usize {
    std::env::var("STEERLAB_BENCH_THREADS")
        .ok()
        .and_then(|t| t.parse().ok())
        .unwrap_or(2)
}

/// Camera frames (over all cars) per measured iteration, at least: a whole number of steps.
const FRAMES: usize = 32;

fn route(seed: u64) -> (SimConfig, DriveOptions) {
    let sim = SimConfig {
        domain: Domain::LeftHand,
        seed,
        fps: 26.0,
        ..SimConfig::default()
    };
    // Long enough for every iteration of the benchmark.
    let opts = DriveOptions {
        km: 3.0,
        ..DriveOptions::default()
    };
    (sim, opts)
}

fn bench(c: &mut Criterion) {
    let threads = threads();
    tch::set_num_threads(threads as i32);
    tch::manual_seed(0);
    let mut g = c.benchmark_group("closed-loop");
    g.sampling_mode(SamplingMode::Flat);
    g.measurement_time(Duration::from_secs(8));
    g.sample_size(10);
    let pre = PreprocessConfig::default();
    for arch in [Arch::PilotNet, Arch::ResNet18] {
        let model = ModelConfig::new(arch).init(tch::Device::Cpu).unwrap();
        for k in [1usize, 20, 32] {
            let steps = FRAMES.div_ceil(k);
            g.throughput(Throughput::Elements((steps * k) as u64));
            let routes: Vec<_> = (0..k as u64).map(|i| route(1001 + i)).collect();
            let mut drives =
                LockstepDrives::new(&model, &pre, &routes, tch::Device::Cpu, threads).unwrap();
            g.bench_function(format!("{arch} K={k} (render + prepare + infer)"), |b| {
                b.iter(|| {
                    for _ in 0..steps {
                        let (live, _) = drives.step().unwrap();
                        assert_eq!(live, k, "a 3 km route outlasts the benchmark");
                    }
                })
            });
        }
    }
    // The rendering alone, one car on one thread (what crates/sim/src/render speeds up).
    let (sim, opts) = route(1001);
    let opts = DriveOptions { km: 50.0, ..opts };
    g.throughput(Throughput::Elements(FRAMES as u64));
    let mut cl = ClosedLoop::new(&sim, &pre, &opts, Pilot::Model).unwrap();
    g.bench_function("render only (1 thread)", |b| {
        b.iter(|| {
            for _ in 0..FRAMES {
                cl.next_frame()
                    .expect("a 50 km route outlasts the benchmark");
                std::hint::black_box(cl.render().unwrap());
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
