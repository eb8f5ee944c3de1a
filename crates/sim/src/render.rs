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
//! A [`View`] maps the pixels of the buffer being rendered onto native-frame coordinates, so
//! the same scene can be rendered at full size (1920×1200) or, for `.steer` output, only the
//! region below the crop at a reduced resolution.
//!
//! ## Reference
//! M. Bojarski et al., "End to End Learning for Self-Driving Cars", arXiv:1604.07316, 2016
//! (front camera behind the windshield, the road view the network sees); R. Hartley and
//! A. Zisserman, *Multiple View Geometry*, 2nd ed., ch. 6 (pinhole camera).

use steerlab_data::FrameLanes;

use crate::driver::{FrameState, VehicleSnap};
use crate::rng::{fast_floor, hash2, value_noise};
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
    pub w: usize,
    pub h: usize,
    pub x0: f64,
    pub y0: f64,
    pub sx: f64,
    pub sy: f64,
}

impl View {
    /// The whole native frame at native resolution.
    pub fn full(cam: &Camera) -> View {
        View {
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

/// Fraction of a pixel footprint `[x − fp/2, x + fp/2]` inside the band `[−hw, hw]`.
#[inline]
fn cov_band(x: f32, hw: f32, fp: f32) -> f32 {
    let h = 0.5 * fp.max(1e-3);
    let lo = (x - h).max(-hw);
    let hi = (x + h).min(hw);
    ((hi - lo) / (2.0 * h)).clamp(0.0, 1.0)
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

/// Smooth step of a boundary at `b` for a pixel at `x` with footprint `fp`: 0 below, 1 above.
#[inline]
fn edge(x: f32, b: f32, fp: f32) -> f32 {
    ((x - b) / fp.max(1e-3) + 0.5).clamp(0.0, 1.0)
}

struct RowCtx {
    tone: f32,
    /// Exit ramp (gap, width) on this row.
    exit: Option<(f32, f32)>,
    /// Shadow of an overpass on this row (0–1).
    band_shadow: f32,
    /// Tree shadows touching this row: (d centre, half-width).
    tree_shadows: Vec<(f32, f32)>,
}

/// Renders one frame into an RGB buffer of `view.w × view.h` pixels.
pub(crate) fn render(
    scene: &Scene,
    st: &FrameState,
    vehicles: &[VehicleSnap],
    view: &View,
) -> Vec<u8> {
    let mut buf = vec![0u8; view.w * view.h * 3];
    let track = Track::new(scene.road, st);
    let weather = scene.scenery.weather_at(st.s_cam);
    let pal = &scene.scenery.palette;
    let cam = &scene.cam;
    let lay = &scene.road.layout;
    let haze = lerp3(pal.sky_horizon, [200.0, 202.0, 204.0], weather.overcast);
    let haze = scale3(haze, 0.75 + 0.3 * (weather.sun + weather.ambient).min(1.0));
    let light_sun = weather.sun;
    let light_amb = weather.ambient;
    let tint = weather.tint;
    let w_cw = lay.carriageway_w() as f32;
    let inner = lay.inner_sh as f32;
    let outer = lay.outer_sh as f32;
    let lane_w = lay.lane_w as f32;
    let n_lanes = lay.lanes as f32;
    let mid = (lay.median_w + 2.0 * lay.inner_sh) as f32; // edge line to edge line
    let side = lay.side;
    let shadow_strength = 0.85 * (1.0 - weather.overcast);
    // Scenery shadows near the camera's stretch of road.
    let trees_near = near_trees(scene.scenery, st.s_cam - 20.0, st.s_cam + 900.0);
    // Distant tree line height in px.
    let tl_px = (scene.scenery.treeline_m as f64 * cam.f / 900.0) as f32;
    let tl_col = lerp3(scale3(pal.crown[1], light_amb + 0.5 * light_sun), haze, 0.6);
    let psi = st.cam[2];
    let mut sky_cols: Vec<(f64, f32)> = Vec::new();

    for j in 0..view.h {
        let y = view.y(j);
        let row = &mut buf[j * view.w * 3..(j + 1) * view.w * 3];
        if y <= cam.yh + 0.5 {
            // Sky and the distant tree line.
            let t = (((cam.yh - y) / cam.yh.max(1.0)) as f32).clamp(0.0, 1.0);
            let zen = lerp3(pal.sky_zenith, [172.0, 176.0, 182.0], weather.overcast);
            let sky = lerp3(haze, zen, t.powf(0.55));
            if sky_cols.is_empty() {
                sky_cols = (0..view.w)
                    .map(|i| {
                        let az = ((view.x(i) - cam.cx) / cam.f).atan() + psi;
                        let tl = tl_px
                            * (0.4
                                + 0.8 * value_noise(az * 40.0, 0.0, 77)
                                + 0.35 * value_noise(az * 400.0, 0.0, 78));
                        (az, tl)
                    })
                    .collect();
            }
            let above = (cam.yh - y) as f32;
            for (i, &(az, tl)) in sky_cols.iter().enumerate() {
                let c = if above < tl {
                    tl_col
                } else {
                    let cl = value_noise(az * 6.0, (above as f64) / cam.f * 14.0, 5);
                    let cloud = ((cl - 0.55) * 3.0).clamp(0.0, 1.0)
                        * (0.3 + 0.7 * (1.0 - weather.overcast));
                    lerp3(sky, [238.0, 238.0, 240.0], cloud * 0.8)
                };
                put(row, i, c);
            }
            continue;
        }
        let z = (cam.h * cam.f / (y - cam.yh)).min(5000.0);
        let (lat_c, phi, s_row) = track.at(z);
        let (cphi, sphi) = (phi.cos(), phi.sin());
        let fog = 1.0 - (-(z as f32) / weather.visibility).exp();
        // Footprints: across (d, per buffer pixel) and along (s, per buffer row).
        let dx_px = z / cam.f * view.sx;
        let fe = (dx_px * cphi.abs()) as f32;
        let fs = view.sy * z * z / (cam.f * cam.h) + dx_px * sphi.abs();
        let tex_amp = (1.0 - fe * 20.0).clamp(0.0, 1.0);
        let ctx = RowCtx {
            tone: scene.scenery.tone_at(s_row),
            exit: scene
                .scenery
                .exit_at(s_row)
                .map(|(g, w)| (g as f32, w as f32)),
            band_shadow: overpass_shadow(scene.scenery, s_row, &weather),
            tree_shadows: trees_near
                .iter()
                .filter_map(|t| {
                    let h = t.height;
                    let cs = t.s + (weather.shadow_dir[1] * h * 0.6) as f64;
                    let r = t.crown_r as f64 * 1.1;
                    let ds = (s_row - cs).abs();
                    if ds < r {
                        let hw = (r * r - ds * ds).sqrt() as f32;
                        Some((t.d as f32 + weather.shadow_dir[0] * h * 0.6, hw))
                    } else {
                        None
                    }
                })
                .collect(),
        };
        // X at i: X = -(x0 + sx(i+½) - cx) z / f; rel = X - lat_c.
        let x_first = view.x(0);
        let rel0 = -(x_first - cam.cx) * z / cam.f - lat_c;
        let drel = -view.sx * z / cam.f;
        let fog_c = fog.clamp(0.0, 1.0);
        for i in 0..view.w {
            let rel = rel0 + drel * i as f64;
            let d = rel * cphi;
            let s = s_row + rel * sphi;
            let q = (side * d) as f32;
            let (c, oncoming_q) = if q >= -0.5 * mid {
                (q, false)
            } else {
                (-mid - q, true)
            };
            let mut col = shade_ground(
                c,
                oncoming_q,
                s,
                fe,
                fs,
                &ctx,
                GroundParams {
                    w_cw,
                    inner,
                    outer,
                    lane_w,
                    n_lanes,
                    mid,
                    tex_amp,
                    median_line: scene.median_line,
                },
                pal,
            );
            // Light and shadows.
            let mut shadow = ctx.band_shadow;
            if !ctx.tree_shadows.is_empty() {
                let df = d as f32;
                for &(dc, hw) in &ctx.tree_shadows {
                    let e = (df - dc).abs();
                    if e < hw {
                        let ragged = 0.6 + 0.4 * value_noise(s * 1.5, df as f64 * 1.5, 13);
                        shadow = shadow.max(((hw - e) / (0.3 + fe)).clamp(0.0, 1.0) * ragged);
                    }
                }
            }
            let light = light_amb + light_sun * (1.0 - shadow * shadow_strength);
            col = [
                col[0] * light * tint[0],
                col[1] * light * tint[1],
                col[2] * light * tint[2],
            ];
            put(row, i, lerp3(col, haze, fog_c));
        }
    }

    draw_sprites(scene, st, vehicles, view, &mut buf, &weather, haze);
    buf
}

#[inline]
fn put(row: &mut [u8], i: usize, c: Rgb) {
    row[3 * i] = c[0].clamp(0.0, 255.0) as u8;
    row[3 * i + 1] = c[1].clamp(0.0, 255.0) as u8;
    row[3 * i + 2] = c[2].clamp(0.0, 255.0) as u8;
}

#[derive(Clone, Copy)]
struct GroundParams {
    w_cw: f32,
    inner: f32,
    outer: f32,
    lane_w: f32,
    n_lanes: f32,
    mid: f32,
    tex_amp: f32,
    median_line: Rgb,
}

/// Shades the ground at distance `q` into a carriageway from its median edge line.
#[allow(clippy::too_many_arguments)]
#[inline]
fn shade_ground(
    q: f32,
    oncoming: bool,
    s: f64,
    fe: f32,
    fs: f64,
    ctx: &RowCtx,
    p: GroundParams,
    pal: &crate::scenery::Palette,
) -> Rgb {
    // Fine grain (4 cm cells, faded out where a pixel covers several cells) and patches.
    let tex = if p.tex_amp > 0.0 {
        (hash2(
            (s * 25.0).floor() as i64,
            (q * 25.0).floor() as i64,
            oncoming as u32,
        ) - 0.5)
            * 0.5
            * p.tex_amp
    } else {
        0.0
    };
    let patch = value_noise(s * 0.1, (q * 0.3) as f64, 3) - 0.5;
    // Median (grass) side.
    if q < -p.inner {
        let g = lerp3(pal.grass, pal.grass_alt, (patch + 0.5).clamp(0.0, 1.0));
        let paved = scale3(pal.shoulder, ctx.tone);
        let t = edge(q, -p.inner, fe);
        let _ = p.mid;
        return scale3(lerp3(g, paved, t), 1.0 + 0.25 * tex);
    }
    let outer_edge = p.w_cw + p.outer;
    // Exit ramp on the ego carriageway.
    let (ramp, ramp_line) = match (oncoming, ctx.exit) {
        (false, Some((gap, w))) if w > 0.05 => {
            let a = p.w_cw + gap;
            let b = a + w + 0.6;
            let inside = edge(q, a - 0.1, fe) * (1.0 - edge(q, b, fe));
            let line = cov_band(q - (a + w), 0.1, fe)
                + if gap > 0.3 {
                    cov_band(q - a, 0.1, fe)
                } else {
                    0.0
                };
            (inside, line.min(1.0))
        }
        _ => (0.0, 0.0),
    };
    let base_asph = scale3(pal.asphalt, ctx.tone * (1.0 + 0.12 * patch));
    if q > outer_edge && ramp <= 0.0 {
        // Verge: gravel strip then grass.
        let g = lerp3(
            pal.grass,
            pal.grass_alt,
            (patch * 1.5 + 0.5).clamp(0.0, 1.0),
        );
        let gv = lerp3(pal.gravel, g, edge(q, outer_edge + 0.8, fe));
        let paved = scale3(pal.shoulder, ctx.tone);
        let c = lerp3(paved, gv, edge(q, outer_edge, fe));
        return scale3(c, 1.0 + 0.3 * tex);
    }
    // Paved: lanes and shoulders.
    let mut c = if q < 0.0 || q > p.w_cw {
        lerp3(base_asph, pal.shoulder, 0.7)
    } else {
        // Darker tyre tracks in each lane.
        let lq = q - p.lane_w * ((q / p.lane_w) as i32) as f32 - 0.5 * p.lane_w;
        let track = (1.0 - ((lq.abs() - 0.85).abs() / 0.35).min(1.0)) * 0.06;
        scale3(base_asph, 1.0 - track)
    };
    c = scale3(c, 1.0 + 0.22 * tex);
    if ramp > 0.0 && q > outer_edge {
        let g = lerp3(pal.grass, pal.grass_alt, 0.5);
        c = lerp3(g, c, ramp);
    }
    // Markings.
    let m_med = cov_band(q, 0.075, fe);
    let m_out = cov_band(q - p.w_cw, 0.075, fe);
    let k = ((q / p.lane_w + 0.5) as i32 as f32).clamp(1.0, p.n_lanes - 1.0);
    let mut m_dash = cov_band(q - k * p.lane_w, 0.06, fe);
    if m_dash > 0.0 {
        m_dash *= cov_dash(s, fs);
    }
    let white = m_out.max(m_dash).max(ramp_line);
    if m_med > 0.0 || white > 0.0 {
        let wear = 0.85 + 0.15 * value_noise(s * 0.7, (q * 2.0) as f64, 9);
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

fn draw_sprites<'a>(
    scene: &'a Scene<'a>,
    st: &FrameState,
    vehicles: &'a [VehicleSnap],
    view: &View,
    buf: &mut [u8],
    weather: &Weather,
    haze: Rgb,
) {
    let sc = scene.scenery;
    let (s0, s1) = (st.s_cam - 5.0, st.s_cam + 600.0);
    let mut items: Vec<(f64, f64, Sprite)> = Vec::new();
    let mut add = |s: f64, d: f64, sp: Sprite<'a>| {
        let (fwd, lat) = to_cam(scene.road, st, s, d);
        if fwd > 1.0 {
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
        add(o - 6.0, 0.0, Sprite::Overpass);
    }
    for v in vehicles {
        if v.s > st.s_cam + 3.0 && v.s < s1 {
            add(v.s, v.d, Sprite::Vehicle(v));
        }
    }
    items.sort_by(|a, b| b.0.total_cmp(&a.0));
    let light = weather.ambient + weather.sun;
    let cam = &scene.cam;
    for (fwd, lat, sp) in &items {
        let fog = 1.0 - (-(*fwd as f32) / weather.visibility).exp();
        let ppm = cam.f / fwd; // native px per metre
        let xc = cam.cx - lat * ppm;
        let yg = cam.yh + cam.h * ppm;
        let shade = |c: Rgb| -> Rgb {
            let l = scale3(c, light);
            lerp3(
                [
                    l[0] * weather.tint[0],
                    l[1] * weather.tint[1],
                    l[2] * weather.tint[2],
                ],
                haze,
                fog,
            )
        };
        let mut rect = |xa: f64, xb: f64, ya: f64, yb: f64, c: &dyn Fn(f64, f64) -> Option<Rgb>| {
            for j in view.rows(ya, yb) {
                let v = (view.y(j) - ya) / (yb - ya);
                let row = &mut buf[j * view.w * 3..(j + 1) * view.w * 3];
                for i in view.cols(xa, xb) {
                    let u = (view.x(i) - xa) / (xb - xa);
                    if let Some(col) = c(u, v) {
                        put(row, i, col);
                    }
                }
            }
        };
        match sp {
            Sprite::Tree(t) => {
                let h = t.height as f64;
                let r = t.crown_r as f64;
                let tw = match t.kind {
                    TreeKind::Eucalypt => 0.35,
                    _ => 0.3,
                };
                let trunk_top = match t.kind {
                    TreeKind::Eucalypt => h - 1.6 * r,
                    TreeKind::Conifer => 0.8,
                    TreeKind::Round => h - 1.8 * r,
                };
                let tc = shade(sc.palette.trunk);
                rect(
                    xc - tw * ppm,
                    xc + tw * ppm,
                    yg - trunk_top * ppm,
                    yg,
                    &|_, _| Some(tc),
                );
                let crown_lo = match t.kind {
                    TreeKind::Conifer => 0.8,
                    _ => h - 2.0 * r,
                };
                let rw = match t.kind {
                    TreeKind::Conifer => r * 1.1,
                    TreeKind::Eucalypt => r * 1.4,
                    _ => r,
                };
                let base = t.colour;
                let salt = t.salt;
                let kind = t.kind;
                let lit = light;
                let tint = weather.tint;
                rect(
                    xc - rw * ppm,
                    xc + rw * ppm,
                    yg - h * ppm,
                    yg - crown_lo * ppm,
                    &|u, v| {
                        let (dx, dy) = (2.0 * u - 1.0, 2.0 * v - 1.0);
                        let ang = dy.atan2(dx);
                        let rag = value_noise(ang * 2.5 + 10.0, 0.0, salt) as f64;
                        let inside = match kind {
                            TreeKind::Conifer => dx.abs() < (v * 0.95 + 0.05) * (0.85 + 0.3 * rag),
                            TreeKind::Eucalypt => {
                                dx * dx + dy * dy < (0.55 + 0.45 * rag).powi(2)
                                    && value_noise(u * 7.0, v * 7.0, salt) > 0.3
                            }
                            TreeKind::Round => dx * dx + dy * dy < (0.8 + 0.2 * rag).powi(2),
                        };
                        if !inside {
                            return None;
                        }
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
            Sprite::Sign(g) => {
                let [bw, bh] = g.size.map(|v| v as f64);
                let post = shade([90.0, 92.0, 95.0]);
                let top = g.bottom as f64 + bh;
                for px in [-0.3 * bw, 0.3 * bw] {
                    let x = xc + px * ppm;
                    rect(
                        x - 0.05 * ppm,
                        x + 0.05 * ppm,
                        yg - top * ppm,
                        yg,
                        &|_, _| Some(post),
                    );
                }
                let cols: Vec<Rgb> = g.tex.iter().map(|&c| shade(c)).collect();
                rect(
                    xc - 0.5 * bw * ppm,
                    xc + 0.5 * bw * ppm,
                    yg - top * ppm,
                    yg - g.bottom as f64 * ppm,
                    &|u, v| {
                        let tx = ((u * g.tex_w as f64) as usize).min(g.tex_w - 1);
                        let ty = ((v * g.tex_h as f64) as usize).min(g.tex_h - 1);
                        Some(cols[ty * g.tex_w + tx])
                    },
                );
            }
            Sprite::Overpass => {
                let lay = &scene.road.layout;
                let far = lay.carriageway_w() + lay.outer_sh + 6.0;
                let d_a = lay.d_of_q(far);
                let d_b = lay.d_of_oncoming_q(far);
                let (pa, pb) = (xc - d_a * ppm, xc - d_b * ppm);
                let (xa, xb) = (pa.min(pb), pa.max(pb));
                let deck = shade(sc.palette.concrete);
                let under = scale3(deck, 0.55);
                rect(xa, xb, yg - 7.1 * ppm, yg - 5.5 * ppm, &|_, v| {
                    Some(if v > 0.85 { under } else { deck })
                });
                let pillar = scale3(deck, 0.8);
                let d_mid = lay.d_of_q(-lay.inner_sh - lay.median_w * 0.5);
                for d in [d_a, d_b, d_mid] {
                    let x = xc - d * ppm;
                    rect(x - 0.4 * ppm, x + 0.4 * ppm, yg - 5.5 * ppm, yg, &|_, _| {
                        Some(pillar)
                    });
                }
            }
            Sprite::Vehicle(v) => {
                let look = v.look;
                let truck = look % 7 == 0;
                let (vw, vh) = if truck {
                    (2.5, 3.8)
                } else {
                    (1.8, 1.45 + (look >> 8 & 3) as f64 * 0.12)
                };
                let body_cols: [Rgb; 8] = [
                    [225.0, 225.0, 225.0],
                    [160.0, 162.0, 166.0],
                    [30.0, 30.0, 34.0],
                    [150.0, 25.0, 25.0],
                    [30.0, 50.0, 120.0],
                    [80.0, 82.0, 86.0],
                    [40.0, 70.0, 50.0],
                    [190.0, 178.0, 150.0],
                ];
                let body = shade(body_cols[(look >> 3) as usize % 8]);
                let glass = shade([35.0, 40.0, 50.0]);
                let lamp = if v.oncoming {
                    lerp3([250.0, 245.0, 220.0], haze, fog * 0.5)
                } else {
                    lerp3([210.0, 20.0, 20.0], haze, fog * 0.6)
                };
                let dark = shade([18.0, 18.0, 20.0]);
                let oncoming = v.oncoming;
                let xa = xc - 0.5 * vw * ppm;
                let xb = xc + 0.5 * vw * ppm;
                rect(xa, xb, yg - vh * ppm, yg, &|u, vv| {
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
        }
    }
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
    fn dash_coverage_averages_to_a_quarter() {
        assert!((cov_dash(1.0, 0.01) - 1.0).abs() < 1e-6);
        assert!(cov_dash(6.0, 0.01).abs() < 1e-6);
        assert!((cov_dash(100.0, 120.0) - 0.25).abs() < 1e-3);
    }

    #[test]
    fn band_coverage_is_partial_at_edges() {
        assert_eq!(cov_band(0.0, 0.1, 0.01), 1.0);
        assert_eq!(cov_band(1.0, 0.1, 0.01), 0.0);
        let c = cov_band(0.1, 0.1, 0.02);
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
