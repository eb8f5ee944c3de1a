//! Harder road and light conditions, each an intensity in [0, 1] with 0 = off.
//!
//! Real recordings have what the clean simulator lacks: coarse asphalt texture, sealed cracks
//! and repair patches, worn paint with gaps, shadows of poles, trees and bridges across the
//! lanes, low sun, wet roads and dusk. [`Conditions`] adds each of them to the rendering with
//! the ground truth unchanged (the painted lines are where they always were, visible or not),
//! so lane detection can be measured on them. All intensities at 0 — the default — render
//! byte for byte what the simulator always rendered: every effect is skipped, not multiplied
//! by zero.
//!
//! | key | what it draws (at 1.0) |
//! |---|---|
//! | `grain` | aggregate texture: 3 cm and 12 cm cells, ±30 % of the asphalt's brightness, faded where a pixel covers many cells |
//! | `cracks` | dark sealed cracks 3–6 cm wide: meandering longitudinal ones (wheel paths and lane joints, some 0.3 m beside a lane line) and transverse ones every ~12 m |
//! | `patches` | repair patches 4–14 m × 1.5–4 m, darker fresh asphalt or pale concrete, sharp edges |
//! | `faded` | paint contrast down by 75 %, patchy, and gaps where it has worn off (up to ~45 % of its length) |
//! | `shadows` | a clear low sun from the side, shadows of poles every ~35 m, of canopy across the lanes and of sign gantries every ~120 m |
//! | `glare` | a low sun ahead: veiling glare (contrast down by ~55 % near the sun), a bright sheen on the road towards it |
//! | `wet` | asphalt 45 % darker, sky reflections rising towards the horizon, mirror-like puddles, paint less bright |
//! | `dusk` | ambient light down 65 %, sun down 90 %, a cool tint, sensor noise (σ ≈ 9 levels on cells of ¼ prepared pixel) |
//!
//! The keys are those of `steerlab synth`'s options (`--grain 0.5` …) and of the study's data
//! configuration (`[data.conditions]`); [`Conditions::preset`] names a benchmark set.
//!
//! ## References
//! The effects imitate the failure cases listed in A. Borkar, M. Hayes, M. T. Smith, "A novel
//! lane detection system with efficient ground truth generation", IEEE T-ITS 13(1), 2012, and
//! M. Aly, "Real time detection of lane markers in urban streets", IEEE IV 2008 (shadows,
//! worn paint, cracks, glare); the sensor noise follows the Poisson–Gaussian model of
//! A. Foi et al., IEEE TIP 17(10), 2008 (here with a constant σ).

pub use steerlab_data::conditions::{Conditions, InvalidCondition, PRESETS};

// ---------------------------------------------------------------------------------------------
// Rendering of the conditions (crate-internal). Every function is called only when its
// intensity is > 0, so the clean rendering never reaches this code.

use crate::rng::{fast_floor, hash2, value_noise, value_noise_1d};
use crate::scenery::{Rgb, Weather};

/// Salts of the conditions' noise fields (distinct from the renderer's).
const SALT_GRAIN_FINE: u32 = 101;
const SALT_GRAIN_COARSE: u32 = 102;
const SALT_CRACK_LONG: u32 = 103;
const SALT_CRACK_TRANS: u32 = 104;
const SALT_CRACK_WANDER: u32 = 105;
const SALT_PATCH_CELL: u32 = 106;
const SALT_FADE_GAP: u32 = 107;
const SALT_FADE_PATCHY: u32 = 108;
const SALT_CANOPY: u32 = 109;
const SALT_PUDDLE: u32 = 110;
const SALT_NOISE: u32 = 111;

/// Fine grain cell, m (3 cm) and coarse grain cell (12.5 cm).
const GRAIN_FINE_PER_M: f64 = 33.0;
const GRAIN_COARSE_PER_M: f64 = 8.0;
/// Peak relative brightness change of the grain at intensity 1.
const GRAIN_AMP: f32 = 0.3;
/// Longitudinal crack cells: lateral width (half a lane), m, and length along the road, m.
const CRACK_CELL_Q_M: f32 = 1.75;
const CRACK_CELL_S_M: f64 = 20.0;
/// Transverse cracks: one cell every this many metres.
const CRACK_TRANS_S_M: f64 = 12.0;
/// How much a crack darkens the asphalt it covers (sealant is nearly black).
const CRACK_DARKNESS: f32 = 0.6;
/// Repair-patch cells along the road, m.
const PATCH_CELL_S_M: f64 = 25.0;
/// Candidate patches per cell (each present with probability 0.7 × intensity).
const PATCHES_PER_CELL: u32 = 3;
/// Pole spacing along each outer verge, m, pole height, m, shadow half-width, m.
const POLE_SPACING_M: f64 = 35.0;
const POLE_HEIGHT_M: f64 = 9.0;
const POLE_SHADOW_HALF_W_M: f32 = 0.2;
/// Sign-gantry spacing, m, and the half-width of its shadow band along the road, m.
const GANTRY_SPACING_M: f64 = 120.0;
const GANTRY_SHADOW_HALF_M: f32 = 0.7;
/// Shadow direction on the ground per metre of height (across, along) under `shadows`.
const SIDE_SUN_SHADOW_DIR: [f32; 2] = [1.3, 0.35];
/// Glare: the sun's direction from the camera axis (rad, to the right) and height above the
/// horizon (fraction of the frame height); how much of the colour the veil replaces at its
/// centre; the veil's colour.
const GLARE_SUN_AZ_RAD: f64 = 0.18;
const GLARE_SUN_ABOVE_FRAC: f64 = 0.04;
const GLARE_VEIL: f32 = 0.55;
const GLARE_COLOUR: Rgb = [255.0, 246.0, 226.0];
/// Dusk sensor noise: cells per frame width (¼ prepared pixel) and σ at intensity 1, levels.
const NOISE_CELLS_PER_WIDTH: f64 = 800.0;
const NOISE_SIGMA: f32 = 18.0;

/// [`Conditions`] as the renderer uses them (f32, copied into every row's parameters).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Cond {
    pub grain: f32,
    pub cracks: f32,
    pub patches: f32,
    pub faded: f32,
    pub shadows: f32,
    pub glare: f32,
    pub wet: f32,
    pub dusk: f32,
}

impl From<&Conditions> for Cond {
    fn from(c: &Conditions) -> Cond {
        Cond {
            grain: c.grain as f32,
            cracks: c.cracks as f32,
            patches: c.patches as f32,
            faded: c.faded as f32,
            shadows: c.shadows as f32,
            glare: c.glare as f32,
            wet: c.wet as f32,
            dusk: c.dusk as f32,
        }
    }
}

#[inline]
fn smooth01(x: f32) -> f32 {
    let t = x.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Fraction of a footprint of width `fp` centred at `x` inside `[−hw, hw]`.
#[inline]
fn band(x: f32, hw: f32, fp: f32) -> f32 {
    let h = 0.5 * fp.max(1e-3);
    let lo = (x - h).max(-hw);
    let hi = (x + h).min(hw);
    ((hi - lo) / (2.0 * h)).clamp(0.0, 1.0)
}

impl Cond {
    /// The frame's light under dusk, shadows and glare (applied to the scenery's weather);
    /// `toward_road`: the sign of `d` from the ego carriageway's outer verge towards the road
    /// (the side sun of `shadows` casts the verge's pole shadows across the ego lanes).
    pub fn weather(&self, mut w: Weather, toward_road: f32) -> Weather {
        if self.shadows > 0.0 {
            // A clear, low sun from the side.
            let k = self.shadows;
            w.overcast *= 1.0 - k;
            w.sun = w.sun.max(0.65 * k);
            let target = [toward_road * SIDE_SUN_SHADOW_DIR[0], SIDE_SUN_SHADOW_DIR[1]];
            for (d, t) in w.shadow_dir.iter_mut().zip(target) {
                *d += (t - *d) * k;
            }
        }
        if self.glare > 0.0 {
            // The sun ahead: bright, low, hazy.
            w.overcast *= 1.0 - 0.8 * self.glare;
            w.sun = w.sun.max(0.6 * self.glare);
            w.visibility *= 1.0 - 0.5 * self.glare;
        }
        if self.dusk > 0.0 {
            let k = self.dusk;
            w.ambient *= 1.0 - 0.65 * k;
            w.sun *= 1.0 - 0.9 * k;
            w.tint = [
                w.tint[0] * (1.0 - 0.1 * k),
                w.tint[1] * (1.0 - 0.05 * k),
                w.tint[2] * (1.0 + 0.12 * k),
            ];
        }
        w
    }

    /// Whether any effect changes the paved surface.
    pub fn surface(&self) -> bool {
        self.grain > 0.0 || self.cracks > 0.0 || self.patches > 0.0 || self.wet > 0.0
    }

    /// The paved colour `c` at `(s, q)` with grain, cracks, patches and wet darkening;
    /// `fe`, `fs`: the pixel's footprint across and along the road, m.
    pub fn asphalt(&self, mut c: Rgb, s: f64, q: f32, fe: f32, fs: f32, oncoming: bool) -> Rgb {
        let salt = u32::from(oncoming) * 1000;
        let q64 = q as f64;
        if self.patches > 0.0 {
            let cell = fast_floor(s / PATCH_CELL_S_M);
            for m in 0..PATCHES_PER_CELL {
                let h = |k: u32| {
                    hash2(
                        cell,
                        i64::from(oncoming),
                        SALT_PATCH_CELL + 17 * k + 301 * m,
                    )
                };
                if h(0) < 0.7 * self.patches {
                    let s0 = cell as f64 * PATCH_CELL_S_M + 14.0 * h(1) as f64;
                    let len = 4.0 + 10.0 * h(2) as f64;
                    let qa = -0.3 + 8.0 * h(3);
                    let qw = 1.5 + 2.5 * h(4);
                    let fs1 = fs.max(1e-3);
                    let along = ((s - s0) as f32 / fs1 + 0.5).clamp(0.0, 1.0)
                        * ((s0 + len - s) as f32 / fs1 + 0.5).clamp(0.0, 1.0);
                    let fe1 = fe.max(1e-3);
                    let across = ((q - qa) / fe1 + 0.5).clamp(0.0, 1.0)
                        * ((qa + qw - q) / fe1 + 0.5).clamp(0.0, 1.0);
                    let inside = along * across;
                    if inside > 0.0 {
                        let k = if h(5) < 0.6 { 0.72 } else { 1.3 };
                        let f = 1.0 + (k - 1.0) * inside;
                        c = [c[0] * f, c[1] * f, c[2] * f];
                    }
                }
            }
        }
        if self.grain > 0.0 {
            let fp = fe.max(fs);
            let a_fine = (1.0 - fp * 25.0).clamp(0.0, 1.0);
            let a_coarse = (1.0 - fp * 6.0).clamp(0.0, 1.0);
            let mut t = 0.0;
            if a_fine > 0.0 {
                let g = hash2(
                    fast_floor(s * GRAIN_FINE_PER_M),
                    fast_floor(q64 * GRAIN_FINE_PER_M),
                    SALT_GRAIN_FINE + salt,
                );
                t += (g - 0.5) * a_fine;
            }
            if a_coarse > 0.0 {
                let g = value_noise(
                    s * GRAIN_COARSE_PER_M,
                    q64 * GRAIN_COARSE_PER_M,
                    SALT_GRAIN_COARSE + salt,
                );
                t += (g - 0.5) * 2.0 * a_coarse;
            }
            let f = 1.0 + GRAIN_AMP * self.grain * t;
            c = [c[0] * f, c[1] * f, c[2] * f];
        }
        if self.cracks > 0.0 {
            let cov = self.crack_cover(s, q, fe, fs, salt);
            if cov > 0.0 {
                let f = 1.0 - CRACK_DARKNESS * cov;
                c = [c[0] * f, c[1] * f, c[2] * f];
            }
        }
        if self.wet > 0.0 {
            let f = 1.0 - 0.45 * self.wet;
            c = [c[0] * f, c[1] * f, c[2] * f];
        }
        c
    }

    /// Coverage (0–1) of the pixel by sealed cracks.
    fn crack_cover(&self, s: f64, q: f32, fe: f32, fs: f32, salt: u32) -> f32 {
        let k = self.cracks;
        let mut cov: f32 = 0.0;
        // Longitudinal: at most one per half-lane cell and 20 m segment, wandering within it.
        let li = fast_floor((q / CRACK_CELL_Q_M) as f64);
        let si = fast_floor(s / CRACK_CELL_S_M);
        let h = |n: u32| hash2(li, si, SALT_CRACK_LONG + salt + 31 * n);
        if h(0) < 0.8 * k {
            let u = ((s / CRACK_CELL_S_M) - si as f64) as f32;
            let (a, b) = (0.2 * h(1), 0.8 + 0.2 * h(2));
            if u > a && u < b {
                let qc = (li as f32 + 0.5) * CRACK_CELL_Q_M
                    + 1.2
                        * (value_noise_1d(s * 0.06, SALT_CRACK_WANDER.wrapping_add(li as u32))
                            - 0.5)
                    + 0.08 * (value_noise_1d(s * 1.7, SALT_CRACK_WANDER + 50) - 0.5);
                let hw = 0.02 + 0.025 * h(3);
                cov = cov.max(band(q - qc, hw, fe));
            }
        }
        // Transverse: one per 12 m cell, over part of the carriageway, slanted and jagged.
        let ti = fast_floor(s / CRACK_TRANS_S_M);
        let t = |n: u32| hash2(ti, 7, SALT_CRACK_TRANS + salt + 31 * n);
        if t(0) < 0.7 * k {
            let q0 = -0.5 + 6.0 * t(1);
            let q1 = q0 + 2.0 + 8.0 * t(2);
            if q > q0 && q < q1 {
                let sc = (ti as f64 + 0.5) * CRACK_TRANS_S_M
                    + (4.0 * (t(3) - 0.5)) as f64
                    + (0.25 * (t(4) - 0.5) * q) as f64
                    + (0.12 * (value_noise_1d(q as f64 * 2.0, SALT_CRACK_WANDER + 99) - 0.5))
                        as f64;
                cov = cov.max(band((s - sc) as f32, 0.03, fs));
            }
        }
        cov
    }

    /// Multiplier (0–1) of a marking's coverage at `(s, q)`: worn paint and its gaps.
    pub fn paint(&self, s: f64, q: f32, lane_w: f32, oncoming: bool) -> f32 {
        let mut k = 1.0;
        if self.faded > 0.0 {
            let f = self.faded;
            let line = (q / lane_w).round() as i64 + if oncoming { 100 } else { 0 };
            let g = value_noise_1d(s * 0.15 + line as f64 * 37.1, SALT_FADE_GAP);
            // Gaps: where the slow noise is below the threshold the paint is gone.
            let keep = smooth01((g - 0.45 * f) / 0.06 + 0.5);
            let patchy = value_noise(s * 2.0, q as f64 * 12.0, SALT_FADE_PATCHY);
            k *= keep * (1.0 - 0.75 * f * (0.6 + 0.4 * patchy));
        }
        if self.wet > 0.0 {
            k *= 1.0 - 0.25 * self.wet;
        }
        k
    }

    /// Shadow (0–1) at ground point `(s, d)` of the poles, the canopy and the gantries;
    /// `poles_d`: the `d` of the pole rows; `dir`: shadow displacement per metre of height
    /// (across, along); `fs`: the footprint along the road, m.
    pub fn shadow(&self, s: f64, d: f64, poles_d: [f64; 2], dir: [f32; 2], fs: f32) -> f32 {
        let k = self.shadows;
        let mut sh: f32 = 0.0;
        let (dd, ds) = (dir[0] as f64 * POLE_HEIGHT_M, dir[1] as f64 * POLE_HEIGHT_M);
        for pd in poles_d {
            // The shadow runs from the pole's foot (s_p, pd) to (s_p + ds, pd + dd).
            if dd.abs() < 1e-6 {
                continue;
            }
            let t = (d - pd) / dd;
            if !(0.0..=1.0).contains(&t) {
                continue;
            }
            let s_rel = s - t * ds;
            let n = (s_rel / POLE_SPACING_M).round();
            let e = (s_rel - n * POLE_SPACING_M) as f32;
            // Poles are present where a hash of their index says so (density ∝ intensity).
            if hash2(n as i64, pd.to_bits() as i64 & 0xff, SALT_CANOPY + 7) < 0.4 + 0.6 * k {
                sh = sh.max(band(e, POLE_SHADOW_HALF_W_M, fs));
            }
        }
        // Canopy: blotchy shadows of roadside trees reaching across the lanes.
        let v = value_noise(s * 0.09, d * 0.22, SALT_CANOPY)
            + 0.25 * value_noise(s * 0.9, d * 1.4, SALT_CANOPY + 1);
        sh = sh.max(smooth01((v - (1.25 - 0.6 * k)) / 0.05));
        // Sign gantries.
        let n = (s / GANTRY_SPACING_M).round();
        let e = (s - n * GANTRY_SPACING_M - ds * 0.7) as f32;
        sh = sh.max(band(e, GANTRY_SHADOW_HALF_M, fs));
        sh * k.sqrt()
    }

    /// Reflectance (0–1) of a wet road at ground distance `z` and `(s, q)` (puddles).
    pub fn wet_reflect(&self, z: f64, s: f64, q: f32) -> f32 {
        let k = self.wet;
        let far = smooth01(((z - 4.0) / 56.0) as f32);
        let puddle = value_noise(s * 0.5, q as f64 * 1.6, SALT_PUDDLE);
        let p = smooth01((puddle - (1.0 - 0.22 * k)) / 0.04);
        (k * (0.06 + 0.4 * far)).max(0.6 * k * p)
    }

    /// Image-space effects on the finished buffer: glare (veil and road sheen) and dusk's
    /// sensor noise. `x(i)`, `y(j)`: native coordinates of buffer pixels.
    #[allow(clippy::too_many_arguments)]
    pub fn post(
        &self,
        buf: &mut [u8],
        w: usize,
        h: usize,
        x: &dyn Fn(usize) -> f64,
        y: &dyn Fn(usize) -> f64,
        cam: (f64, f64, f64, f64, f64),
        frame_salt: u32,
    ) {
        let (width, height, f, cx, yh) = cam;
        let xs = cx + f * GLARE_SUN_AZ_RAD.tan();
        let ys = yh - GLARE_SUN_ABOVE_FRAC * height;
        let cell = width / NOISE_CELLS_PER_WIDTH;
        for j in 0..h {
            let yj = y(j);
            let row = &mut buf[j * w * 3..(j + 1) * w * 3];
            for (i, px) in row.chunks_exact_mut(3).enumerate() {
                let xi = x(i);
                let mut c = [px[0] as f32, px[1] as f32, px[2] as f32];
                if self.glare > 0.0 {
                    let r2 = ((xi - xs).powi(2) + (yj - ys).powi(2)) / (0.35 * width).powi(2);
                    let g = self.glare * (0.3 + 0.7 * (-r2).exp() as f32);
                    let veil = GLARE_VEIL * g;
                    let sheen = if yj > yh {
                        let ex = ((xi - xs) / (0.15 * width)).powi(2);
                        let ey = (yj - yh) / (0.25 * height);
                        self.glare * 0.5 * (-(ex + ey)).exp() as f32
                    } else {
                        0.0
                    };
                    for (v, gc) in c.iter_mut().zip(GLARE_COLOUR) {
                        *v = *v * (1.0 - veil) + gc * veil + gc * sheen;
                    }
                }
                if self.dusk > 0.0 {
                    let (ci, cj) = (fast_floor(xi / cell), fast_floor(yj / cell));
                    for (ch, v) in c.iter_mut().enumerate() {
                        let salt = SALT_NOISE
                            .wrapping_add(frame_salt.wrapping_mul(7))
                            .wrapping_add(ch as u32);
                        // Sum of two uniforms: a triangular distribution of σ ≈ 0.41.
                        let n = hash2(ci, cj, salt) + hash2(cj, ci, salt ^ 0x5555) - 1.0;
                        *v += n * (NOISE_SIGMA / 0.408) * self.dusk;
                    }
                }
                px[0] = c[0].clamp(0.0, 255.0) as u8;
                px[1] = c[1].clamp(0.0, 255.0) as u8;
                px[2] = c[2].clamp(0.0, 255.0) as u8;
            }
        }
    }
}
