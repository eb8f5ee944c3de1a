//! Training and inference throughput of the two steering networks, through the same path
//! `steerlab train` takes: frames read from a memory-mapped `.steer` file, batched by
//! [`SteeringBatcher`] (copy, normalise), forward, MSE loss, backward and one step of our Adam
//! with Keras-style L2.
//!
//! Run: `cargo bench -p steerlab-nn --bench train` (inside `. scripts/env.sh`); the figures are
//! images per second (criterion's "elem/s"). Issue targets on the 2-core CI machine: PilotNet
//! training at batch 128 ≥ 300 img/s, ResNet-18 training at batch 32 ≥ 50 img/s.
//!
//! Memory is measured separately by `bench/train_memory.py` (peak RssAnon of a whole
//! `steerlab train` process on 3,000- and 30,000-frame datasets).

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use steerlab_data::steer::SteerDataset;
use steerlab_data::test_util::TinySteer;
use steerlab_nn::{Adam, AdamConfig, Arch, ModelConfig, SteeringBatcher, SteeringModel};
use tch::{Device, Reduction};

/// Frames in the benchmark dataset (more than one batch of every size used here).
const FRAMES: usize = 1_024;

fn write_dataset(path: &Path) {
    TinySteer::new(FRAMES)
        .source("train bench")
        .image(|i, img| {
            for (p, b) in img.iter_mut().enumerate() {
                *b = (p as u32)
                    .wrapping_mul(2_654_435_761)
                    .wrapping_add(i as u32 * 97) as u8;
            }
        })
        .steering(|i, _| (i as f32 * 0.05).sin() * 30.0)
        .write(path);
}

/// Indices of the `k`-th batch of `bs` frames, wrapping around the dataset.
fn batch_indices(k: usize, bs: usize) -> Vec<usize> {
    (0..bs).map(|j| (k * bs + j * 7) % FRAMES).collect()
}

fn model(arch: Arch) -> SteeringModel {
    tch::manual_seed(0);
    ModelConfig::new(arch).init(Device::Cpu).unwrap()
}

/// One training step on the `k`-th batch: batch from the mmap, forward, loss, backward, Adam.
fn train_step(ds: &SteerDataset, m: &SteeringModel, adam: &mut Adam, k: usize, bs: usize) -> f64 {
    let batch = SteeringBatcher::new(Device::Cpu)
        .batch_indices(ds, &batch_indices(k, bs), false)
        .unwrap();
    adam.zero_grad();
    let loss = m
        .forward_t(&batch.images, true)
        .mse_loss(&m.target_from_deg(&batch.steering_deg), Reduction::Mean);
    loss.backward();
    adam.step();
    loss.double_value(&[])
}

fn bench_arch(c: &mut Criterion, ds: &SteerDataset, arch: Arch, train_bs: usize) {
    let name = arch.as_str();
    let mut g = c.benchmark_group(name);
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(2))
        .measurement_time(Duration::from_secs(if arch == Arch::PilotNet {
            8
        } else {
            20
        }));

    let m = model(arch);
    let mut adam = Adam::new(m.var_store(), AdamConfig::default()).unwrap();
    let mut k = 0;
    g.throughput(Throughput::Elements(train_bs as u64));
    g.bench_function(format!("train_step_b{train_bs}"), |b| {
        b.iter(|| {
            k += 1;
            black_box(train_step(ds, &m, &mut adam, k, train_bs))
        })
    });

    let batcher = SteeringBatcher::new(Device::Cpu);
    let mut k = 0;
    g.throughput(Throughput::Elements(128));
    g.bench_function("inference_b128", |b| {
        b.iter(|| {
            k += 1;
            let batch = batcher
                .batch_indices(ds, &batch_indices(k, 128), false)
                .unwrap();
            black_box(m.predict_deg(&batch.images).unwrap().double_value(&[0, 0]))
        })
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bench.steer");
    write_dataset(&path);
    let ds = SteerDataset::open(&path).unwrap();
    eprintln!("libtorch threads: {}", steerlab_nn::libtorch_threads());
    bench_arch(c, &ds, Arch::PilotNet, 128);
    bench_arch(c, &ds, Arch::ResNet18, 32);
}

criterion_group!(train, benches);
criterion_main!(train);
