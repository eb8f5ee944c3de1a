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
//! computed once per row. Per row, the columns a marking can cover (each line's half-width
//! plus half a footprint, widened for rounding) and the hull of the columns its tree shadows
//! can touch are found once; elsewhere the pixel skips those terms, which are exactly zero
//! there, so the pixels are those of shading every term everywhere (golden-tested).
//!
//! # No allocation per frame
//! [`render_into`] draws into a [`Scratch`] that keeps every buffer of a render (the frame,
//! the reference line, the rows' patch noise, tree shadows and spans, the sprite list) from
//! frame to frame; the `.steer` path and closed-loop frames use one per thread.
//!
//! A [`View`] maps the pixels of the buffer being rendered onto native-frame coordinates, so
//! the same scene can be rendered at full size (1920×1200) or, for `.steer` output, only the
//! region below the crop at a reduced resolution.
//!
//! ## Reference
//! M. Bojarski et al., "End to End Learning for Self-Driving Cars", arXiv:1604.07316, 2016
//! (front camera behind the windshield, the road view the network sees); R. Hartley and
//! A. Zisserman, *Multiple View Geometry*, 2nd ed., ch. 6 (pinhole camera).

mod ground;
mod lane_truth;
mod sky;
mod sprites;

use crate::conditions::Cond;
use crate::driver::{FrameState, VehicleSnap};
use crate::road::Road;
use crate::scenery::{Rgb, Scenery, Tree, Weather};

use ground::{GroundParams, GroundScratch, near_trees, shade_ground_row};
pub(crate) use lane_truth::frame_lanes;
use sky::{SkyRows, SkyScratch};
use sprites::{SpriteScratch, draw_sprites};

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
#[derive(Default)]
struct Track {
    fwd: Vec<f64>,
    lat: Vec<f64>,
    phi: Vec<f64>,
    s: Vec<f64>,
}

impl Track {
    /// The reference line seen from `st`, into `t`'s buffers (cleared first).
    fn fill(mut t: Track, road: &Road, st: &FrameState) -> Track {
        let [cx, cy, psi] = st.cam;
        let (c, sn) = (psi.cos(), psi.sin());
        let n = 900;
        for v in [&mut t.fwd, &mut t.lat, &mut t.phi, &mut t.s] {
            v.clear();
            v.reserve(n);
        }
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

/// Haze colour of a fully overcast sky (blended with the clear-sky horizon by `overcast`).
const OVERCAST_HAZE: Rgb = [200.0, 202.0, 204.0];
/// Trees from this far behind the camera up to [`SHADOW_TREES_AHEAD_M`] ahead cast shadows.
const SHADOW_TREES_BEHIND_M: f64 = 20.0;
/// See [`SHADOW_TREES_BEHIND_M`].
const SHADOW_TREES_AHEAD_M: f64 = 900.0;
/// Share of the direct sun a full shadow removes under a clear sky.
const MAX_SHADOW_DEPTH: f32 = 0.85;
/// Rows within this many native px of the horizon are always shaded exactly.
const HORIZON_EXACT_PX: f64 = 2.5;
/// Poles of the `shadows` condition stand this far beyond the outer shoulders, m.
const POLE_VERGE_M: f64 = 1.5;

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
    trees_near: &'a [Tree],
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
    /// The frame's context; `track` lends its buffers to the frame's [`Track`].
    fn new(scene: &'a Scene<'a>, st: &FrameState, track: Track) -> FrameCtx<'a> {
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
            track: Track::fill(track, scene.road, st),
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
                surface: scene.cond.surface(),
                tile: ground::grain_tile(),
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

/// The buffers of a render, kept from frame to frame so that a frame allocates nothing once
/// they have grown to its size ([`render_into`]).
#[derive(Default)]
pub(crate) struct Scratch {
    /// The rendered RGB frame, `view.w × view.h × 3`.
    pub buf: Vec<u8>,
    track: Track,
    sky: SkyScratch,
    ground: GroundScratch,
    sprites: SpriteScratch,
}

/// Renders one frame into an RGB buffer of `view.w × view.h` pixels (see [`render_into`]).
pub(crate) fn render(
    scene: &Scene,
    st: &FrameState,
    vehicles: &[VehicleSnap],
    view: &View,
) -> Vec<u8> {
    let mut scratch = Scratch::default();
    render_into(scene, st, vehicles, view, &mut scratch);
    scratch.buf
}

/// Renders one frame into `scratch.buf` (`view.w × view.h` RGB pixels): sky and ground row by
/// row (shaded rows first, then the interpolated ones), then the sprites far to near.
pub(crate) fn render_into(
    scene: &Scene,
    st: &FrameState,
    vehicles: &[VehicleSnap],
    view: &View,
    scratch: &mut Scratch,
) {
    let Scratch {
        buf,
        track,
        sky,
        ground,
        sprites,
    } = scratch;
    buf.clear();
    buf.resize(view.w * view.h * 3, 0);
    let frame = FrameCtx::new(scene, st, std::mem::take(track));
    // A row has at most one shadow per tree near the road.
    ground.reserve_tree_shadows(frame.trees_near.len());
    let cam = &scene.cam;
    let mut sky = SkyRows::new(&frame, st.cam[2], sky);
    ground.patch_row.clear();
    ground.patch_row.resize(view.w, 0.0);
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
            interpolate_row(buf, rb, j, &shaded);
        }
        let y = view.y(j);
        let row = &mut buf[j * rb..(j + 1) * rb];
        if y <= cam.yh + 0.5 {
            if exact {
                sky.shade_row(row, y, view);
            }
            continue;
        }
        shade_ground_row(&frame, view, row, y, exact, ground);
    }
    draw_sprites(
        scene,
        st,
        vehicles,
        view,
        buf,
        (&frame.weather, frame.haze),
        sprites,
    );
    let cond = &scene.cond;
    if cond.glare > 0.0 || cond.dusk > 0.0 {
        // One salt per frame for the sensor noise.
        let frame_salt = (st.t * 1000.0).round() as u32;
        cond.post(
            buf,
            view.w,
            view.h,
            &|i| view.x(i),
            &|j| view.y(j),
            (cam.width, cam.height, cam.f, cam.cx, cam.yh),
            frame_salt,
        );
    }
    *track = frame.track;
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
