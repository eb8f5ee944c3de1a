//! Preprocessing throughput: 1920×1200 JPEG → decode → crop 400 → 200×66 → YUV u8.
//!
//! Run: `cargo bench -p steerlab-data --bench prepare`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use image::{Rgb, RgbImage};
use rayon::prelude::*;
use steerlab_data::{PreprocessConfig, Preprocessor};

/// A road-like 1920×1200 test frame with texture (JPEG sizes like a camera frame's).
fn frame(seed: u32) -> Vec<u8> {
    let img = RgbImage::from_fn(1920, 1200, |x, y| {
        let n = (x.wrapping_mul(2_654_435_761) ^ y.wrapping_mul(40_503) ^ seed)
            .wrapping_mul(2_246_822_519)
            >> 27;
        if y < 450 {
            Rgb([120 + (y / 8) as u8, 160 + (y / 10) as u8, 220])
        } else {
            let g = 90 + n as u8 + ((x / 97 + y / 53) % 3) as u8 * 6;
            Rgb([g, g, g + 4])
        }
    });
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 90)
        .encode_image(&img)
        .unwrap();
    out
}

fn bench(c: &mut Criterion) {
    let jpegs: Vec<Vec<u8>> = (0..8).map(frame).collect();
    let cfg = PreprocessConfig::default();
    let mut g = c.benchmark_group("prepare_1920x1200_jpeg");
    g.sample_size(10);
    g.throughput(Throughput::Elements(jpegs.len() as u64));
    g.bench_function("one_thread", |b| {
        let mut pre = Preprocessor::new();
        b.iter(|| {
            for j in &jpegs {
                let img = image::load_from_memory(j).unwrap().to_rgb8();
                std::hint::black_box(pre.prepare(&img, &cfg));
            }
        })
    });
    g.bench_function("all_cores", |b| {
        b.iter(|| {
            jpegs.par_iter().for_each_init(Preprocessor::new, |pre, j| {
                let img = image::load_from_memory(j).unwrap().to_rgb8();
                std::hint::black_box(pre.prepare(&img, &cfg));
            })
        })
    });
    let decoded = image::load_from_memory(&jpegs[0]).unwrap().to_rgb8();
    g.throughput(Throughput::Elements(1));
    g.bench_function("crop_resize_yuv_only", |b| {
        let mut pre = Preprocessor::new();
        b.iter(|| std::hint::black_box(pre.prepare(&decoded, &cfg)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
