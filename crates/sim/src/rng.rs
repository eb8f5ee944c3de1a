//! Seeding of the independent random streams and cheap deterministic hash noise.
//!
//! Every concern (road geometry, scenery, traffic, driver noise) draws from its own
//! [`ChaCha8Rng`], seeded from the run seed, the domain and the concern, so that changing one
//! knob (e.g. the frame rate) never changes the random numbers of another (e.g. the road).
//! Texture noise is a stateless integer hash, so a pixel's colour does not depend on rendering
//! order or threads.
//!
//! ## Reference
//! Steele, Lea, Flood, "Fast splittable pseudorandom number generators" (SplitMix64), OOPSLA 2014.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The random streams of one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub(crate) enum Stream {
    /// Road layout and curvature profile.
    Road = 1,
    /// Trees, signs, overpasses, exits, appearance keyframes.
    Scenery = 2,
    /// Other vehicles.
    Traffic = 3,
    /// Driver noise and speed choice.
    Driver = 4,
    /// Which frames get a recovery view, and its shift and rotation.
    Recovery = 5,
}

/// SplitMix64 finaliser: a bijective 64-bit mix.
#[inline]
pub(crate) fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The RNG of `stream` for run `seed` in domain number `domain`.
pub(crate) fn stream_rng(seed: u64, domain: u64, stream: Stream) -> ChaCha8Rng {
    let s = mix64(mix64(seed ^ mix64(domain.wrapping_mul(0x1000_0001))) ^ stream as u64);
    ChaCha8Rng::seed_from_u64(s)
}

/// A hash of two integers and a salt to `[0, 1)`.
#[inline]
pub(crate) fn hash2(i: i64, j: i64, salt: u32) -> f32 {
    let mut h = (i as u64).wrapping_mul(0x9E37_79B1_85EB_CA87)
        ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (salt as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 32;
    (h >> 40) as f32 * (1.0 / 16_777_216.0)
}

/// `floor` without a libm call (the baseline x86-64 target has no `roundsd`).
#[inline(always)]
pub(crate) fn fast_floor(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x { t - 1 } else { t }
}

/// Bilinear value noise in `[0, 1)` at `(x, y)` (lattice spacing 1).
#[inline]
pub(crate) fn value_noise(x: f64, y: f64, salt: u32) -> f32 {
    let (i, j) = (fast_floor(x), fast_floor(y));
    let tx = (x - i as f64) as f32;
    let ty = (y - j as f64) as f32;
    let a = hash2(i, j, salt);
    let b = hash2(i + 1, j, salt);
    let c = hash2(i, j + 1, salt);
    let d = hash2(i + 1, j + 1, salt);
    let tx = tx * tx * (3.0 - 2.0 * tx);
    let ty = ty * ty * (3.0 - 2.0 * ty);
    let top = a + (b - a) * tx;
    let bot = c + (d - c) * tx;
    top + (bot - top) * ty
}

/// `value_noise(x, 0.0, salt)` with the two hashes of the unused lattice row skipped (the
/// same value: the `y` weight is exactly 0).
#[inline]
pub(crate) fn value_noise_1d(x: f64, salt: u32) -> f32 {
    let i = fast_floor(x);
    let tx = (x - i as f64) as f32;
    let a = hash2(i, 0, salt);
    let b = hash2(i + 1, 0, salt);
    let tx = tx * tx * (3.0 - 2.0 * tx);
    a + (b - a) * tx
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn streams_are_independent_and_reproducible() {
        let a: u64 = stream_rng(1, 0, Stream::Road).random();
        let b: u64 = stream_rng(1, 0, Stream::Road).random();
        let c: u64 = stream_rng(1, 0, Stream::Driver).random();
        let d: u64 = stream_rng(1, 1, Stream::Road).random();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }

    #[test]
    fn noise_is_in_unit_interval() {
        for k in 0..1000 {
            let v = value_noise(k as f64 * 0.37 - 100.0, k as f64 * 0.11, 7);
            assert!((0.0..1.0).contains(&v));
            let x = k as f64 * 0.731 - 300.0;
            assert_eq!(value_noise_1d(x, 11), value_noise(x, 0.0, 11));
        }
    }
}
