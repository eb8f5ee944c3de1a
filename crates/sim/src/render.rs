//! Rendering one frame: per-pixel inverse perspective for the ground, billboards for the rest.
//!
//! The camera is a pinhole at driver-eye height (1.2 m) with zero pitch and roll, horizontal
//! field of view `hfov_deg`, principal point at the image centre column and at the horizon row
//! `horizon_frac · height` (default 0.3167 → row 380 of 1200, above the paper's 400-row crop).
//!
//! For an image row `y` below the horizon the flat ground lies at forward distance
//! `z = h_cam · f / (y − y_h)`. The reference line of the road, transformed into the camera
//! frame, gives its lateral position `x_c(z)`, heading `φ(z)` and arc length `s(z)`; a pixel at
//! column `u` sees the ground at lateral `X = −(u − c_x) z / f` (left positive), i.e. at
//! `d = (X − x_c) cos φ` from the reference line and arc length `s + (X − x_c) sin φ`. The
//! ground is shaded from `(d, s)`: lanes, markings (box-filtered analytically over the pixel's
//! footprint, so they do not alias), shoulders, median, verges, the oncoming carriageway,
//! asphalt texture and shadow bands. Trees, signs, overpasses and vehicles are then drawn as
//! camera-facing rectangles from far to near, and everything is blended with the haze by
//! distance.
//!
//! # Full frames: sky and ground shaded on every second row
//! Full native frames ([`View::full`], used by `synth_to_folder` and `render_frame_rgb`)
//! shade the sky and the ground on every [`FULL_FRAME_ROW_STEP`]-th (second) row, plus the
//! rows next to the horizon and the last row. Each row in between is first filled with the
//! linear interpolation (rounded mean) of the shaded rows above and below it; then the
//! columns within a band around every lane marking (edge lines, lane lines, exit-ramp lines,
//! on both carriageways; half-width 0.1 m plus three footprints plus the line's per-row
//! shift) are shaded exactly, so markings are rendered at full resolution in both directions
//! and thin, shallow far lines stay whole. What is interpolated is the smooth part: sky,
//! clouds, asphalt and grass texture (the fine 4 cm grain thus has half the vertical
//! resolution), shadow edges and the edges between asphalt, gravel and grass. Trees, signs,
//! overpasses and vehicles are drawn on every row at full resolution. The `.steer` path's
//! reduced views shade every row.
//!
//! # Cost per pixel
//! Per ground row the forward distance, the reference line's offset, heading and arc length,
//! the footprints and lighting are computed once; per pixel the ground point is two
//! multiply-adds away. The low-frequency patch noise is evaluated exactly every few columns
//! and interpolated in between (sample spacing ≤ 0.05 noise cell), the 4 cm grain is looked
//! up in a 256 × 256-cell tile of the same hash, and the sky's cloud-noise lattice hashes are
//! computed once per row.
//!
//! A [`View`] maps the pixels of the buffer being rendered onto native-frame coordinates, so
//! the same scene can be rendered at full size (1920×1200) or, for `.steer` output, only the
//! region below the crop at a reduced resolution.
//!
//! ## Reference
//! M. Bojarski et al., "End to End Learning for Self-Driving Cars", arXiv:1604.07316, 2016
//! (front camera behind the windshield, the road view the network sees); R. Hartley and
//! A. Zisserman, *Multiple View Geometry*, 2nd ed., ch. 6 (pinhole camera).

use steerlab_data::FrameLanes;

use crate::conditions::Cond;
use crate::driver::{FrameState, VehicleSnap};
use crate::rng::{fast_floor, hash2, value_noise, value_noise_1d};
use crate::road::Road;
use crate::scenery::{Rgb, Scenery, Sign, Tree, TreeKind, Weather};

/// The pinhole camera, in native-frame pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Camera {
    /// Native frame width, px.
    pub width: f64,
    /// Native frame height, px.
    pub height: f64,
    /// Focal length, px.
    pub f: f64,
    /// Principal point column.
    pub cx: f64,
    /// Horizon row.
    pub yh: f64,
    /// Height above the ground, m.
    pub h: f64,
}

impl Camera {
    /// Projects a camera-frame point (forward, left, up relative to the ground under the
    /// camera) to native pixels; `None` when behind the camera.
    pub fn project(&self, fwd: f64, lat: f64, up: f64) -> Option<[f64; 2]> {
        if fwd < 0.3 {
            return None;
        }
        Some([
            self.cx - lat * self.f / fwd,
            self.yh + (self.h - up) * self.f / fwd,
        ])
    }
}

/// The pixels being rendered: buffer pixel `(i, j)` has its centre at native coordinates
/// `(x0 + sx (i + ½), y0 + sy (j + ½))`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct View {
    /// Sky and ground are shaded on every `row_step`-th row (and next to the horizon and on
    /// the last row); the rows between are interpolated linearly. Sprites are drawn on every
    /// row.
    pub row_step: usize,
    pub w: usize,
    pub h: usize,
    pub x0: f64,
    pub y0: f64,
    pub sx: f64,
    pub sy: f64,
}

/// Row step of full native frames (see [`View::row_step`]).
pub(crate) const FULL_FRAME_ROW_STEP: usize = 2;

impl View {
    /// The whole native frame at native resolution (sky and ground shaded on every
    /// [`FULL_FRAME_ROW_STEP`]-th row).
    pub fn full(cam: &Camera) -> View {
        View {
            row_step: FULL_FRAME_ROW_STEP,
            w: cam.width as usize,
            h: cam.height as usize,
            x0: 0.0,
            y0: 0.0,
            sx: 1.0,
            sy: 1.0,
        }
    }

    /// Native rows `[top, height)` rendered into `w × h` pixels.
    pub fn below(cam: &Camera, top: f64, w: usize, h: usize) -> View {
        View {
            row_step: 1,
            w,
            h,
            x0: 0.0,
            y0: top,
            sx: cam.width / w as f64,
            sy: (cam.height - top) / h as f64,
        }
    }

    /// Buffer columns whose centres lie in native `[xa, xb)`.
    fn cols(&self, xa: f64, xb: f64) -> std::ops::Range<usize> {
        let a = ((xa - self.x0) / self.sx - 0.5).ceil().max(0.0);
        let b = ((xb - self.x0) / self.sx - 0.5).ceil().min(self.w as f64);
        if b <= a { 0..0 } else { a as usize..b as usize }
    }

    /// Buffer rows whose centres lie in native `[ya, yb)`.
    fn rows(&self, ya: f64, yb: f64) -> std::ops::Range<usize> {
        let a = ((ya - self.y0) / self.sy - 0.5).ceil().max(0.0);
        let b = ((yb - self.y0) / self.sy - 0.5).ceil().min(self.h as f64);
        if b <= a { 0..0 } else { a as usize..b as usize }
    }

    fn x(&self, i: usize) -> f64 {
        self.x0 + self.sx * (i as f64 + 0.5)
    }

    fn y(&self, j: usize) -> f64 {
        self.y0 + self.sy * (j as f64 + 0.5)
    }
}

/// A scene: road, scenery, camera.
pub(crate) struct Scene<'a> {
    pub road: &'a Road,
    pub scenery: &'a Scenery,
    pub cam: Camera,
    /// Line colour of the median-side edge lines (yellow in right-hand traffic).
    pub median_line: Rgb,
    /// Harder conditions (all 0: the clean rendering).
    pub cond: Cond,
}

/// The reference line in the camera frame, sampled every metre ahead.
struct Track {
    fwd: Vec<f64>,
    lat: Vec<f64>,
    phi: Vec<f64>,
    s: Vec<f64>,
}

impl Track {
    fn new(road: &Road, st: &FrameState) -> Track {
        let [cx, cy, psi] = st.cam;
        let (c, sn) = (psi.cos(), psi.sin());
        let n = 900;
        let mut t = Track {
            fwd: Vec::with_capacity(n),
            lat: Vec::with_capacity(n),
            phi: Vec::with_capacity(n),
            s: Vec::with_capacity(n),
        };
        for k in 0..n {
            let s = st.s_cam - 3.0 + k as f64;
            let [x, y, th] = road.pose(s);
            let (dx, dy) = (x - cx, y - cy);
            let fwd = dx * c + dy * sn;
            if t.fwd.last().is_some_and(|&last| fwd <= last + 0.05) {
                break;
            }
            t.fwd.push(fwd);
            t.lat.push(-dx * sn + dy * c);
            t.phi.push(th - psi);
            t.s.push(s);
        }
        t
    }

    /// (lateral, heading, arc length) of the reference line at forward distance `z`.
    fn at(&self, z: f64) -> (f64, f64, f64) {
        let n = self.fwd.len();
        let i = self.fwd.partition_point(|&f| f < z);
        if i == 0 {
            return (self.lat[0], self.phi[0], self.s[0] - (self.fwd[0] - z));
        }
        if i >= n {
            let k = n - 1;
            let e = z - self.fwd[k];
            let p = self.phi[k];
            return (
                self.lat[k] + e * p.tan(),
                p,
                self.s[k] + e / p.cos().max(0.2),
            );
        }
        let f = (z - self.fwd[i - 1]) / (self.fwd[i] - self.fwd[i - 1]);
        let l = |v: &[f64]| v[i - 1] + f * (v[i] - v[i - 1]);
        (l(&self.lat), l(&self.phi), l(&self.s))
    }
}

#[inline]
fn lerp3(a: Rgb, b: Rgb, t: f32) -> Rgb {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

#[inline]
fn scale3(a: Rgb, k: f32) -> Rgb {
    [a[0] * k, a[1] * k, a[2] * k]
}

/// Fraction of `[s − fs/2, s + fs/2]` on a dash of the 3 m on / 9 m off pattern.
#[inline]
fn cov_dash(s: f64, fs: f64) -> f32 {
    #[inline]
    fn cum(x: f64) -> f64 {
        let p = fast_floor(x * (1.0 / 12.0)) as f64;
        p * 3.0 + (x - 12.0 * p).min(3.0)
    }
    let h = 0.5 * fs.max(1e-3);
    ((cum(s + h) - cum(s - h)) / (2.0 * h)) as f32
}

/// Haze colour of a fully overcast sky (blended with the clear-sky horizon by `overcast`).
const OVERCAST_HAZE: Rgb = [200.0, 202.0, 204.0];
/// Zenith colour of a fully overcast sky.
const OVERCAST_ZENITH: Rgb = [172.0, 176.0, 182.0];
/// Colour of a dense cloud.
const CLOUD_WHITE: Rgb = [238.0, 238.0, 240.0];
/// Ground rows nearer the horizon are shaded as if this far away, m.
const MAX_GROUND_DIST_M: f64 = 5000.0;
/// Distance of the distant tree line (its height in px is `treeline_m · f / this`), m.
const TREELINE_DIST_M: f64 = 900.0;
/// Trees from this far behind the camera up to [`SHADOW_TREES_AHEAD_M`] ahead cast shadows.
const SHADOW_TREES_BEHIND_M: f64 = 20.0;
/// See [`SHADOW_TREES_BEHIND_M`].
const SHADOW_TREES_AHEAD_M: f64 = 900.0;
/// Share of the direct sun a full shadow removes under a clear sky.
const MAX_SHADOW_DEPTH: f32 = 0.85;
/// A tree's shadow is displaced by this fraction of its height along the sun direction.
const TREE_SHADOW_REACH: f32 = 0.6;
/// A tree's shadow radius relative to its crown radius.
const TREE_SHADOW_SCALE: f64 = 1.1;
/// Rows within this many native px of the horizon are always shaded exactly.
const HORIZON_EXACT_PX: f64 = 2.5;
/// Salts of the value-noise fields of the ground (fixed: they define the look).
const SALT_PATCH: u32 = 3;
const SALT_MARKING_WEAR: u32 = 9;
const SALT_TREE_SHADOW: u32 = 13;
const SALT_CLOUDS: u32 = 5;
const SALT_TREELINE_COARSE: u32 = 77;
const SALT_TREELINE_FINE: u32 = 78;
/// Poles of the `shadows` condition stand this far beyond the outer shoulders, m.
const POLE_VERGE_M: f64 = 1.5;
/// A wet road mirrors the sky near the horizon (the haze colour) at this brightness.
const WET_SKY_REFLECTANCE: f32 = 0.8;

struct RowCtx {
    tone: f32,
    /// Exit ramp (gap, width) on this row.
    exit: Option<(f32, f32)>,
    /// Shadow of an overpass on this row (0–1).
    band_shadow: f32,
    /// Tree shadows touching this row: (d centre, half-width).
    tree_shadows: Vec<(f32, f32)>,
}

/// What is constant over a frame: the road in camera coordinates, the light and the layout.
struct FrameCtx<'a> {
    scene: &'a Scene<'a>,
    track: Track,
    weather: Weather,
    /// Colour everything fades to with distance.
    haze: Rgb,
    /// Share of the direct sun a full shadow removes.
    shadow_strength: f32,
    /// Trees that can cast a shadow on the visible road.
    trees_near: Vec<&'a Tree>,
    /// Layout constants of the ground shader (`tex_amp` is set per row).
    gp: GroundParams,
    /// Width between the two carriageways' median edge lines, m.
    mid: f32,
    /// +1 or −1: which way `d` points relative to the ego carriageway's `q`.
    side: f64,
    /// `d` of the two rows of poles on the outer verges (the `shadows` condition).
    poles_d: [f64; 2],
}

impl<'a> FrameCtx<'a> {
    fn new(scene: &'a Scene<'a>, st: &FrameState) -> FrameCtx<'a> {
        let weather = scene.scenery.weather_at(st.s_cam);
        let weather = if scene.cond == Cond::default() {
            weather
        } else {
            // From the ego carriageway's outer verge (d = side · q) towards the median.
            scene.cond.weather(weather, -scene.road.layout.side as f32)
        };
        let pal = &scene.scenery.palette;
        let lay = &scene.road.layout;
        let haze = lerp3(pal.sky_horizon, OVERCAST_HAZE, weather.overcast);
        let haze = scale3(haze, 0.75 + 0.3 * (weather.sun + weather.ambient).min(1.0));
        let lane_w = lay.lane_w as f32;
        FrameCtx {
            scene,
            track: Track::new(scene.road, st),
            weather,
            haze,
            shadow_strength: MAX_SHADOW_DEPTH * (1.0 - weather.overcast),
            trees_near: near_trees(
                scene.scenery,
                st.s_cam - SHADOW_TREES_BEHIND_M,
                st.s_cam + SHADOW_TREES_AHEAD_M,
            ),
            gp: GroundParams {
                w_cw: lay.carriageway_w() as f32,
                inner: lay.inner_sh as f32,
                outer: lay.outer_sh as f32,
                lane_w,
                inv_lane_w: 1.0 / lane_w,
                n_lanes: lay.lanes as f32,
                tex_amp: 0.0,
                median_line: scene.median_line,
                cond: scene.cond,
            },
            // Edge line to edge line.
            mid: (lay.median_w + 2.0 * lay.inner_sh) as f32,
            side: lay.side,
            poles_d: {
                let q = lay.carriageway_w() + lay.outer_sh + POLE_VERGE_M;
                [lay.d_of_q(q), lay.d_of_oncoming_q(q)]
            },
        }
    }
}

/// Renders one frame into an RGB buffer of `view.w × view.h` pixels: sky and ground row by
/// row (shaded rows first, then the interpolated ones), then the sprites far to near.
pub(crate) fn render(
    scene: &Scene,
    st: &FrameState,
    vehicles: &[VehicleSnap],
    view: &View,
) -> Vec<u8> {
    let mut buf = vec![0u8; view.w * view.h * 3];
    let frame = FrameCtx::new(scene, st);
    let cam = &scene.cam;
    let mut sky = SkyRows::new(&frame, st.cam[2]);
    let mut ground = GroundScratch {
        patch_row: vec![0.0; view.w],
        spans: Vec::new(),
    };
    let step = view.row_step.max(1);
    let shaded = |j: usize| {
        j % step == 0 || j + 1 == view.h || (view.y(j) - cam.yh).abs() < HORIZON_EXACT_PX
    };
    let rb = view.w * 3;
    // Shaded rows first, then the others: interpolated between the nearest shaded rows, with
    // the pixels near lane markings shaded exactly (so thin, shallow far lines stay whole).
    let order = (0..view.h)
        .filter(|&j| shaded(j))
        .chain((0..view.h).filter(|&j| !shaded(j)));
    for j in order {
        let exact = shaded(j);
        if !exact {
            interpolate_row(&mut buf, rb, j, &shaded);
        }
        let y = view.y(j);
        let row = &mut buf[j * rb..(j + 1) * rb];
        if y <= cam.yh + 0.5 {
            if exact {
                sky.shade_row(row, y, view);
            }
            continue;
        }
        shade_ground_row(&frame, view, row, y, exact, &mut ground);
    }
    draw_sprites(
        scene,
        st,
        vehicles,
        view,
        &mut buf,
        &frame.weather,
        frame.haze,
    );
    let cond = &scene.cond;
    if cond.glare > 0.0 || cond.dusk > 0.0 {
        // One salt per frame for the sensor noise.
        let frame_salt = (st.t * 1000.0).round() as u32;
        cond.post(
            &mut buf,
            view.w,
            view.h,
            &|i| view.x(i),
            &|j| view.y(j),
            (cam.width, cam.height, cam.f, cam.cx, cam.yh),
            frame_salt,
        );
    }
    buf
}

/// The sky rows' state: the per-column tables (built on the first sky row) and the cloud
/// lattice hashes of the current row.
struct SkyRows<'f, 'a> {
    frame: &'f FrameCtx<'a>,
    /// Camera heading, rad.
    psi: f64,
    /// Distant tree line height, native px.
    tl_px: f32,
    /// Colour of the distant tree line.
    tl_col: Rgb,
    /// Per-column azimuth-dependent values; empty until the first sky row.
    cols: Vec<SkyCol>,
    cloud_top: Vec<f32>,
    cloud_bot: Vec<f32>,
}

impl<'f, 'a> SkyRows<'f, 'a> {
    fn new(frame: &'f FrameCtx<'a>, psi: f64) -> SkyRows<'f, 'a> {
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
            cols: Vec::new(),
            cloud_top: Vec::new(),
            cloud_bot: Vec::new(),
        }
    }

    /// Per-column sky tables: azimuth, tree-line height, and the cloud noise's lattice column
    /// and smoothstepped fraction (the clouds are `value_noise(az · 6, above / f · 14)`, whose
    /// lattice hashes are computed once per row instead of four times per pixel).
    fn build_cols(&mut self, view: &View) {
        let cam = &self.frame.scene.cam;
        let (psi, tl_px) = (self.psi, self.tl_px);
        self.cols = (0..view.w)
            .map(|i| {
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
            })
            .collect();
    }

    /// Shades a row at native height `y` (at or above the horizon): sky gradient, clouds and
    /// the distant tree line.
    fn shade_row(&mut self, row: &mut [u8], y: f64, view: &View) {
        let cam = &self.frame.scene.cam;
        let pal = &self.frame.scene.scenery.palette;
        let weather = &self.frame.weather;
        let t = (((cam.yh - y) / cam.yh.max(1.0)) as f32).clamp(0.0, 1.0);
        let zen = lerp3(pal.sky_zenith, OVERCAST_ZENITH, weather.overcast);
        let sky = lerp3(self.frame.haze, zen, t.powf(0.55));
        if self.cols.is_empty() {
            self.build_cols(view);
        }
        let above = (cam.yh - y) as f32;
        let cy = (above as f64) / cam.f * 14.0;
        let cj = fast_floor(cy);
        let ty = (cy - cj as f64) as f32;
        let ty = ty * ty * (3.0 - 2.0 * ty);
        let c_lo = self.cols.iter().map(|c| c.cell).min().unwrap_or(0);
        let c_hi = self.cols.iter().map(|c| c.cell).max().unwrap_or(0);
        self.cloud_top.clear();
        self.cloud_bot.clear();
        for ci in c_lo..=c_hi + 1 {
            self.cloud_top.push(hash2(ci, cj, SALT_CLOUDS));
            self.cloud_bot.push(hash2(ci, cj + 1, SALT_CLOUDS));
        }
        let cloud_k = 0.3 + 0.7 * (1.0 - weather.overcast);
        let (cloud_top, cloud_bot) = (&self.cloud_top, &self.cloud_bot);
        for (sc, px) in self.cols.iter().zip(row.chunks_exact_mut(3)) {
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

/// Scratch buffers of the ground rows, reused from row to row.
struct GroundScratch {
    /// Patch noise of every column of the current row (exactly shaded rows only).
    patch_row: Vec<f32>,
    /// Column ranges of the current row to shade.
    spans: Vec<(usize, usize)>,
}

/// Where the pixels of one ground row land on the road: buffer column `i` sees the ground at
/// `rel = rel0 + drel · i` metres (left positive) from the reference line.
struct RowGeom {
    rel0: f64,
    drel: f64,
    cphi: f64,
    sphi: f64,
    s_row: f64,
    side: f64,
    mid: f32,
}

impl RowGeom {
    /// Ground coordinates of column `i`: (d, s, distance into the carriageway, oncoming).
    #[inline(always)]
    fn coords(&self, i: usize) -> (f64, f64, f32, bool) {
        let rel = self.rel0 + self.drel * i as f64;
        let d = rel * self.cphi;
        let s = self.s_row + rel * self.sphi;
        let q = (self.side * d) as f32;
        if q >= -0.5 * self.mid {
            (d, s, q, false)
        } else {
            (d, s, -self.mid - q, true)
        }
    }
}

/// The row's shadow casters: the overpass band and the trees whose shadow crosses it.
fn row_ctx(frame: &FrameCtx, s_row: f64) -> RowCtx {
    let sc = frame.scene.scenery;
    let weather = &frame.weather;
    RowCtx {
        tone: sc.tone_at(s_row),
        exit: sc.exit_at(s_row).map(|(g, w)| (g as f32, w as f32)),
        band_shadow: overpass_shadow(sc, s_row, weather),
        tree_shadows: frame
            .trees_near
            .iter()
            .filter_map(|t| {
                let h = t.height;
                let cs = t.s + (weather.shadow_dir[1] * h * TREE_SHADOW_REACH) as f64;
                let r = t.crown_r as f64 * TREE_SHADOW_SCALE;
                let ds = (s_row - cs).abs();
                if ds < r {
                    let hw = (r * r - ds * ds).sqrt() as f32;
                    Some((
                        t.d as f32 + weather.shadow_dir[0] * h * TREE_SHADOW_REACH,
                        hw,
                    ))
                } else {
                    None
                }
            })
            .collect(),
    }
}

/// The column ranges of an interpolated row that are shaded exactly: those whose ground point
/// is within a marking line's half-width, plus the footprint times the line's shift per row
/// (|X| / h_cam columns) and a margin, of every marking line, merged.
fn marking_spans(
    frame: &FrameCtx,
    geom: &RowGeom,
    exit: Option<(f32, f32)>,
    lat_c: f64,
    fe: f32,
    view: &View,
    spans: &mut Vec<(usize, usize)>,
) {
    let lay = &frame.scene.road.layout;
    let cam = &frame.scene.cam;
    let (w_cw, lane_w, mid) = (frame.gp.w_cw, frame.gp.lane_w, frame.mid);
    // Column of ground value q on the ego side: q = qa + qb · i.
    let (qa, qb) = (
        geom.side * geom.cphi * geom.rel0,
        geom.side * geom.cphi * geom.drel,
    );
    let mut lines: Vec<(f64, f64)> = vec![(0.0, 0.0), (w_cw as f64, 0.0)];
    for k in 1..lay.lanes {
        lines.push((k as f64 * lane_w as f64, 0.0));
    }
    let n_both = lines.len();
    if let Some((gap, w)) = exit {
        let a = (w_cw + gap) as f64;
        let w = w as f64;
        lines.extend([(a, 0.2), (a + w, 0.0), (a + w + 0.6, 0.0)]);
    }
    for (n, &(c, extra)) in lines.iter().enumerate() {
        let mut qs = vec![c];
        if n < n_both {
            qs.push(-(mid as f64) - c);
        }
        for q in qs {
            let ic = (q - qa) / qb;
            let x_lat = geom.rel0 + geom.drel * ic + lat_c;
            let m = 0.1 + extra + fe as f64 * (3.0 + x_lat.abs() / cam.h);
            let half = (m / qb.abs()).min(view.w as f64) + 1.0;
            let lo = (ic - half).floor().max(0.0);
            let hi = (ic + half).ceil().min(view.w as f64);
            if hi > lo {
                spans.push((lo as usize, hi as usize));
            }
        }
    }
    spans.sort_unstable();
    let mut merged: Vec<(usize, usize)> = Vec::with_capacity(spans.len());
    for &(lo, hi) in spans.iter() {
        match merged.last_mut() {
            Some(last) if lo <= last.1 => last.1 = last.1.max(hi),
            _ => merged.push((lo, hi)),
        }
    }
    spans.clear();
    spans.extend(merged);
}

/// Shadow (0–1) at a ground point from the row's overpass band and tree shadows, or `None`
/// where no tree shadow touches it (then only the band applies).
#[inline(always)]
fn tree_shadow(ctx: &RowCtx, d: f64, s: f64, fe: f32) -> Option<f32> {
    let mut shadow = ctx.band_shadow;
    let df = d as f32;
    let mut hit = false;
    for &(dc, hw) in &ctx.tree_shadows {
        let e = (df - dc).abs();
        if e < hw {
            let ragged = 0.6 + 0.4 * value_noise(s * 1.5, df as f64 * 1.5, SALT_TREE_SHADOW);
            shadow = shadow.max(((hw - e) / (0.3 + fe)).clamp(0.0, 1.0) * ragged);
            hit = true;
        }
    }
    hit.then_some(shadow)
}

/// Shades the ground row at native height `y` (below the horizon): every column of an exact
/// row, only the columns near markings of an interpolated one.
fn shade_ground_row(
    frame: &FrameCtx,
    view: &View,
    row: &mut [u8],
    y: f64,
    exact: bool,
    scratch: &mut GroundScratch,
) {
    let cam = &frame.scene.cam;
    let weather = &frame.weather;
    let pal = &frame.scene.scenery.palette;
    let z = (cam.h * cam.f / (y - cam.yh)).min(MAX_GROUND_DIST_M);
    let (lat_c, phi, s_row) = frame.track.at(z);
    let (cphi, sphi) = (phi.cos(), phi.sin());
    let fog = 1.0 - (-(z as f32) / weather.visibility).exp();
    // Footprints: across (d, per buffer pixel) and along (s, per buffer row).
    let dx_px = z / cam.f * view.sx;
    let fe = (dx_px * cphi.abs()) as f32;
    let fs = view.sy * z * z / (cam.f * cam.h) + dx_px * sphi.abs();
    let tex_amp = (1.0 - fe * 20.0).clamp(0.0, 1.0);
    let ctx = row_ctx(frame, s_row);
    let fp = Footprint::new(fe);
    let gp = GroundParams {
        tex_amp,
        ..frame.gp
    };
    // X at i: X = -(x0 + sx(i+½) - cx) z / f; rel = X - lat_c.
    let x_first = view.x(0);
    let geom = RowGeom {
        rel0: -(x_first - cam.cx) * z / cam.f - lat_c,
        drel: -view.sx * z / cam.f,
        cphi,
        sphi,
        s_row,
        side: frame.side,
        mid: frame.mid,
    };
    let fog_c = fog.clamp(0.0, 1.0);
    if exact {
        fill_patch_row(
            &mut scratch.patch_row,
            &|i| geom.coords(i),
            geom.drel,
            cphi,
            sphi,
        );
    }
    let spans = &mut scratch.spans;
    spans.clear();
    if exact {
        spans.push((0, view.w));
    } else {
        marking_spans(frame, &geom, ctx.exit, lat_c, fe, view, spans);
    }
    // Light and haze: out = col · light · tint · (1 − fog) + haze · fog.
    let tint = weather.tint;
    let haze_k = scale3(frame.haze, fog_c);
    let light_k = |light: f32| -> Rgb {
        [
            light * tint[0] * (1.0 - fog_c),
            light * tint[1] * (1.0 - fog_c),
            light * tint[2] * (1.0 - fog_c),
        ]
    };
    let (light_amb, light_sun) = (weather.ambient, weather.sun);
    let strength = frame.shadow_strength;
    let unshadowed = light_k(light_amb + light_sun * (1.0 - ctx.band_shadow * strength));
    for i in spans.iter().flat_map(|&(lo, hi)| lo..hi) {
        let px = &mut row[3 * i..3 * i + 3];
        let (d, s, c, oncoming_q) = geom.coords(i);
        let patch = if exact {
            scratch.patch_row[i]
        } else {
            value_noise(s * 0.1, (c * 0.3) as f64, SALT_PATCH) - 0.5
        };
        let col = shade_ground(c, oncoming_q, s, patch, fs, &fp, &ctx, &gp, pal);
        let mut tree = if ctx.tree_shadows.is_empty() {
            None
        } else {
            tree_shadow(&ctx, d, s, fe)
        };
        if gp.cond.shadows > 0.0 {
            let extra = gp
                .cond
                .shadow(s, d, frame.poles_d, weather.shadow_dir, fs as f32);
            if extra > 0.0 {
                tree = Some(tree.unwrap_or(ctx.band_shadow).max(extra));
            }
        }
        let lk = match tree {
            Some(shadow) => light_k(light_amb + light_sun * (1.0 - shadow * strength)),
            None => unshadowed,
        };
        let mut out = [
            col[0] * lk[0] + haze_k[0],
            col[1] * lk[1] + haze_k[1],
            col[2] * lk[2] + haze_k[2],
        ];
        if gp.cond.wet > 0.0 && c >= -gp.inner && c <= gp.w_cw + gp.outer {
            let r = gp.cond.wet_reflect(z, s, c);
            out = lerp3(out, scale3(frame.haze, WET_SKY_REFLECTANCE), r);
        }
        put_px(px, out);
    }
}

/// Fills row `j` (of `rb` bytes) of `buf` by linear interpolation between the nearest rows
/// above and below it for which `shaded` holds (the last row always does).
fn interpolate_row(buf: &mut [u8], rb: usize, j: usize, shaded: &impl Fn(usize) -> bool) {
    let prev = (0..j).rev().find(|&k| shaded(k)).unwrap_or(0);
    let next = (j + 1..buf.len() / rb).find(|&k| shaded(k)).unwrap_or(prev);
    let (n, t) = ((next - prev) as u32, (j - prev) as u32);
    let (head, tail) = buf.split_at_mut(j * rb);
    let a = &head[prev * rb..(prev + 1) * rb];
    let (dst, rest) = tail.split_at_mut(rb);
    let b: &[u8] = if next > j {
        &rest[(next - j - 1) * rb..(next - j) * rb]
    } else {
        a
    };
    let n = n.max(1);
    for ((o, &pa), &pb) in dst.iter_mut().zip(a).zip(b) {
        *o = ((pa as u32 * (n - t.min(n)) + pb as u32 * t.min(n) + n / 2) / n) as u8;
    }
}

/// `y.atan2(x)` to within 1e-5 rad (a polynomial; no libm call), for the crowns' outline.
#[inline]
fn fast_atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let mx = ax.max(ay);
    if mx == 0.0 {
        return 0.0;
    }
    let a = ax.min(ay) / mx;
    let q = a * a;
    // Abramowitz & Stegun 4.4.49 (|error| ≤ 1e-5 on [0, 1]).
    let mut r = a
        * (0.999_866_0
            + q * (-0.330_299_5 + q * (0.180_141_0 + q * (-0.085_133_0 + q * 0.020_835_1))));
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 { -r } else { r }
}

/// Stores a colour into a 3-byte pixel (`as u8` saturates to 0–255).
#[inline(always)]
fn put_px(px: &mut [u8], c: Rgb) {
    px[0] = c[0] as u8;
    px[1] = c[1] as u8;
    px[2] = c[2] as u8;
}

#[inline]
fn put(row: &mut [u8], i: usize, c: Rgb) {
    row[3 * i] = c[0].clamp(0.0, 255.0) as u8;
    row[3 * i + 1] = c[1].clamp(0.0, 255.0) as u8;
    row[3 * i + 2] = c[2].clamp(0.0, 255.0) as u8;
}

/// Cells per side of the fine-grain tile.
const GRAIN_N: usize = 256;

/// The fine asphalt / grass grain: `hash2(i, j, salt)` on a tile of 256 × 256 cells (10.24 m
/// at 4 cm cells) per carriageway, quantised to 1/256, looked up instead of hashed per pixel.
fn grain(i: i64, j: i64, oncoming: bool) -> f32 {
    static TILE: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    let tile = TILE.get_or_init(|| {
        let mut t = Vec::with_capacity(2 * GRAIN_N * GRAIN_N);
        for salt in 0..2u32 {
            for a in 0..GRAIN_N as i64 {
                for b in 0..GRAIN_N as i64 {
                    t.push((hash2(a, b, salt) * 256.0) as u8);
                }
            }
        }
        t
    });
    let m = GRAIN_N as i64 - 1;
    let k = ((oncoming as usize) * GRAIN_N + (i & m) as usize) * GRAIN_N + (j & m) as usize;
    tile[k] as f32 * (1.0 / 256.0) + (0.5 / 256.0)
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

/// Patch noise (`value_noise(s / 10, q / 3.33)`, smooth on a 10 m × 3.3 m lattice) of every
/// column of a ground row. Where a pixel covers a small part of a cell (all but the far
/// field), it is evaluated exactly every `k` columns and linearly interpolated in between
/// (`k` such that the sample spacing is ≤ 0.05 cell, an error far below one colour level);
/// segments crossing the fold between the carriageways are evaluated per pixel.
fn fill_patch_row(
    out: &mut [f32],
    coords: &impl Fn(usize) -> (f64, f64, f32, bool),
    drel: f64,
    cphi: f64,
    sphi: f64,
) {
    let noise = |i: usize| -> (f32, bool) {
        let (_, s, c, onc) = coords(i);
        (
            value_noise(s * 0.1, (c * 0.3) as f64, SALT_PATCH) - 0.5,
            onc,
        )
    };
    let rate = (0.1 * drel * sphi).abs().max((0.3 * drel * cphi).abs());
    let k = if rate > 0.0 {
        (0.05 / rate).floor().clamp(1.0, 32.0) as usize
    } else {
        32
    };
    let w = out.len();
    if k == 1 {
        for (i, o) in out.iter_mut().enumerate() {
            *o = noise(i).0;
        }
        return;
    }
    let mut a = 0;
    let (mut pa, mut oa) = noise(0);
    while a < w {
        let b = (a + k).min(w);
        let (pb, ob) = noise(b);
        if oa == ob {
            let inv = 1.0 / (b - a) as f32;
            for (n, o) in out[a..b].iter_mut().enumerate() {
                *o = pa + (pb - pa) * (n as f32 * inv);
            }
        } else {
            out[a] = pa;
            for (i, o) in out.iter_mut().enumerate().take(b).skip(a + 1) {
                *o = noise(i).0;
            }
        }
        a = b;
        pa = pb;
        oa = ob;
    }
}

/// A row's pixel footprint across the road, with the reciprocals the box filters need.
struct Footprint {
    /// Half the footprint, m (≥ 0.5 mm).
    h: f32,
    /// 1 / footprint.
    inv: f32,
}

impl Footprint {
    fn new(fe: f32) -> Footprint {
        let fp = fe.max(1e-3);
        Footprint {
            h: 0.5 * fp,
            inv: 1.0 / fp,
        }
    }

    /// Fraction of the pixel footprint `[x − fp/2, x + fp/2]` inside the band `[−hw, hw]`.
    #[inline(always)]
    fn band(&self, x: f32, hw: f32) -> f32 {
        let lo = (x - self.h).max(-hw);
        let hi = (x + self.h).min(hw);
        ((hi - lo) * self.inv).clamp(0.0, 1.0)
    }

    /// Smooth step of a boundary at `b` for a pixel at `x`: 0 below, 1 above.
    #[inline(always)]
    fn edge(&self, x: f32, b: f32) -> f32 {
        ((x - b) * self.inv + 0.5).clamp(0.0, 1.0)
    }
}

#[derive(Clone, Copy)]
struct GroundParams {
    w_cw: f32,
    inner: f32,
    outer: f32,
    lane_w: f32,
    inv_lane_w: f32,
    n_lanes: f32,
    tex_amp: f32,
    median_line: Rgb,
    cond: Cond,
}

/// Shades the ground at distance `q` into a carriageway from its median edge line, with
/// the row's patch noise `patch` at this pixel.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn shade_ground(
    q: f32,
    oncoming: bool,
    s: f64,
    patch: f32,
    fs: f64,
    fp: &Footprint,
    ctx: &RowCtx,
    p: &GroundParams,
    pal: &crate::scenery::Palette,
) -> Rgb {
    // Fine grain (4 cm cells, faded out where a pixel covers several cells).
    let tex = if p.tex_amp > 0.0 {
        (grain(
            fast_floor(s * 25.0),
            fast_floor((q * 25.0) as f64),
            oncoming,
        ) - 0.5)
            * 0.5
            * p.tex_amp
    } else {
        0.0
    };
    // Median (grass) side.
    if q < -p.inner {
        let g = lerp3(pal.grass, pal.grass_alt, (patch + 0.5).clamp(0.0, 1.0));
        let paved = scale3(pal.shoulder, ctx.tone);
        let t = fp.edge(q, -p.inner);
        return scale3(lerp3(g, paved, t), 1.0 + 0.25 * tex);
    }
    let outer_edge = p.w_cw + p.outer;
    // Exit ramp on the ego carriageway.
    let (ramp, ramp_line) = match (oncoming, ctx.exit) {
        (false, Some((gap, w))) if w > 0.05 => {
            let a = p.w_cw + gap;
            let b = a + w + 0.6;
            let inside = fp.edge(q, a - 0.1) * (1.0 - fp.edge(q, b));
            let line =
                fp.band(q - (a + w), 0.1) + if gap > 0.3 { fp.band(q - a, 0.1) } else { 0.0 };
            (inside, line.min(1.0))
        }
        _ => (0.0, 0.0),
    };
    if q > outer_edge && ramp <= 0.0 {
        // Verge: gravel strip then grass.
        let g = lerp3(
            pal.grass,
            pal.grass_alt,
            (patch * 1.5 + 0.5).clamp(0.0, 1.0),
        );
        let gv = lerp3(pal.gravel, g, fp.edge(q, outer_edge + 0.8));
        let paved = scale3(pal.shoulder, ctx.tone);
        let c = lerp3(paved, gv, fp.edge(q, outer_edge));
        return scale3(c, 1.0 + 0.3 * tex);
    }
    let base_asph = scale3(pal.asphalt, ctx.tone * (1.0 + 0.12 * patch));
    // Paved: lanes and shoulders.
    let mut c = if q < 0.0 || q > p.w_cw {
        lerp3(base_asph, pal.shoulder, 0.7)
    } else {
        // Darker tyre tracks in each lane.
        let lq = q - p.lane_w * ((q * p.inv_lane_w) as i32) as f32 - 0.5 * p.lane_w;
        let track = (1.0 - ((lq.abs() - 0.85).abs() * (1.0 / 0.35)).min(1.0)) * 0.06;
        scale3(base_asph, 1.0 - track)
    };
    c = scale3(c, 1.0 + 0.22 * tex);
    if ramp > 0.0 && q > outer_edge {
        let g = lerp3(pal.grass, pal.grass_alt, 0.5);
        c = lerp3(g, c, ramp);
    }
    if p.cond.surface() {
        c = p.cond.asphalt(c, s, q, 2.0 * fp.h, fs as f32, oncoming);
    }
    // Markings.
    let m_med = fp.band(q, 0.075);
    let m_out = fp.band(q - p.w_cw, 0.075);
    let k = ((q * p.inv_lane_w + 0.5) as i32 as f32).clamp(1.0, p.n_lanes - 1.0);
    let mut m_dash = fp.band(q - k * p.lane_w, 0.06);
    if m_dash > 0.0 {
        m_dash *= cov_dash(s, fs);
    }
    let white = m_out.max(m_dash).max(ramp_line);
    if m_med > 0.0 || white > 0.0 {
        let mut wear = 0.85 + 0.15 * value_noise(s * 0.7, (q * 2.0) as f64, SALT_MARKING_WEAR);
        if p.cond.faded > 0.0 || p.cond.wet > 0.0 {
            wear *= p.cond.paint(s, q, p.lane_w, oncoming);
        }
        c = lerp3(c, p.median_line, m_med * wear);
        c = lerp3(c, pal.white, white * wear);
    }
    c
}

fn overpass_shadow(sc: &Scenery, s: f64, w: &Weather) -> f32 {
    let i = sc.overpasses.partition_point(|&o| o < s - 60.0);
    let mut out: f32 = 0.0;
    for &o in &sc.overpasses[i..] {
        if o > s + 60.0 {
            break;
        }
        // Deck 12 m wide at 5.5–7.1 m; its shadow moves by the sun's along-road component.
        let c = o + (w.shadow_dir[1] * 6.3) as f64;
        let half = 6.0 + 0.5 * (w.shadow_dir[1].abs() * 1.6) as f64;
        let dist = (s - c).abs();
        out = out.max(((half - dist) / 0.8).clamp(0.0, 1.0) as f32);
    }
    // Under the deck itself it is always dark (ambient only).
    for &o in &sc.overpasses[i..] {
        if o > s + 60.0 {
            break;
        }
        if (s - o).abs() < 6.0 {
            out = out.max(0.9);
        }
    }
    out
}

fn near_trees(sc: &Scenery, s0: f64, s1: f64) -> Vec<&Tree> {
    let i = sc.trees.partition_point(|t| t.s < s0);
    sc.trees[i..].iter().take_while(|t| t.s < s1).collect()
}

enum Sprite<'a> {
    Tree(&'a Tree),
    Sign(&'a Sign),
    Overpass,
    Vehicle(&'a VehicleSnap),
}

/// Camera-frame (forward, lateral) of road point `(s, d)`.
fn to_cam(road: &Road, st: &FrameState, s: f64, d: f64) -> (f64, f64) {
    let [x, y] = road.point(s, d);
    let [cx, cy, psi] = st.cam;
    let (dx, dy) = (x - cx, y - cy);
    (
        dx * psi.cos() + dy * psi.sin(),
        -dx * psi.sin() + dy * psi.cos(),
    )
}

/// Sprites from this far behind the camera …
const SPRITES_BEHIND_M: f64 = 5.0;
/// … to this far ahead are drawn.
const SPRITES_AHEAD_M: f64 = 600.0;
/// Sprites nearer than this (forward, m) are not drawn.
const SPRITE_MIN_FWD_M: f64 = 1.0;
/// Vehicles less than this far ahead of the camera (along the road, m) are not drawn.
const VEHICLE_MIN_AHEAD_M: f64 = 3.0;

/// Every sprite in range as (forward, lateral, sprite), sorted far to near.
fn collect_sprites<'a>(
    scene: &'a Scene<'a>,
    st: &FrameState,
    vehicles: &'a [VehicleSnap],
) -> Vec<(f64, f64, Sprite<'a>)> {
    let sc = scene.scenery;
    let (s0, s1) = (st.s_cam - SPRITES_BEHIND_M, st.s_cam + SPRITES_AHEAD_M);
    let mut items: Vec<(f64, f64, Sprite)> = Vec::new();
    let mut add = |s: f64, d: f64, sp: Sprite<'a>| {
        let (fwd, lat) = to_cam(scene.road, st, s, d);
        if fwd > SPRITE_MIN_FWD_M {
            items.push((fwd, lat, sp));
        }
    };
    let i = sc.trees.partition_point(|t| t.s < s0);
    for t in sc.trees[i..].iter().take_while(|t| t.s < s1) {
        add(t.s, t.d, Sprite::Tree(t));
    }
    let i = sc.signs.partition_point(|t| t.s < s0);
    for g in sc.signs[i..].iter().take_while(|t| t.s < s1) {
        add(g.s, g.d, Sprite::Sign(g));
    }
    for &o in sc.overpasses.iter().filter(|&&o| o > s0 && o < s1) {
        add(o - OVERPASS_HALF_DEPTH_M, 0.0, Sprite::Overpass);
    }
    for v in vehicles {
        if v.s > st.s_cam + VEHICLE_MIN_AHEAD_M && v.s < s1 {
            add(v.s, v.d, Sprite::Vehicle(v));
        }
    }
    items.sort_by(|a, b| b.0.total_cmp(&a.0));
    items
}

/// The buffer sprites are drawn into.
struct Canvas<'b> {
    view: &'b View,
    buf: &'b mut [u8],
}

impl Canvas<'_> {
    /// Fills the native rectangle `[xa, xb) × [ya, yb)` with `c(u, v)` (`u`, `v` in 0–1
    /// across and down it) wherever it is `Some`.
    fn rect(&mut self, xa: f64, xb: f64, ya: f64, yb: f64, c: &dyn Fn(f64, f64) -> Option<Rgb>) {
        let view = self.view;
        for j in view.rows(ya, yb) {
            let v = (view.y(j) - ya) / (yb - ya);
            let row = &mut self.buf[j * view.w * 3..(j + 1) * view.w * 3];
            for i in view.cols(xa, xb) {
                let u = (view.x(i) - xa) / (xb - xa);
                if let Some(col) = c(u, v) {
                    put(row, i, col);
                }
            }
        }
    }
}

/// Where a sprite stands in the image and the light and haze it is seen through.
struct Placement {
    /// Native px per metre at its distance.
    ppm: f64,
    /// Column of its centre.
    xc: f64,
    /// Row of its foot (the ground).
    yg: f64,
    /// Haze share at its distance.
    fog: f32,
    /// Ambient plus sun.
    light: f32,
    tint: Rgb,
    haze: Rgb,
}

impl Placement {
    /// A colour lit, tinted and hazed.
    fn shade(&self, c: Rgb) -> Rgb {
        let l = scale3(c, self.light);
        lerp3(
            [
                l[0] * self.tint[0],
                l[1] * self.tint[1],
                l[2] * self.tint[2],
            ],
            self.haze,
            self.fog,
        )
    }

    /// Native column `m` metres left of the centre.
    fn x(&self, m: f64) -> f64 {
        self.xc - m * self.ppm
    }

    /// Native row `m` metres above the ground.
    fn y(&self, m: f64) -> f64 {
        self.yg - m * self.ppm
    }
}

fn draw_sprites<'a>(
    scene: &'a Scene<'a>,
    st: &FrameState,
    vehicles: &'a [VehicleSnap],
    view: &View,
    buf: &mut [u8],
    weather: &Weather,
    haze: Rgb,
) {
    let items = collect_sprites(scene, st, vehicles);
    let light = weather.ambient + weather.sun;
    let cam = &scene.cam;
    let mut canvas = Canvas { view, buf };
    for (fwd, lat, sp) in &items {
        let ppm = cam.f / fwd; // native px per metre
        let at = Placement {
            ppm,
            xc: cam.cx - lat * ppm,
            yg: cam.yh + cam.h * ppm,
            fog: 1.0 - (-(*fwd as f32) / weather.visibility).exp(),
            light,
            tint: weather.tint,
            haze,
        };
        match sp {
            Sprite::Tree(t) => draw_tree(&mut canvas, &at, t, &scene.scenery.palette),
            Sprite::Sign(g) => draw_sign(&mut canvas, &at, g),
            Sprite::Overpass => draw_overpass(&mut canvas, &at, scene),
            Sprite::Vehicle(v) => draw_vehicle(&mut canvas, &at, v),
        }
    }
}

/// Proportions of a tree kind, m, from its height `h` and crown radius `r`.
struct TreeShape {
    /// Half-width of the trunk.
    trunk_half_w: f64,
    /// Height of the trunk's top.
    trunk_top: f64,
    /// Height of the crown's lower edge.
    crown_lo: f64,
    /// Half-width of the crown's bounding box.
    crown_half_w: f64,
}

impl TreeKind {
    /// The shape table of each kind.
    fn shape(self, h: f64, r: f64) -> TreeShape {
        match self {
            TreeKind::Round => TreeShape {
                trunk_half_w: 0.3,
                trunk_top: h - 1.8 * r,
                crown_lo: h - 2.0 * r,
                crown_half_w: r,
            },
            TreeKind::Conifer => TreeShape {
                trunk_half_w: 0.3,
                trunk_top: 0.8,
                crown_lo: 0.8,
                crown_half_w: r * 1.1,
            },
            TreeKind::Eucalypt => TreeShape {
                trunk_half_w: 0.35,
                trunk_top: h - 1.6 * r,
                crown_lo: h - 2.0 * r,
                crown_half_w: r * 1.4,
            },
        }
    }

    /// Whether crown-box point (`u`, `v`), i.e. (`dx`, `dy`) in −1…1, is inside the crown;
    /// `rag` is the outline noise at this angle.
    fn crown_covers(self, u: f64, v: f64, dx: f64, dy: f64, rag: f64, salt: u32) -> bool {
        match self {
            // A triangle widening downwards, ragged.
            TreeKind::Conifer => dx.abs() < (v * 0.95 + 0.05) * (0.85 + 0.3 * rag),
            // A ragged disc with holes.
            TreeKind::Eucalypt => {
                dx * dx + dy * dy < (0.55 + 0.45 * rag).powi(2)
                    && value_noise(u * 7.0, v * 7.0, salt) > 0.3
            }
            // A nearly round disc.
            TreeKind::Round => dx * dx + dy * dy < (0.8 + 0.2 * rag).powi(2),
        }
    }
}

fn draw_tree(canvas: &mut Canvas, at: &Placement, t: &Tree, pal: &crate::scenery::Palette) {
    let h = t.height as f64;
    let shape = t.kind.shape(h, t.crown_r as f64);
    let tc = at.shade(pal.trunk);
    let tw = shape.trunk_half_w;
    canvas.rect(
        at.x(tw),
        at.x(-tw),
        at.y(shape.trunk_top),
        at.yg,
        &|_, _| Some(tc),
    );
    let rw = shape.crown_half_w;
    let (base, salt, kind) = (t.colour, t.salt, t.kind);
    let (lit, tint, haze, fog) = (at.light, at.tint, at.haze, at.fog);
    canvas.rect(
        at.x(rw),
        at.x(-rw),
        at.y(h),
        at.y(shape.crown_lo),
        &|u, v| {
            let (dx, dy) = (2.0 * u - 1.0, 2.0 * v - 1.0);
            let ang = fast_atan2(dy, dx);
            let rag = value_noise_1d(ang * 2.5 + 10.0, salt) as f64;
            if !kind.crown_covers(u, v, dx, dy, rag, salt) {
                return None;
            }
            // Leaf texture, lighter at the top.
            let n = value_noise(u * 9.0, v * 9.0, salt ^ 1);
            let k = (0.75 + 0.45 * n) * (1.1 - 0.35 * v as f32);
            let c = scale3(base, k * lit);
            Some(lerp3(
                [c[0] * tint[0], c[1] * tint[1], c[2] * tint[2]],
                haze,
                fog,
            ))
        },
    );
}

/// Colour of sign posts.
const SIGN_POST: Rgb = [90.0, 92.0, 95.0];
/// Sign posts stand at ± this fraction of the board width from its centre.
const SIGN_POST_OFFSET: f64 = 0.3;
/// Half-width of a sign post, m.
const SIGN_POST_HALF_W_M: f64 = 0.05;

fn draw_sign(canvas: &mut Canvas, at: &Placement, g: &Sign) {
    let [bw, bh] = g.size.map(|v| v as f64);
    let post = at.shade(SIGN_POST);
    let top = g.bottom as f64 + bh;
    for px in [-SIGN_POST_OFFSET * bw, SIGN_POST_OFFSET * bw] {
        let x = at.xc + px * at.ppm;
        canvas.rect(
            x - SIGN_POST_HALF_W_M * at.ppm,
            x + SIGN_POST_HALF_W_M * at.ppm,
            at.y(top),
            at.yg,
            &|_, _| Some(post),
        );
    }
    let cols: Vec<Rgb> = g.tex.iter().map(|&c| at.shade(c)).collect();
    canvas.rect(
        at.x(0.5 * bw),
        at.x(-0.5 * bw),
        at.y(top),
        at.y(g.bottom as f64),
        &|u, v| {
            let tx = ((u * g.tex_w as f64) as usize).min(g.tex_w - 1);
            let ty = ((v * g.tex_h as f64) as usize).min(g.tex_h - 1);
            Some(cols[ty * g.tex_w + tx])
        },
    );
}

/// An overpass deck is drawn at its centre minus this (its near face), m; 12 m deep.
const OVERPASS_HALF_DEPTH_M: f64 = 6.0;
/// Heights of the deck's underside and top, m.
const OVERPASS_DECK_M: (f64, f64) = (5.5, 7.1);
/// The deck reaches this far beyond each carriageway's outer shoulder, m.
const OVERPASS_OVERHANG_M: f64 = 6.0;
/// Half-width of a pillar, m.
const OVERPASS_PILLAR_HALF_W_M: f64 = 0.4;

fn draw_overpass(canvas: &mut Canvas, at: &Placement, scene: &Scene) {
    let lay = &scene.road.layout;
    let far = lay.carriageway_w() + lay.outer_sh + OVERPASS_OVERHANG_M;
    let d_a = lay.d_of_q(far);
    let d_b = lay.d_of_oncoming_q(far);
    let (pa, pb) = (at.x(d_a), at.x(d_b));
    let (xa, xb) = (pa.min(pb), pa.max(pb));
    let deck = at.shade(scene.scenery.palette.concrete);
    // The lowest 15 % of the deck's face is its shaded underside.
    let under = scale3(deck, 0.55);
    let (deck_lo, deck_hi) = OVERPASS_DECK_M;
    canvas.rect(xa, xb, at.y(deck_hi), at.y(deck_lo), &|_, v| {
        Some(if v > 0.85 { under } else { deck })
    });
    let pillar = scale3(deck, 0.8);
    let d_mid = lay.d_of_q(-lay.inner_sh - lay.median_w * 0.5);
    let pw = OVERPASS_PILLAR_HALF_W_M;
    for d in [d_a, d_b, d_mid] {
        let x = at.x(d);
        canvas.rect(
            x - pw * at.ppm,
            x + pw * at.ppm,
            at.y(deck_lo),
            at.yg,
            &|_, _| Some(pillar),
        );
    }
}

/// Body colours of vehicles, picked by bits 3–5 of their look.
const VEHICLE_BODY_COLOURS: [Rgb; 8] = [
    [225.0, 225.0, 225.0],
    [160.0, 162.0, 166.0],
    [30.0, 30.0, 34.0],
    [150.0, 25.0, 25.0],
    [30.0, 50.0, 120.0],
    [80.0, 82.0, 86.0],
    [40.0, 70.0, 50.0],
    [190.0, 178.0, 150.0],
];
/// Every 7th look is a truck.
const TRUCK_EVERY: u32 = 7;
/// Truck width and height, m.
const TRUCK_SIZE_M: (f64, f64) = (2.5, 3.8);
/// Car width, m; its height is 1.45 m plus 0–3 × 0.12 m (bits 8–9 of its look).
const CAR_WIDTH_M: f64 = 1.8;
const GLASS: Rgb = [35.0, 40.0, 50.0];
const HEADLAMP: Rgb = [250.0, 245.0, 220.0];
const TAIL_LAMP: Rgb = [210.0, 20.0, 20.0];
const TYRES: Rgb = [18.0, 18.0, 20.0];

fn draw_vehicle(canvas: &mut Canvas, at: &Placement, v: &VehicleSnap) {
    let look = v.look;
    let truck = look % TRUCK_EVERY == 0;
    let (vw, vh) = if truck {
        TRUCK_SIZE_M
    } else {
        (CAR_WIDTH_M, 1.45 + (look >> 8 & 3) as f64 * 0.12)
    };
    let body = at.shade(VEHICLE_BODY_COLOURS[(look >> 3) as usize % 8]);
    let glass = at.shade(GLASS);
    // Lamps glow through the haze more than the body does.
    let lamp = if v.oncoming {
        lerp3(HEADLAMP, at.haze, at.fog * 0.5)
    } else {
        lerp3(TAIL_LAMP, at.haze, at.fog * 0.6)
    };
    let dark = at.shade(TYRES);
    let oncoming = v.oncoming;
    let xa = at.x(0.5 * vw);
    let xb = at.x(-0.5 * vw);
    canvas.rect(xa, xb, at.y(vh), at.yg, &|u, vv| {
        let hgt = (1.0 - vv) * vh; // m above ground
        let inset = (u - 0.5).abs() * vw; // m from centre
        if hgt < 0.3 {
            return Some(dark);
        }
        if truck {
            if hgt < 1.1 && hgt > 0.85 && inset > 0.85 {
                return Some(lamp);
            }
            if hgt < 0.7 {
                return Some(dark);
            }
            // Ribbed box body.
            return Some(scale3(body, 0.95 + 0.05 * ((u * 20.0) as i32 % 2) as f32));
        }
        if hgt > vh - 0.5 && inset < 0.5 * vw - 0.15 {
            return Some(glass);
        }
        if hgt > 0.7 && hgt < 0.92 && inset > 0.5 * vw - 0.35 {
            return Some(lamp);
        }
        if hgt < 0.48 {
            return Some(if oncoming { dark } else { scale3(body, 0.7) });
        }
        Some(body)
    });
}

/// Ground-truth lanes of one frame in native pixels: the ego lane's lines from the bottom of
/// the image up to `max_dist_m` ahead, and the ego carriageway as a polygon of ≤ 8 vertices.
pub(crate) fn frame_lanes(scene: &Scene, st: &FrameState, max_dist_m: f64) -> FrameLanes {
    let lay = &scene.road.layout;
    let (dl, dr) = lay.ego_lines_d();
    let dists: Vec<f64> = {
        let mut v = Vec::new();
        let mut d = 0.5;
        while d < max_dist_m {
            v.push(d);
            d *= 1.12;
        }
        v.push(max_dist_m);
        v
    };
    let cam = &scene.cam;
    let line = |dd: f64| -> Vec<[f64; 2]> {
        dists
            .iter()
            .filter_map(|&k| {
                let (fwd, lat) = to_cam(scene.road, st, st.s_cam + k, dd);
                cam.project(fwd, lat, 0.0)
            })
            .collect()
    };
    let (w, h) = (cam.width, cam.height);
    let left = clip_polyline(&line(dl), w, h);
    let right = clip_polyline(&line(dr), w, h);
    let a = lay.d_of_q(0.0);
    let b = lay.d_of_q(lay.carriageway_w());
    let mut poly = line(a.max(b));
    let mut rr = line(a.min(b));
    rr.reverse();
    poly.extend(rr);
    let poly = clip_polygon(&poly, w, h);
    let roi = simplify_polygon(poly, steerlab_data::lanes::ROI_POINTS);
    let cv = |v: Vec<[f64; 2]>| v.into_iter().map(|[x, y]| [x as f32, y as f32]).collect();
    FrameLanes {
        left: cv(left),
        right: cv(right),
        roi: cv(roi),
    }
}

fn inside(p: [f64; 2], w: f64, h: f64) -> bool {
    p[0] >= 0.0 && p[0] <= w && p[1] >= 0.0 && p[1] <= h
}

/// Where segment `a → b` (a outside, b inside or vice versa) crosses the image border.
fn border_crossing(a: [f64; 2], b: [f64; 2], w: f64, h: f64) -> [f64; 2] {
    // Bisection is robust for every border and cheap for a handful of points.
    let (mut lo, mut hi) = (0.0, 1.0);
    let ain = inside(a, w, h);
    for _ in 0..40 {
        let m = 0.5 * (lo + hi);
        let p = [a[0] + m * (b[0] - a[0]), a[1] + m * (b[1] - a[1])];
        if inside(p, w, h) == ain {
            lo = m;
        } else {
            hi = m;
        }
    }
    let t = if ain { lo } else { hi };
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
}

/// The first inside run of a polyline, with its entry and exit points on the border.
fn clip_polyline(pts: &[[f64; 2]], w: f64, h: f64) -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    for (k, &p) in pts.iter().enumerate() {
        if inside(p, w, h) {
            if out.is_empty() && k > 0 {
                out.push(border_crossing(pts[k - 1], p, w, h));
            }
            out.push(p);
        } else if !out.is_empty() {
            out.push(border_crossing(pts[k - 1], p, w, h));
            break;
        }
    }
    out
}

/// Sutherland–Hodgman clipping of a polygon to the image rectangle.
fn clip_polygon(poly: &[[f64; 2]], w: f64, h: f64) -> Vec<[f64; 2]> {
    let mut pts = poly.to_vec();
    type Edge = (fn([f64; 2], f64) -> f64, f64);
    // Signed "inside" measures for the four borders: ≥ 0 inside.
    let edges: [Edge; 4] = [
        (|p, _| p[0], 0.0),
        (|p, w| w - p[0], w),
        (|p, _| p[1], 0.0),
        (|p, h| h - p[1], h),
    ];
    for (f, lim) in edges {
        if pts.is_empty() {
            break;
        }
        let mut out = Vec::with_capacity(pts.len() + 4);
        for k in 0..pts.len() {
            let a = pts[k];
            let b = pts[(k + 1) % pts.len()];
            let (fa, fb) = (f(a, lim), f(b, lim));
            if fa >= 0.0 {
                out.push(a);
            }
            if (fa >= 0.0) != (fb >= 0.0) {
                let t = fa / (fa - fb);
                out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
            }
        }
        pts = out;
    }
    pts
}

/// Visvalingam–Whyatt simplification to at most `cap` vertices.
fn simplify_polygon(mut pts: Vec<[f64; 2]>, cap: usize) -> Vec<[f64; 2]> {
    pts.dedup_by(|a, b| (a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6);
    while pts.len() > cap {
        let n = pts.len();
        let mut best = (f64::INFINITY, 0);
        for k in 0..n {
            let a = pts[(k + n - 1) % n];
            let b = pts[k];
            let c = pts[(k + 1) % n];
            let area = ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])).abs();
            if area < best.0 {
                best = (area, k);
            }
        }
        pts.remove(best.1);
    }
    pts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_atan2_is_close() {
        for k in 0..2000 {
            let (y, x) = ((k as f64 * 0.37).sin() * 1.3, (k as f64 * 0.91).cos() * 0.8);
            assert!((fast_atan2(y, x) - y.atan2(x)).abs() < 2e-5, "{y} {x}");
        }
    }

    #[test]
    fn dash_coverage_averages_to_a_quarter() {
        assert!((cov_dash(1.0, 0.01) - 1.0).abs() < 1e-6);
        assert!(cov_dash(6.0, 0.01).abs() < 1e-6);
        assert!((cov_dash(100.0, 120.0) - 0.25).abs() < 1e-3);
    }

    #[test]
    fn band_coverage_is_partial_at_edges() {
        assert_eq!(Footprint::new(0.01).band(0.0, 0.1), 1.0);
        assert_eq!(Footprint::new(0.01).band(1.0, 0.1), 0.0);
        let c = Footprint::new(0.02).band(0.1, 0.1);
        assert!((c - 0.5).abs() < 1e-5, "{c}");
    }

    #[test]
    fn polygon_clip_and_simplify() {
        let poly = vec![
            [-100.0, 1300.0],
            [900.0, 400.0],
            [1000.0, 400.0],
            [2100.0, 1300.0],
        ];
        let c = clip_polygon(&poly, 1920.0, 1200.0);
        assert!(c.iter().all(|p| inside(*p, 1920.0 + 1e-9, 1200.0 + 1e-9)));
        assert!(c.len() >= 4);
        let s = simplify_polygon(c, 4);
        assert_eq!(s.len(), 4);
    }

    #[test]
    fn polyline_clip_starts_on_border() {
        let pts = vec![
            [0.0, 1500.0],
            [100.0, 1100.0],
            [200.0, 900.0],
            [300.0, 700.0],
        ];
        let c = clip_polyline(&pts, 1920.0, 1200.0);
        assert!((c[0][1] - 1200.0).abs() < 1e-3);
        assert_eq!(c.len(), 4);
    }
}
