//! Lane detection throughput on the prepared 200×66 grid (Canny + fit + regions per image; a
//! 32-frame sequence with and without tracking; the adaptive mode on a 32-frame sequence of
//! every simulator condition) and Canny on a 1920×1200 luma frame.

use criterion::{Criterion, criterion_group, criterion_main};
use steerlab_data::SteerDataset;
use steerlab_lanes::{FrameRegions, LaneDetector, LaneDetectorConfig, canny_luma};
use steerlab_sim::{Domain, synth_steer};

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("b.steer");
    synth_steer(Domain::RightHand, 3, 32, &path).unwrap();
    let ds = SteerDataset::open(&path).unwrap();
    let det = LaneDetector::new(LaneDetectorConfig::default()).unwrap();
    let roi = det.config().roi.clone();
    let mut i = 0usize;
    c.bench_function("lanes_200x66_canny_fit_regions", |b| {
        b.iter(|| {
            let luma = &ds.image(i % ds.len())[..200 * 66];
            i += 1;
            let (_, lanes) = det.detect_image(luma, 200, 66).unwrap();
            std::hint::black_box(FrameRegions::new(200, 66, &lanes, &roi).ok())
        })
    });
    // A whole sequence through `detect_frames` (first pass in parallel, then tracking).
    let frames: Vec<(u32, &[u8])> = (0..ds.len())
        .map(|i| (ds.sequence_ids()[i], &ds.image(i)[..200 * 66]))
        .collect();
    let mut g = c.benchmark_group("lanes_200x66_sequence");
    g.throughput(criterion::Throughput::Elements(frames.len() as u64));
    g.bench_function("detect_frames_tracked", |b| {
        b.iter(|| std::hint::black_box(det.detect_frames(&frames, 200, 66).unwrap()))
    });
    let untracked = LaneDetector::new(LaneDetectorConfig {
        tracking: false,
        ..LaneDetectorConfig::default()
    })
    .unwrap();
    g.bench_function("detect_frames_untracked", |b| {
        b.iter(|| std::hint::black_box(untracked.detect_frames(&frames, 200, 66).unwrap()))
    });
    g.finish();
    let big: Vec<u8> = (0..1920 * 1200)
        .map(|k| {
            let (x, y) = (k % 1920, k / 1920);
            (((x / 40 + y / 40) % 2) * 150 + (x * 7 + y * 13) % 50) as u8
        })
        .collect();
    // The lane-robustness benchmark: a 32-frame sequence of each condition preset through the
    // adaptive mode (accuracy per condition: `examples/condition_table.rs`).
    let mut g = c.benchmark_group("lanes_conditions_adaptive");
    let adaptive = LaneDetector::new(LaneDetectorConfig {
        mode: steerlab_lanes::DetectionMode::Adaptive,
        ..LaneDetectorConfig::default()
    })
    .unwrap();
    for name in steerlab_sim::PRESETS {
        let p = dir.path().join(format!("{name}.steer"));
        let cfg = steerlab_sim::SimConfig {
            seed: 3,
            frames: 32,
            conditions: steerlab_sim::Conditions::preset(name).unwrap(),
            ..steerlab_sim::SimConfig::default()
        };
        steerlab_sim::synth_to_steer(
            &cfg,
            &p,
            &steerlab_data::PreprocessConfig::default(),
            &steerlab_data::SplitOptions::default(),
            &|_| {},
        )
        .unwrap();
        let d = SteerDataset::open(&p).unwrap();
        let idx: Vec<usize> = (0..d.len()).collect();
        g.throughput(criterion::Throughput::Elements(idx.len() as u64));
        g.bench_function(name, |b| {
            b.iter(|| std::hint::black_box(adaptive.detect_dataset(&d, &idx).unwrap()))
        });
    }
    g.finish();
    c.bench_function("canny_1920x1200", |b| {
        b.iter(|| std::hint::black_box(canny_luma(&big, 1920, 1200, &Default::default()).unwrap()))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
