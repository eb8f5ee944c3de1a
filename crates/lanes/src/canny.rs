//! Canny edges of a luma plane, computed as OpenCV does.
//!
//! The steps are those of `cv2.Canny(cv2.GaussianBlur(luma, (7, 7), 1.4,
//! borderType=cv2.BORDER_REPLICATE), low, high, apertureSize=3, L2gradient=True)`, so OpenCV
//! thresholds carry over and `bench/compare` checks the edge maps against OpenCV (F1 of edge
//! pixels within 1 px ≥ 0.95):
//!
//! 1. Gaussian blur σ = 1.4, a separable 7-tap kernel (radius 3) in OpenCV's 8-bit fixed point,
//!    borders replicated, rounded back to `u8` (bit-exact with OpenCV's);
//! 2. 3×3 Sobel gradients `gx`, `gy` (borders replicated) and the squared L2 magnitude
//!    `gx² + gy²`, compared with `low²` and `high²` (largest magnitude ≈ 1140);
//! 3. non-maximum suppression along the gradient direction quantised to 0/45/90/135° with
//!    OpenCV's tie rule (strictly greater than the neighbour before, ≥ the one after, on the
//!    horizontal and vertical directions; strictly greater than both on the diagonals) and
//!    `tan 22.5°` in 15-bit fixed point; pixels outside the image have magnitude 0;
//! 4. hysteresis: pixels with magnitude > `high` start edges, which grow through the 8
//!    neighbours with magnitude > `low` that survived step 3. Border pixels can be edges.
//!
//! Earlier versions called `imageproc::edges::canny`, which truncates the blur, follows
//! 6 of the 8 neighbours in hysteresis and never marks the border: on the 200×66 frames its
//! edges agreed with OpenCV's at F1 0.86–0.92 (measured by `bench/compare`), now ≥ 0.95. The
//! code below is also faster (integer Sobel and NMS on padded rows; see `bench/compare`).
//!
//! ## Reference
//! J. Canny, "A computational approach to edge detection", IEEE TPAMI 8(6), 1986;
//! OpenCV `modules/imgproc/src/canny.cpp`.

use image::GrayImage;
use serde::{Deserialize, Serialize};

use crate::error::{LanesError, Result};

/// Hysteresis thresholds of the Canny detector, on the L2 Sobel magnitude scale (0 to ≈ 1140).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CannyOptions {
    /// Weak-edge threshold (default 15).
    pub low: f32,
    /// Strong-edge threshold (default 40).
    pub high: f32,
}

impl Default for CannyOptions {
    /// `low = 15`, `high = 40`: chosen on the prepared 200×66 grid, where the downscale (9.6× in
    /// x) already smooths noise and distant dashes are faint after the σ = 1.4 blur (measured on
    /// simulator data: 30 / 70 lost a third of the dashed lines, 10 / 25 added texture edges that
    /// pulled fits). Raise both (e.g. OpenCV's usual 50 / 150) for noisy full-size frames.
    fn default() -> Self {
        Self {
            low: 15.0,
            high: 40.0,
        }
    }
}

impl CannyOptions {
    /// Thresholds `low`, `high`.
    pub fn new(low: f32, high: f32) -> Self {
        Self { low, high }
    }

    /// Checks `0 < low <= high`, both finite.
    pub fn validate(&self) -> Result<()> {
        if !(self.low.is_finite()
            && self.high.is_finite()
            && self.low > 0.0
            && self.low <= self.high)
        {
            return Err(LanesError::Thresholds {
                low: self.low,
                high: self.high,
            });
        }
        Ok(())
    }
}

/// Canny edges of `image`: a binary image of the same size, 255 on edges, 0 elsewhere.
///
/// Errors when the thresholds are invalid or the image is smaller than 3×3.
pub fn canny(image: &GrayImage, opts: &CannyOptions) -> Result<GrayImage> {
    opts.validate()?;
    let (width, height) = image.dimensions();
    if width < 3 || height < 3 {
        return Err(LanesError::ImageTooSmall { width, height });
    }
    let edges = canny_raw(image.as_raw(), width as usize, height as usize, opts);
    Ok(GrayImage::from_raw(width, height, edges).expect("one byte per pixel"))
}

/// σ of the Gaussian blur before the gradients (px).
pub const BLUR_SIGMA_PX: f64 = 1.4;
/// Radius of the blur kernel (7 taps).
const BLUR_RADIUS: usize = 3;

/// The 7-tap Gaussian kernel of σ = [`BLUR_SIGMA_PX`] in 8-bit fixed point (taps sum to 256):
/// `round(256 · k)` of the normalised kernel, any rounding excess taken from the centre tap.
/// For σ = 1.4 this is `[7, 27, 57, 74, 57, 27, 7]`, and with it the two passes below equal
/// `cv2.GaussianBlur(u8, (7, 7), 1.4, borderType=BORDER_REPLICATE)` bit for bit (OpenCV's
/// fixed-point path for `u8`; checked on random images), where a float blur rounded at the end
/// differs from it on 14 % of the pixels by one level.
fn blur_kernel() -> [u32; 2 * BLUR_RADIUS + 1] {
    let w: Vec<f64> = (0..=2 * BLUR_RADIUS)
        .map(|i| {
            let x = i as f64 - BLUR_RADIUS as f64;
            (-x * x / (2.0 * BLUR_SIGMA_PX * BLUR_SIGMA_PX)).exp()
        })
        .collect();
    let sum: f64 = w.iter().sum();
    let mut k = [0u32; 2 * BLUR_RADIUS + 1];
    for (o, v) in k.iter_mut().zip(&w) {
        *o = (256.0 * v / sum).round() as u32;
    }
    let total: u32 = k.iter().sum();
    k[BLUR_RADIUS] = (k[BLUR_RADIUS] + 256).saturating_sub(total);
    k
}

/// The blurred image with a one-pixel replicated border: `(w + 2) × (h + 2)` bytes.
///
/// Both passes run row by row over slices the compiler vectorises (symmetric taps summed
/// first); the horizontal pass keeps only the 7 rows the vertical one needs, in a ring.
pub(crate) fn blur_padded(src: &[u8], w: usize, h: usize) -> Vec<u8> {
    let k = blur_kernel();
    let r = BLUR_RADIUS;
    let taps = 2 * r + 1;
    let pw = w + 2;
    let mut out = vec![0u8; pw * (h + 2)];
    // Ring of horizontally blurred rows (8 fractional bits; ≤ 255 · 256 fits u16): source row
    // `sy` lives in slot `sy % 7`.
    let mut ring = vec![0u16; taps * w];
    let mut row = vec![0u8; w + 2 * r];
    let mut next = 0; // next source row to blur horizontally
    for y in 0..h {
        let last = (y + r).min(h - 1);
        while next <= last {
            blur_row_h(
                &src[next * w..(next + 1) * w],
                &mut row,
                &k,
                &mut ring[(next % taps) * w..][..w],
            );
            next += 1;
        }
        let slot = |i: usize| {
            let sy = (y + i).saturating_sub(r).min(h - 1);
            &ring[(sy % taps) * w..][..w]
        };
        let rows = [
            slot(0),
            slot(1),
            slot(2),
            slot(3),
            slot(4),
            slot(5),
            slot(6),
        ];
        let o = &mut out[(y + 1) * pw..(y + 2) * pw];
        blur_row_v(&rows, &k, &mut o[1..=w]);
        o[0] = o[1];
        o[w + 1] = o[w];
    }
    out.copy_within(pw..2 * pw, 0);
    out.copy_within(h * pw..(h + 1) * pw, (h + 1) * pw);
    out
}

/// Horizontal 7-tap pass of one row `s` (borders replicated through `row`, `w + 6` bytes).
#[multiversion::multiversion(targets("x86_64+avx2", "x86_64+sse4.1"))]
fn blur_row_h(s: &[u8], row: &mut [u8], k: &[u32; 2 * BLUR_RADIUS + 1], t: &mut [u16]) {
    let (w, r) = (s.len(), BLUR_RADIUS);
    row[r..r + w].copy_from_slice(s);
    for i in 0..r {
        row[i] = s[0];
        row[r + w + i] = s[w - 1];
    }
    let p = |i: usize| &row[i..i + w];
    let (p0, p1, p2, p3, p4, p5, p6) = (p(0), p(1), p(2), p(3), p(4), p(5), p(6));
    let (k0, k1, k2, k3) = (k[0] as u16, k[1] as u16, k[2] as u16, k[3] as u16);
    for x in 0..w {
        let u = |v: &[u8]| v[x] as u16;
        t[x] = k0 * (u(p0) + u(p6)) + k1 * (u(p1) + u(p5)) + k2 * (u(p2) + u(p4)) + k3 * u(p3);
    }
}

/// Vertical 7-tap pass over the horizontally blurred `rows` (16 fractional bits), rounded.
#[multiversion::multiversion(targets("x86_64+avx2", "x86_64+sse4.1"))]
fn blur_row_v(rows: &[&[u16]; 2 * BLUR_RADIUS + 1], k: &[u32; 2 * BLUR_RADIUS + 1], o: &mut [u8]) {
    let w = o.len();
    let [t0, t1, t2, t3, t4, t5, t6] = rows.map(|t| &t[..w]);
    for x in 0..w {
        let u = |v: &[u16]| v[x] as u32;
        let a =
            k[0] * (u(t0) + u(t6)) + k[1] * (u(t1) + u(t5)) + k[2] * (u(t2) + u(t4)) + k[3] * u(t3);
        o[x] = ((a + (1 << 15)) >> 16).min(255) as u8;
    }
}

/// `tan 22.5°` in 15-bit fixed point, as OpenCV.
const TG22: i64 = 13_573;
const CANNY_SHIFT: u32 = 15;

/// 3×3 Sobel gradients and squared magnitude of one row of the padded blurred image, from
/// its rows above (`up`), at (`mid`) and below (`dn`), each `w + 2` bytes; writes the `w`
/// interior values.
#[multiversion::multiversion(targets("x86_64+avx2", "x86_64+sse4.1"))]
fn sobel_row(up: &[u8], mid: &[u8], dn: &[u8], gx: &mut [i16], gy: &mut [i16], mag: &mut [i32]) {
    let w = mag.len();
    let (gx, gy) = (&mut gx[..w], &mut gy[..w]);
    let (u0, u1, u2) = (&up[..w], &up[1..=w], &up[2..w + 2]);
    let (m0, m2) = (&mid[..w], &mid[2..w + 2]);
    let (d0, d1, d2) = (&dn[..w], &dn[1..=w], &dn[2..w + 2]);
    for x in 0..w {
        let v = |s: &[u8]| s[x] as i16;
        let dx = (v(u2) - v(u0)) + 2 * (v(m2) - v(m0)) + (v(d2) - v(d0));
        let dy = (v(d0) + 2 * v(d1) + v(d2)) - (v(u0) + 2 * v(u1) + v(u2));
        gx[x] = dx;
        gy[x] = dy;
        mag[x] = dx as i32 * dx as i32 + dy as i32 * dy as i32;
    }
}

/// Canny edges (0 / 255) of a `w`×`h` luma plane; `w, h ≥ 1`.
///
/// Gradients and magnitudes are computed a row ahead of the non-maximum suppression and kept
/// in a ring of three rows, so the working set stays in cache on 1920×1200 frames; the map
/// for hysteresis is the only full-size buffer besides the blurred image. Measured with
/// `bench/compare` (`canny_full`) on this project's machine: 32 ms per 1920×1200 frame before
/// (three full-size `i32` planes, scalar code), about 4 ms after (243 frames/s at 1 thread,
/// 1.5× OpenCV 5's `GaussianBlur` + `Canny`).
fn canny_raw(src: &[u8], w: usize, h: usize, opts: &CannyOptions) -> Vec<u8> {
    let b = blur_padded(src, w, h);
    let pw = w + 2;
    // OpenCV: thresholds squared, then floored.
    let low = (opts.low as f64 * opts.low as f64).floor() as i32;
    let high = (opts.high as f64 * opts.high as f64).floor() as i32;
    // Ring of 3 padded rows (one zero pixel each side): padded row `y` (1..=h) in slot
    // `y % 3`; rows 0 and h + 1, outside the image, have magnitude 0.
    let mut mag = vec![0i32; 3 * pw];
    let mut gx = vec![0i16; 3 * pw];
    let mut gy = vec![0i16; 3 * pw];
    let fill = |y: usize, mag: &mut [i32], gx: &mut [i16], gy: &mut [i16]| {
        let s = (y % 3) * pw;
        let (m, x, yy) = (&mut mag[s..s + pw], &mut gx[s..s + pw], &mut gy[s..s + pw]);
        if y == 0 || y == h + 1 {
            m.fill(0);
            return;
        }
        let row = |r: usize| &b[r * pw..(r + 1) * pw];
        sobel_row(
            row(y - 1),
            row(y),
            row(y + 1),
            &mut x[1..],
            &mut yy[1..],
            &mut m[1..=w],
        );
    };
    fill(0, &mut mag, &mut gx, &mut gy);
    fill(1, &mut mag, &mut gx, &mut gy);
    // 0: candidate (weak), 1: not an edge, 2: edge.
    let mut map = vec![1u8; pw * (h + 2)];
    let mut stack = Vec::new();
    for y in 1..=h {
        fill(y + 1, &mut mag, &mut gx, &mut gy);
        let row = |r: usize| &mag[(r % 3) * pw..][..pw];
        let s = (y % 3) * pw;
        let grad = (&gx[s..s + pw], &gy[s..s + pw]);
        let rows = [row(y - 1), row(y), row(y + 1)];
        suppress_row(rows, grad, (low, high), y * pw, &mut map, &mut stack);
    }
    hysteresis(&mut map, pw, &mut stack);
    edges_from_map(&map, w, h)
}

/// Non-maximum suppression of one padded row of magnitudes `[up, mid, dn]` (each `w + 2`
/// wide) with its gradients `(gx, gy)` and squared thresholds `(low, high)`: its maxima above
/// `low` become candidates (0) in `map` from `base` on, those above `high` edges (2, pushed
/// on `stack`). Inlined into [`canny_raw`], so the loop compiles as it did there.
#[inline(always)]
fn suppress_row(
    [up, mid, dn]: [&[i32]; 3],
    (rx, ry): (&[i16], &[i16]),
    (low, high): (i32, i32),
    base: usize,
    map: &mut [u8],
    stack: &mut Vec<usize>,
) {
    let w = mid.len() - 2;
    let mut x = 1;
    while x <= w {
        // Runs of weak pixels are skipped 16 at a time (a vectorised test).
        if x + 16 <= w + 1 && mid[x..x + 16].iter().all(|&m| m <= low) {
            x += 16;
            continue;
        }
        let j = x;
        x += 1;
        let m = mid[j];
        if m <= low {
            continue;
        }
        let x = j;
        let (dx, dy) = (rx[x] as i64, ry[x] as i64);
        let xs = dx.abs();
        let ys = dy.abs() << CANNY_SHIFT;
        let tg22x = xs * TG22;
        let keep = if ys < tg22x {
            m > mid[x - 1] && m >= mid[x + 1]
        } else {
            let tg67x = tg22x + (xs << (CANNY_SHIFT + 1));
            if ys > tg67x {
                m > up[x] && m >= dn[x]
            } else if (dx ^ dy) < 0 {
                m > up[x + 1] && m > dn[x - 1]
            } else {
                m > up[x - 1] && m > dn[x + 1]
            }
        };
        if keep {
            if m > high {
                map[base + x] = 2;
                stack.push(base + x);
            } else {
                map[base + x] = 0;
            }
        }
    }
}

/// The edges (255) of a padded hysteresis `map` (value 2) as a `w`×`h` image.
fn edges_from_map(map: &[u8], w: usize, h: usize) -> Vec<u8> {
    let pw = w + 2;
    let mut out = vec![0u8; w * h];
    for y in 0..h {
        let m = &map[(y + 1) * pw + 1..(y + 1) * pw + 1 + w];
        for (o, &v) in out[y * w..(y + 1) * w].iter_mut().zip(m) {
            *o = if v == 2 { 255 } else { 0 };
        }
    }
    out
}

/// Grows the edges on `stack` (value 2 in `map`, a padded grid `pw` wide whose border is
/// never a candidate) through the 8 neighbours that are candidates (value 0).
fn hysteresis(map: &mut [u8], pw: usize, stack: &mut Vec<usize>) {
    let offsets = [
        -(pw as isize) - 1,
        -(pw as isize),
        -(pw as isize) + 1,
        -1,
        1,
        pw as isize - 1,
        pw as isize,
        pw as isize + 1,
    ];
    while let Some(j) = stack.pop() {
        for o in offsets {
            let n = (j as isize + o) as usize;
            if map[n] == 0 {
                map[n] = 2;
                stack.push(n);
            }
        }
    }
}

/// Canny edges of a luma plane `luma` (row-major, `width`×`height` bytes; e.g. the Y plane of
/// a prepared planar YUV frame, its first `width * height` bytes).
pub fn canny_luma(luma: &[u8], width: u32, height: u32, opts: &CannyOptions) -> Result<GrayImage> {
    let expected = width as usize * height as usize;
    if luma.len() != expected {
        return Err(LanesError::BufferSize {
            what: "luma plane",
            width,
            height,
            expected,
            got: luma.len(),
        });
    }
    opts.validate()?;
    if width < 3 || height < 3 {
        return Err(LanesError::ImageTooSmall { width, height });
    }
    // No copy of the input (2.3 MB on a full frame).
    let edges = canny_raw(luma, width as usize, height as usize, opts);
    Ok(GrayImage::from_raw(width, height, edges).expect("one byte per pixel"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    // The straightforward implementation (full-size planes, scalar loops) that was checked
    // against OpenCV first; the fast one must give the same edges, pixel for pixel.
    /// The blurred image with a one-pixel replicated border: `(w + 2) × (h + 2)` bytes.
    fn blur_padded_reference(src: &[u8], w: usize, h: usize) -> Vec<u8> {
        let k = blur_kernel();
        let r = BLUR_RADIUS;
        // Horizontal pass (8 fractional bits; ≤ 255 · 256 fits u16), borders replicated through a
        // padded row.
        let mut tmp = vec![0u16; w * h];
        let mut row = vec![0u8; w + 2 * r];
        for y in 0..h {
            let s = &src[y * w..(y + 1) * w];
            row[r..r + w].copy_from_slice(s);
            for i in 0..r {
                row[i] = s[0];
                row[r + w + i] = s[w - 1];
            }
            let t = &mut tmp[y * w..(y + 1) * w];
            for (x, o) in t.iter_mut().enumerate() {
                let p = &row[x..x + 2 * r + 1];
                let mut acc = 0u32;
                for (kv, &pv) in k.iter().zip(p) {
                    acc += kv * pv as u32;
                }
                *o = acc as u16;
            }
        }
        // Vertical pass (16 fractional bits), rounded, into the padded output.
        let pw = w + 2;
        let mut out = vec![0u8; pw * (h + 2)];
        let mut acc = vec![0u32; w];
        for y in 0..h {
            acc.iter_mut().for_each(|a| *a = 0);
            for (i, &kv) in k.iter().enumerate() {
                let sy = (y + i).saturating_sub(r).min(h - 1);
                let t = &tmp[sy * w..(sy + 1) * w];
                for (a, &tv) in acc.iter_mut().zip(t) {
                    *a += kv * tv as u32;
                }
            }
            let o = &mut out[(y + 1) * pw..(y + 2) * pw];
            for (ov, &a) in o[1..=w].iter_mut().zip(&acc) {
                *ov = ((a + (1 << 15)) >> 16).min(255) as u8;
            }
            o[0] = o[1];
            o[w + 1] = o[w];
        }
        out.copy_within(pw..2 * pw, 0);
        out.copy_within(h * pw..(h + 1) * pw, (h + 1) * pw);
        out
    }

    /// Canny edges (0 / 255) of a `w`×`h` luma plane; `w, h ≥ 1`.
    fn canny_reference(src: &[u8], w: usize, h: usize, opts: &CannyOptions) -> Vec<u8> {
        let b = blur_padded_reference(src, w, h);
        let pw = w + 2;
        // Squared magnitude and gradients on a grid padded by one pixel of zero magnitude.
        let mut mag = vec![0i32; pw * (h + 2)];
        let mut gx = vec![0i32; pw * (h + 2)];
        let mut gy = vec![0i32; pw * (h + 2)];
        for y in 1..=h {
            let (up, mid, dn) = (
                &b[(y - 1) * pw..y * pw],
                &b[y * pw..(y + 1) * pw],
                &b[(y + 1) * pw..(y + 2) * pw],
            );
            let base = y * pw;
            for x in 1..=w {
                let p = |r: &[u8], dx: usize| r[x + dx - 1] as i32;
                let dx =
                    (p(up, 2) + 2 * p(mid, 2) + p(dn, 2)) - (p(up, 0) + 2 * p(mid, 0) + p(dn, 0));
                let dy =
                    (p(dn, 0) + 2 * p(dn, 1) + p(dn, 2)) - (p(up, 0) + 2 * p(up, 1) + p(up, 2));
                gx[base + x] = dx;
                gy[base + x] = dy;
                mag[base + x] = dx * dx + dy * dy;
            }
        }
        // OpenCV: thresholds squared, then floored.
        let low = (opts.low as f64 * opts.low as f64).floor() as i32;
        let high = (opts.high as f64 * opts.high as f64).floor() as i32;
        // 0: candidate (weak), 1: not an edge, 2: edge.
        let mut map = vec![1u8; pw * (h + 2)];
        let mut stack = Vec::new();
        for y in 1..=h {
            for x in 1..=w {
                let j = y * pw + x;
                let m = mag[j];
                if m <= low {
                    continue;
                }
                let (dx, dy) = (gx[j] as i64, gy[j] as i64);
                let xs = dx.abs();
                let ys = dy.abs() << CANNY_SHIFT;
                let tg22x = xs * TG22;
                let keep = if ys < tg22x {
                    m > mag[j - 1] && m >= mag[j + 1]
                } else {
                    let tg67x = tg22x + (xs << (CANNY_SHIFT + 1));
                    if ys > tg67x {
                        m > mag[j - pw] && m >= mag[j + pw]
                    } else if (dx ^ dy) < 0 {
                        m > mag[j - pw + 1] && m > mag[j + pw - 1]
                    } else {
                        m > mag[j - pw - 1] && m > mag[j + pw + 1]
                    }
                };
                if keep {
                    if m > high {
                        map[j] = 2;
                        stack.push(j);
                    } else {
                        map[j] = 0;
                    }
                }
            }
        }
        // Hysteresis and the output are the shared functions; only the steps above differ.
        hysteresis(&mut map, pw, &mut stack);
        edges_from_map(&map, w, h)
    }

    fn random_plane(w: usize, h: usize, seed: u64) -> Vec<u8> {
        let mut s = seed | 1;
        (0..w * h)
            .map(|i| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                // Smooth ramps plus noise: edges of every direction, many ties.
                let ramp = ((i % w) * 3 + (i / w) * 2) as u64;
                ((ramp + (s >> 60)) % 256) as u8
            })
            .collect()
    }

    #[test]
    fn fast_canny_equals_the_reference_on_a_large_frame() {
        let (w, h) = (331, 207);
        for seed in [1, 7] {
            let src = random_plane(w, h, seed);
            for opts in [CannyOptions::default(), CannyOptions::new(3.0, 9.0)] {
                let fast = canny_raw(&src, w, h, &opts);
                assert!(fast.contains(&255), "no edges at all: a useless comparison");
                assert_eq!(
                    fast,
                    canny_reference(&src, w, h, &opts),
                    "seed {seed}, {opts:?}"
                );
            }
        }
    }

    #[test]
    fn test_canny_finds_a_step_and_nothing_on_flat() {
        let mut img = GrayImage::from_pixel(40, 20, image::Luma([50]));
        for y in 0..20 {
            for x in 20..40 {
                img.put_pixel(x, y, image::Luma([200]));
            }
        }
        let e = canny(&img, &CannyOptions::default()).unwrap();
        let cols: Vec<u32> = (0..40).filter(|&x| e.get_pixel(x, 10)[0] == 255).collect();
        assert!(
            !cols.is_empty() && cols.iter().all(|&x| (19..=20).contains(&x)),
            "{cols:?}"
        );
        let flat = GrayImage::from_pixel(40, 20, image::Luma([90]));
        assert!(
            canny(&flat, &CannyOptions::default())
                .unwrap()
                .iter()
                .all(|&p| p == 0)
        );
    }

    #[test]
    fn bad_thresholds_and_tiny_images_are_errors_not_panics() {
        let img = GrayImage::new(10, 10);
        let e = canny(&img, &CannyOptions::new(80.0, 20.0)).unwrap_err();
        assert!(e.to_string().contains("low 80"), "{e}");
        assert!(canny(&img, &CannyOptions::new(f32::NAN, 20.0)).is_err());
        assert!(canny(&GrayImage::new(2, 10), &CannyOptions::default()).is_err());
        assert!(canny(&GrayImage::new(0, 0), &CannyOptions::default()).is_err());
        let e = canny_luma(&[0; 10], 4, 4, &CannyOptions::default()).unwrap_err();
        assert!(e.to_string().contains("expected 16"), "{e}");
    }

    proptest! {
        #[test]
        fn canny_output_is_binary_and_same_size(w in 3u32..24, h in 3u32..24, seed in any::<u64>()) {
            let mut s = seed | 1;
            let data: Vec<u8> = (0..w * h).map(|_| { s ^= s << 13; s ^= s >> 7; s ^= s << 17; (s >> 56) as u8 }).collect();
            let e = canny_luma(&data, w, h, &CannyOptions::default()).unwrap();
            prop_assert_eq!(e.dimensions(), (w, h));
            prop_assert!(e.iter().all(|&p| p == 0 || p == 255));
            let (w, h) = (w as usize, h as usize);
            prop_assert_eq!(e.into_raw(), canny_reference(&data, w, h, &CannyOptions::default()));
        }
    }
}
