//! The sky rows: gradient, clouds and the distant tree line.

use super::{FrameCtx, View, lerp3, put_px, scale3};
use crate::rng::{fast_floor, hash2, value_noise_1d};
use crate::scenery::Rgb;

/// Zenith colour of a fully overcast sky.
const OVERCAST_ZENITH: Rgb = [172.0, 176.0, 182.0];
/// Colour of a dense cloud.
const CLOUD_WHITE: Rgb = [238.0, 238.0, 240.0];
/// Distance of the distant tree line (its height in px is `treeline_m · f / this`), m.
const TREELINE_DIST_M: f64 = 900.0;
const SALT_CLOUDS: u32 = 5;
const SALT_TREELINE_COARSE: u32 = 77;
const SALT_TREELINE_FINE: u32 = 78;

/// The sky rows' buffers, kept from frame to frame.
#[derive(Default)]
pub(super) struct SkyScratch {
    /// Per-column azimuth-dependent values.
    cols: Vec<SkyCol>,
    cloud_top: Vec<f32>,
    cloud_bot: Vec<f32>,
}

/// The sky rows' state: the per-column tables (built on the first sky row) and the cloud
/// lattice hashes of the current row.
pub(super) struct SkyRows<'f, 'a, 's> {
    frame: &'f FrameCtx<'a>,
    /// Camera heading, rad.
    psi: f64,
    /// Distant tree line height, native px.
    tl_px: f32,
    /// Colour of the distant tree line.
    tl_col: Rgb,
    /// Whether `scratch.cols` holds this frame's columns (built on the first sky row).
    cols_built: bool,
    scratch: &'s mut SkyScratch,
}

impl<'f, 'a, 's> SkyRows<'f, 'a, 's> {
    pub fn new(
        frame: &'f FrameCtx<'a>,
        psi: f64,
        scratch: &'s mut SkyScratch,
    ) -> SkyRows<'f, 'a, 's> {
        let scene = frame.scene;
        let pal = &scene.scenery.palette;
        let w = &frame.weather;
        SkyRows {
            frame,
            psi,
            tl_px: (scene.scenery.treeline_m as f64 * scene.cam.f / TREELINE_DIST_M) as f32,
            tl_col: lerp3(
                scale3(pal.crown[1], w.ambient + 0.5 * w.sun),
                frame.haze,
                0.6,
            ),
            cols_built: false,
            scratch,
        }
    }

    /// Per-column sky tables: azimuth, tree-line height, and the cloud noise's lattice column
    /// and smoothstepped fraction (the clouds are `value_noise(az · 6, above / f · 14)`, whose
    /// lattice hashes are computed once per row instead of four times per pixel).
    fn build_cols(&mut self, view: &View) {
        let cam = &self.frame.scene.cam;
        let (psi, tl_px) = (self.psi, self.tl_px);
        self.scratch.cols.clear();
        self.scratch.cols.extend((0..view.w).map(|i| {
            let az = ((view.x(i) - cam.cx) / cam.f).atan() + psi;
            let tl = tl_px
                * (0.4
                    + 0.8 * value_noise_1d(az * 40.0, SALT_TREELINE_COARSE)
                    + 0.35 * value_noise_1d(az * 400.0, SALT_TREELINE_FINE));
            let x = az * 6.0;
            let cell = fast_floor(x);
            let tx = (x - cell as f64) as f32;
            SkyCol {
                tl,
                cell,
                tx: tx * tx * (3.0 - 2.0 * tx),
            }
        }));
        self.cols_built = true;
    }

    /// Shades a row at native height `y` (at or above the horizon): sky gradient, clouds and
    /// the distant tree line.
    pub fn shade_row(&mut self, row: &mut [u8], y: f64, view: &View) {
        let cam = &self.frame.scene.cam;
        let pal = &self.frame.scene.scenery.palette;
        let weather = &self.frame.weather;
        let t = (((cam.yh - y) / cam.yh.max(1.0)) as f32).clamp(0.0, 1.0);
        let zen = lerp3(pal.sky_zenith, OVERCAST_ZENITH, weather.overcast);
        let sky = lerp3(self.frame.haze, zen, t.powf(0.55));
        if !self.cols_built {
            self.build_cols(view);
        }
        let above = (cam.yh - y) as f32;
        let cy = (above as f64) / cam.f * 14.0;
        let cj = fast_floor(cy);
        let ty = (cy - cj as f64) as f32;
        let ty = ty * ty * (3.0 - 2.0 * ty);
        let SkyScratch {
            cols,
            cloud_top,
            cloud_bot,
        } = &mut *self.scratch;
        let c_lo = cols.iter().map(|c| c.cell).min().unwrap_or(0);
        let c_hi = cols.iter().map(|c| c.cell).max().unwrap_or(0);
        cloud_top.clear();
        cloud_bot.clear();
        for ci in c_lo..=c_hi + 1 {
            cloud_top.push(hash2(ci, cj, SALT_CLOUDS));
            cloud_bot.push(hash2(ci, cj + 1, SALT_CLOUDS));
        }
        let cloud_k = 0.3 + 0.7 * (1.0 - weather.overcast);
        for (sc, px) in cols.iter().zip(row.chunks_exact_mut(3)) {
            let c = if above < sc.tl {
                self.tl_col
            } else {
                let k = (sc.cell - c_lo) as usize;
                let (a, b) = (cloud_top[k], cloud_top[k + 1]);
                let (c, d) = (cloud_bot[k], cloud_bot[k + 1]);
                let top = a + (b - a) * sc.tx;
                let bot = c + (d - c) * sc.tx;
                let cl = top + (bot - top) * ty;
                let cloud = ((cl - 0.55) * 3.0).clamp(0.0, 1.0) * cloud_k;
                lerp3(sky, CLOUD_WHITE, cloud * 0.8)
            };
            put_px(px, c);
        }
    }
}

/// Per-column constants of the sky.
struct SkyCol {
    /// Height of the distant tree line, px.
    tl: f32,
    /// Cloud-noise lattice column.
    cell: i64,
    /// Smoothstepped fraction within `cell`.
    tx: f32,
}
