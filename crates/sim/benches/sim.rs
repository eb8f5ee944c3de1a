//! Throughput of the simulator: prepared samples per second to `.steer`, JPEG frames per
//! second to a folder, and the time of one closed-loop frame render.
//!
//! Run: `cargo bench -p steerlab-sim --bench sim` (one group: `-- closed-loop`). The
//! closed-loop figure is the study's frame ([`ClosedLoop::render_into`]: left-hand route 1001,
//! 26 fps, the default camera, clean conditions, 200×66 prepared from 400×132), on the calling
//! thread only: the physics between frames is not timed. Issue 32's target: ≤ 3 ms a frame.
//!
//! Where a frame's time goes (valgrind callgrind, instructions, 600 frames of that drive, one
//! every 10th over 8 km; before the per-row spans and the scratch buffers, 24.4 M instructions
//! a frame): the ground shader 92 % (the markings' coverage 19 %, the 4 cm grain 10 %, lanes
//! and shoulders 8 %, light through tree shadows 8 %, the patch noise 6 %), the 2 × 2 box
//! average 6 %, the reference line 1 %, allocation and zeroing 1 %, YUV 1 %, sprites 0.3 %, the
//! sky 0 (the prepared view lies below the horizon); lane truth is not part of a frame. After:
//! 14.5 M a frame. On a 2-core AMD EPYC shared with other jobs, this bench went from 2.10 to
//! 1.30 ms a frame.

use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use steerlab_data::{PreprocessConfig, SplitOptions};
use steerlab_sim::{
    ClosedLoop, Domain, DriveOptions, Pilot, PreparedFrame, SimConfig, synth_to_folder,
    synth_to_steer,
};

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

/// The study's drive: route 1001, left-hand, 26 fps, default camera and preprocessing, the
/// simulator's own driver (so the car stays on the road and the frames are reproducible).
fn study_drive() -> ClosedLoop {
    let sim = SimConfig {
        domain: Domain::LeftHand,
        seed: 1001,
        fps: 26.0,
        ..SimConfig::default()
    };
    let opts = DriveOptions {
        km: 5.0,
        ..DriveOptions::default()
    };
    ClosedLoop::new(&sim, &PreprocessConfig::default(), &opts, Pilot::Driver).unwrap()
}

fn closed_loop(c: &mut Criterion) {
    let mut g = c.benchmark_group("closed-loop");
    g.sample_size(20);
    g.measurement_time(Duration::from_secs(6));
    g.throughput(Throughput::Elements(1));
    let mut cl = study_drive();
    let mut frame = PreparedFrame {
        rgb: Vec::new(),
        yuv: Vec::new(),
        width: 0,
        height: 0,
    };
    // One frame per iteration, each the drive's next (frames vary as the road does); only the
    // render is timed.
    g.bench_function("render one frame (1 thread)", |b| {
        b.iter_custom(|iters| {
            let mut spent = Duration::ZERO;
            for _ in 0..iters {
                if cl.next_frame().is_none() {
                    cl = study_drive();
                    cl.next_frame().unwrap();
                }
                let t = Instant::now();
                assert!(cl.render_into(&mut frame));
                spent += t.elapsed();
                std::hint::black_box(&frame);
            }
            spent
        })
    });
    g.finish();
}

criterion_group!(benches, steer, closed_loop);
criterion_main!(benches);
