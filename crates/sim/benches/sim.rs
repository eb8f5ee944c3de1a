//! Throughput of the simulator: prepared samples per second to `.steer`, JPEG frames per
//! second to a folder.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use steerlab_data::{PreprocessConfig, SplitOptions};
use steerlab_sim::{SimConfig, synth_to_folder, synth_to_steer};

fn steer(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench.steer");
    let cfg = SimConfig {
        frames: 200,
        ..SimConfig::default()
    };
    let mut g = c.benchmark_group("sim");
    g.sample_size(10);
    g.throughput(Throughput::Elements(cfg.frames as u64));
    g.bench_function("steer_200_frames", |b| {
        b.iter(|| {
            synth_to_steer(
                &cfg,
                &out,
                &PreprocessConfig::default(),
                &SplitOptions::default(),
                &|_| {},
            )
            .unwrap()
        })
    });
    let cfg = SimConfig {
        frames: 30,
        ..SimConfig::default()
    };
    g.throughput(Throughput::Elements(cfg.frames as u64));
    g.bench_function("folder_jpeg_30_frames", |b| {
        b.iter(|| synth_to_folder(&cfg, dir.path(), &|_| {}).unwrap())
    });
    g.finish();
}

criterion_group!(benches, steer);
criterion_main!(benches);
