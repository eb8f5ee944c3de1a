//! Read throughput of a packed `.steer` file: 5,000 frames of 3×66×200 (the paper's model input,
//! 198 MB), iterated as stored and mirrored, and the time to open it with and without the full
//! data checksum.
//!
//! Run: `cargo bench -p steerlab-data --bench steer_read -- --warm-up-time 1 --measurement-time 3`.
//!
//! The file is written once into a temporary folder, so it sits in the page cache: these are
//! memory-bandwidth numbers, not disk numbers.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use steerlab_data::Split;
use steerlab_data::steer::{FrameRecord, SteerDataset};
use steerlab_data::test_util::TinySteer;

const FRAMES: usize = 5_000;

fn write_dataset(path: &Path) -> usize {
    let h = TinySteer::new(FRAMES)
        .source("steer_read bench")
        .image(|i, img| {
            for (p, b) in img.iter_mut().enumerate() {
                *b = (p as u32).wrapping_mul(31).wrapping_add(i as u32 * 7) as u8;
            }
        })
        .records(|i, _| FrameRecord {
            steering_deg: (i as f32 * 0.01).sin() * 20.0,
            timestamp_s: i as f64 / 10.0,
            sequence_id: 0,
            speed_mps: Some(25.0),
            lanes: None,
        })
        .write(path);
    h.meta.frame_bytes()
}

/// Iterates every frame of `ds`, summing one byte of each image (the middle one) and its
/// steering angle, as a training loop that touches each frame once would.
fn iterate(ds: &SteerDataset, mirrored: bool) -> (u64, f32) {
    let (mut bytes, mut steer) = (0u64, 0.0f32);
    for i in 0..ds.len() {
        let f = ds.frame(i, mirrored);
        bytes += u64::from(f.image[f.image.len() / 2]);
        steer += f.steering_deg;
    }
    (bytes, steer)
}

/// Iterates the training split summing every byte of every image (a full read).
fn iterate_all_bytes(ds: &SteerDataset) -> u64 {
    ds.indices(Split::Train)
        .into_iter()
        .chain(ds.indices(Split::Val))
        .chain(ds.indices(Split::Test))
        // u32 per frame (3·66·200·255 < 2^32) vectorises; u64 across frames.
        .map(|i| u64::from(ds.image(i).iter().fold(0u32, |a, &b| a + u32::from(b))))
        .sum()
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bench.steer");
    let fb = write_dataset(&path);
    let total = (FRAMES * fb) as u64;
    let ds = SteerDataset::open(&path).unwrap();

    let mut g = c.benchmark_group("steer_read");
    // Touching one byte per frame: frames per second is the meaningful rate.
    g.throughput(Throughput::Elements(FRAMES as u64));
    g.bench_function("open_iterate_plain", |b| {
        b.iter(|| {
            let ds = SteerDataset::open_unverified(&path).unwrap();
            black_box(iterate(&ds, false))
        })
    });
    g.bench_function("iterate_plain", |b| {
        b.iter(|| black_box(iterate(&ds, false)))
    });
    // Reading (mirroring copies, summing reads) every byte: bytes per second.
    g.throughput(Throughput::Bytes(total));
    g.bench_function("iterate_mirrored", |b| {
        b.iter(|| black_box(iterate(&ds, true)))
    });
    g.bench_function("iterate_sum_all_bytes", |b| {
        b.iter(|| black_box(iterate_all_bytes(&ds)))
    });
    g.bench_function("open_verified", |b| {
        b.iter(|| black_box(SteerDataset::open(&path).unwrap().len()))
    });
    g.finish();
    // Prologue, header and bounds checks and the label sections only: not a per-byte cost.
    let mut g = c.benchmark_group("steer_open");
    g.bench_function("open_unverified", |b| {
        b.iter(|| black_box(SteerDataset::open_unverified(&path).unwrap().len()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
