//! Shared fixtures of the integration tests: small seeded `.steer` datasets whose steering
//! angle is a function of the image, so a model can learn it.

#![allow(dead_code)]

use std::path::Path;

use steerlab_data::SteerDataset;
use steerlab_data::test_util::TinySteer;

/// Frame width, height (the models' input).
pub const W: usize = 200;
/// Frame height.
pub const H: usize = 66;

/// Degrees of steering per unit of (left-half mean − right-half mean) / 255 of the Y plane.
pub const DEG_PER_CONTRAST: f64 = 30.0;

/// xorshift64* stream.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in `lo..=hi`.
    fn range(&mut self, lo: i32, hi: i32) -> i32 {
        lo + (self.next() % (hi - lo + 1) as u64) as i32
    }
}

/// One planar YUV 3×66×200 frame of seed `seed` and its steering angle: the Y plane's left
/// half has brightness L, its right half R (random per frame, with pixel noise), U and V are
/// noise around 128; steering = (mean Y left − mean Y right) / 255 × 30 degrees, so a
/// mirrored frame has the negated angle.
pub fn frame(seed: u64) -> (Vec<u8>, f32) {
    let mut rng = Rng::new(seed);
    let (l, r) = (rng.range(40, 215), rng.range(40, 215));
    let mut img = vec![0u8; 3 * H * W];
    let (mut sum_l, mut sum_r) = (0u64, 0u64);
    for y in 0..H {
        for x in 0..W {
            let base = if x < W / 2 { l } else { r };
            let v = (base + rng.range(-20, 20)).clamp(0, 255) as u8;
            img[y * W + x] = v;
            if x < W / 2 {
                sum_l += v as u64;
            } else {
                sum_r += v as u64;
            }
        }
    }
    for p in img[H * W..].iter_mut() {
        *p = (128 + rng.range(-10, 10)) as u8;
    }
    let half = (H * W / 2) as f64;
    let contrast = (sum_l as f64 / half - sum_r as f64 / half) / 255.0;
    (img, (contrast * DEG_PER_CONTRAST) as f32)
}

/// Writes `n` frames (seeded by `seed`) at 10 FPS to `path`, split 70/15/15 in blocks of
/// `block_s` seconds, and opens it.
pub fn write_dataset(path: &Path, n: usize, seed: u64, block_s: f64) -> SteerDataset {
    // `frame` gives the pixels and their angle together; the angle waits here for the label.
    let label = std::cell::Cell::new(0.0f32);
    TinySteer::new(n)
        .source("integration test")
        .split([0.7, 0.15, 0.15], block_s)
        .image(|i, img| {
            let (pixels, steering_deg) = frame(seed.wrapping_mul(1_000_003) + i as u64);
            img.copy_from_slice(&pixels);
            label.set(steering_deg);
        })
        .steering(|_, _| label.get())
        .open(path)
}

/// A temporary folder with `n` frames in `data.steer` (0.5 s blocks: every split present).
pub fn tiny(n: usize, seed: u64) -> (tempfile::TempDir, SteerDataset) {
    let dir = tempfile::tempdir().unwrap();
    let ds = write_dataset(&dir.path().join("data.steer"), n, seed, 0.5);
    (dir, ds)
}

/// Training seeds libtorch's global generator (and reads it while initialising weights), which
/// the test threads of one binary share: the tests that compare runs bit for bit, and every
/// test that trains beside them, hold this lock so no other test reseeds the generator in the
/// middle of their runs.
static LIBTORCH_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Holds [`LIBTORCH_RNG`] (a panicking holder does not poison it for the others).
#[allow(dead_code)] // not every test binary trains
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    LIBTORCH_RNG.lock().unwrap_or_else(|e| e.into_inner())
}
