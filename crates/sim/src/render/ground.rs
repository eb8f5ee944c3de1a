//! The ground rows: per-pixel inverse perspective onto the road, the ground shader (lanes,
//! markings, shoulders, median, verges, texture) and the shadows on it.

use super::{FrameCtx, View, lerp3, put_px, scale3};
use crate::conditions::Cond;
use crate::rng::{fast_floor, hash2, value_noise};
use crate::scenery::{Palette, Rgb, Scenery, Tree, Weather};

/// Ground rows nearer the horizon are shaded as if this far away, m.
const MAX_GROUND_DIST_M: f64 = 5000.0;
/// A tree's shadow is displaced by this fraction of its height along the sun direction.
const TREE_SHADOW_REACH: f32 = 0.6;
/// A tree's shadow radius relative to its crown radius.
const TREE_SHADOW_SCALE: f64 = 1.1;
/// Salts of the value-noise fields of the ground (fixed: they define the look).
const SALT_PATCH: u32 = 3;
const SALT_MARKING_WEAR: u32 = 9;
const SALT_TREE_SHADOW: u32 = 13;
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

/// Scratch buffers of the ground rows, reused from row to row (and frame to frame).
#[derive(Default)]
pub(super) struct GroundScratch {
    /// Patch noise of every column of the current row (exactly shaded rows only).
    pub patch_row: Vec<f32>,
    /// Column ranges of the current row to shade.
    spans: Vec<(usize, usize)>,
    /// The current row's tree shadows (lent to its [`RowCtx`]).
    tree_shadows: Vec<(f32, f32)>,
    /// Marking lines of an interpolated row: (q, extra half-width).
    lines: Vec<(f64, f64)>,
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
    /// Ground value `q` on the ego side of column `i` as `qa + qb · i` (before rounding).
    fn q_line(&self) -> (f64, f64) {
        let k = self.side * self.cphi;
        (k * self.rel0, k * self.drel)
    }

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

impl GroundScratch {
    /// Room for `n` tree shadows on a row.
    pub fn reserve_tree_shadows(&mut self, n: usize) {
        self.tree_shadows.clear();
        self.tree_shadows.reserve(n);
    }
}

/// The row's shadow casters: the overpass band and the trees whose shadow crosses it (into
/// `tree_shadows`' buffer).
fn row_ctx(frame: &FrameCtx, s_row: f64, mut tree_shadows: Vec<(f32, f32)>) -> RowCtx {
    let sc = frame.scene.scenery;
    let weather = &frame.weather;
    tree_shadows.clear();
    tree_shadows.extend(frame.trees_near.iter().filter_map(|t| {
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
    }));
    RowCtx {
        tone: sc.tone_at(s_row),
        exit: sc.exit_at(s_row).map(|(g, w)| (g as f32, w as f32)),
        band_shadow: overpass_shadow(sc, s_row, weather),
        tree_shadows,
    }
}

/// The column ranges of an interpolated row that are shaded exactly: those whose ground point
/// is within a marking line's half-width, plus the footprint times the line's shift per row
/// (|X| / h_cam columns) and a margin, of every marking line, merged.
#[allow(clippy::too_many_arguments)]
fn marking_spans(
    frame: &FrameCtx,
    geom: &RowGeom,
    exit: Option<(f32, f32)>,
    lat_c: f64,
    fe: f32,
    view: &View,
    spans: &mut Vec<(usize, usize)>,
    lines: &mut Vec<(f64, f64)>,
) {
    let cam = &frame.scene.cam;
    let mid = frame.mid;
    let (qa, qb) = geom.q_line();
    let n_both = marking_lines(frame, exit, lines);
    for (n, &(c, extra)) in lines.iter().enumerate() {
        let oncoming = (n < n_both).then_some(-(mid as f64) - c);
        for q in std::iter::once(c).chain(oncoming) {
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
    merge_spans(spans);
}

/// The marking lines of a row into `lines`, as (q on a carriageway, extra half-width): the
/// median edge line, the outer edge line and the lane lines (the first `n`, returned: on
/// both carriageways), then the exit ramp's lines (`exit`: its gap and width), ego side only.
fn marking_lines(frame: &FrameCtx, exit: Option<(f32, f32)>, lines: &mut Vec<(f64, f64)>) -> usize {
    let lay = &frame.scene.road.layout;
    let (w_cw, lane_w) = (frame.gp.w_cw, frame.gp.lane_w);
    lines.clear();
    lines.extend([(0.0, 0.0), (w_cw as f64, 0.0)]);
    for k in 1..lay.lanes {
        lines.push((k as f64 * lane_w as f64, 0.0));
    }
    let n_both = lines.len();
    if let Some((gap, w)) = exit {
        let a = (w_cw + gap) as f64;
        let w = w as f64;
        lines.extend([(a, 0.2), (a + w, 0.0), (a + w + 0.6, 0.0)]);
    }
    n_both
}

/// The widest marking band's half-width (the exit ramp's lines), m.
const MAX_MARKING_HALF_W_M: f64 = 0.1;

/// The column ranges of an exactly shaded row whose pixels can be covered by a marking: a
/// marking line's half-width (at most [`MAX_MARKING_HALF_W_M`]) plus half the footprint
/// (`fp_half`) of every line, widened by 1 cm and 2 columns for rounding, merged. Outside
/// them every marking's coverage is exactly 0, so [`markings`] leaves the colour as it is.
fn exact_marking_spans(
    frame: &FrameCtx,
    geom: &RowGeom,
    exit: Option<(f32, f32)>,
    fp_half: f32,
    w: usize,
    spans: &mut Vec<(usize, usize)>,
    lines: &mut Vec<(f64, f64)>,
) {
    spans.clear();
    let (qa, qb) = geom.q_line();
    if !(qb.abs() > 1e-12 && qa.is_finite() && qb.is_finite()) {
        spans.push((0, w));
        return;
    }
    let n_both = marking_lines(frame, exit, lines);
    let reach = MAX_MARKING_HALF_W_M + fp_half as f64 + 0.01;
    let half = reach / qb.abs() + 2.0;
    for (n, &(c, _)) in lines.iter().enumerate() {
        let oncoming = (n < n_both).then_some(-(frame.mid as f64) - c);
        for q in std::iter::once(c).chain(oncoming) {
            let ic = (q - qa) / qb;
            let lo = (ic - half).floor().max(0.0);
            let hi = (ic + half).ceil().min(w as f64);
            if hi > lo {
                spans.push((lo as usize, hi as usize));
            }
        }
    }
    merge_spans(spans);
}

/// Sorts column ranges and merges the overlapping ones, in place.
fn merge_spans(spans: &mut Vec<(usize, usize)>) {
    spans.sort_unstable();
    // `spans[..n]` are the merged ranges so far.
    let mut n = 0;
    for k in 0..spans.len() {
        let (lo, hi) = spans[k];
        if n > 0 && lo <= spans[n - 1].1 {
            spans[n - 1].1 = spans[n - 1].1.max(hi);
        } else {
            spans[n] = (lo, hi);
            n += 1;
        }
    }
    spans.truncate(n);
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
pub(super) fn shade_ground_row(
    frame: &FrameCtx,
    view: &View,
    row: &mut [u8],
    y: f64,
    exact: bool,
    scratch: &mut GroundScratch,
) {
    let g = GroundRow::new(frame, view, y, std::mem::take(&mut scratch.tree_shadows));
    if exact {
        let geom = &g.geom;
        fill_patch_row(
            &mut scratch.patch_row,
            &|i| geom.coords(i),
            geom.drel,
            geom.cphi,
            geom.sphi,
        );
    }
    let (spans, lines) = (&mut scratch.spans, &mut scratch.lines);
    let patch_row = &scratch.patch_row;
    if exact {
        // Every column; those away from the markings without their (zero) coverage.
        exact_marking_spans(frame, &g.geom, g.ctx.exit, g.fp.h, view.w, spans, lines);
        let mut next = 0;
        for &(lo, hi) in spans.iter().chain([&(view.w, view.w)]) {
            for i in next..lo {
                put_px(
                    &mut row[3 * i..3 * i + 3],
                    g.pixel::<false>(i, true, patch_row),
                );
            }
            for i in lo..hi {
                put_px(
                    &mut row[3 * i..3 * i + 3],
                    g.pixel::<true>(i, true, patch_row),
                );
            }
            next = hi;
        }
    } else {
        spans.clear();
        marking_spans(
            frame, &g.geom, g.ctx.exit, g.lat_c, g.fe, view, spans, lines,
        );
        for i in spans.iter().flat_map(|&(lo, hi)| lo..hi) {
            put_px(
                &mut row[3 * i..3 * i + 3],
                g.pixel::<true>(i, false, patch_row),
            );
        }
    }
    scratch.tree_shadows = g.ctx.tree_shadows;
}

/// What is constant along one ground row: where its pixels land on the road, their
/// footprints, the row's shadow casters, and the light and haze at its distance.
struct GroundRow<'f, 'a> {
    frame: &'f FrameCtx<'a>,
    /// Forward distance of the row, m.
    z: f64,
    /// Lateral offset of the reference line at `z`, m.
    lat_c: f64,
    /// Footprints: across (d, per buffer pixel) and along (s, per buffer row), m.
    fe: f32,
    fs: f64,
    ctx: RowCtx,
    fp: Footprint,
    gp: GroundParams,
    geom: RowGeom,
    /// Haze share at `z` (0–1) and the haze it adds.
    fog_c: f32,
    haze_k: Rgb,
    /// Light factor where only the overpass band shadows.
    unshadowed: Rgb,
    /// The columns `[lo, hi)` a tree shadow of the row can touch.
    shadow_cols: (usize, usize),
}

/// The columns `[lo, hi)` of a row (`w` wide) whose ground point can lie in one of its tree
/// `shadows` (d centre, half-width): their hull, widened by 1 cm and 2 columns for rounding.
/// Outside it [`tree_shadow`] finds none.
fn tree_shadow_cols(shadows: &[(f32, f32)], geom: &RowGeom, w: usize) -> (usize, usize) {
    if shadows.is_empty() {
        return (0, 0);
    }
    let lo_d = shadows
        .iter()
        .map(|&(c, hw)| (c - hw) as f64)
        .fold(f64::INFINITY, f64::min);
    let hi_d = shadows
        .iter()
        .map(|&(c, hw)| (c + hw) as f64)
        .fold(f64::NEG_INFINITY, f64::max);
    // d at column i is (rel0 + drel · i) · cos φ = da + db · i (before rounding).
    let (da, db) = (geom.rel0 * geom.cphi, geom.drel * geom.cphi);
    let (a, b) = ((lo_d - 0.01 - da) / db, (hi_d + 0.01 - da) / db);
    let (a, b) = (a.min(b) - 2.0, a.max(b) + 2.0);
    if !(a.is_finite() && b.is_finite()) {
        return (0, w);
    }
    let lo = a.floor().clamp(0.0, w as f64) as usize;
    let hi = b.ceil().clamp(0.0, w as f64) as usize;
    (lo, hi)
}

impl<'f, 'a> GroundRow<'f, 'a> {
    /// The row at native height `y`; `tree_shadows` lends its buffer to the row's casters.
    fn new(
        frame: &'f FrameCtx<'a>,
        view: &View,
        y: f64,
        tree_shadows: Vec<(f32, f32)>,
    ) -> GroundRow<'f, 'a> {
        let cam = &frame.scene.cam;
        let weather = &frame.weather;
        let z = (cam.h * cam.f / (y - cam.yh)).min(MAX_GROUND_DIST_M);
        let (lat_c, phi, s_row) = frame.track.at(z);
        let (cphi, sphi) = (phi.cos(), phi.sin());
        let fog = 1.0 - (-(z as f32) / weather.visibility).exp();
        // Footprints: across (d, per buffer pixel) and along (s, per buffer row).
        let dx_px = z / cam.f * view.sx;
        let fe = (dx_px * cphi.abs()) as f32;
        let fs = view.sy * z * z / (cam.f * cam.h) + dx_px * sphi.abs();
        let tex_amp = (1.0 - fe * 20.0).clamp(0.0, 1.0);
        // X at i: X = -(x0 + sx(i+½) - cx) z / f; rel = X - lat_c.
        let x_first = view.x(0);
        let mut g = GroundRow {
            frame,
            z,
            lat_c,
            fe,
            fs,
            ctx: row_ctx(frame, s_row, tree_shadows),
            fp: Footprint::new(fe),
            gp: GroundParams {
                tex_amp,
                ..frame.gp
            },
            geom: RowGeom {
                rel0: -(x_first - cam.cx) * z / cam.f - lat_c,
                drel: -view.sx * z / cam.f,
                cphi,
                sphi,
                s_row,
                side: frame.side,
                mid: frame.mid,
            },
            fog_c: fog.clamp(0.0, 1.0),
            haze_k: [0.0; 3],
            unshadowed: [0.0; 3],
            shadow_cols: (0, 0),
        };
        // Light and haze: out = col · light · tint · (1 − fog) + haze · fog.
        g.haze_k = scale3(frame.haze, g.fog_c);
        g.shadow_cols = tree_shadow_cols(&g.ctx.tree_shadows, &g.geom, view.w);
        let band = g.ctx.band_shadow;
        g.unshadowed =
            g.light_k(weather.ambient + weather.sun * (1.0 - band * frame.shadow_strength));
        g
    }

    /// The light factor (light · tint · (1 − fog)) of a light level.
    #[inline(always)]
    fn light_k(&self, light: f32) -> Rgb {
        let (tint, fog_c) = (self.frame.weather.tint, self.fog_c);
        [
            light * tint[0] * (1.0 - fog_c),
            light * tint[1] * (1.0 - fog_c),
            light * tint[2] * (1.0 - fog_c),
        ]
    }

    /// The colour of column `i`: the ground shaded, lit through its shadows, hazed and (wet)
    /// mirroring the sky. `patch_row` holds the patch noise of an exact row. `MARKS`: with
    /// the markings (false only where their coverage is 0: [`exact_marking_spans`]).
    #[inline(always)]
    fn pixel<const MARKS: bool>(&self, i: usize, exact: bool, patch_row: &[f32]) -> Rgb {
        let frame = self.frame;
        let (d, s, c, oncoming_q) = self.geom.coords(i);
        let patch = if exact {
            patch_row[i]
        } else {
            value_noise(s * 0.1, (c * 0.3) as f64, SALT_PATCH) - 0.5
        };
        let pal = &frame.scene.scenery.palette;
        let (ctx, gp) = (&self.ctx, &self.gp);
        let col = shade_ground::<MARKS>(c, oncoming_q, s, patch, self.fs, &self.fp, ctx, gp, pal);
        let lk = self.light_at(i, d, s);
        let haze_k = self.haze_k;
        let mut out = [
            col[0] * lk[0] + haze_k[0],
            col[1] * lk[1] + haze_k[1],
            col[2] * lk[2] + haze_k[2],
        ];
        if gp.cond.wet > 0.0 && c >= -gp.inner && c <= gp.w_cw + gp.outer {
            let r = gp.cond.wet_reflect(self.z, s, c);
            out = lerp3(out, scale3(frame.haze, WET_SKY_REFLECTANCE), r);
        }
        out
    }

    /// The light factor at ground point `(d, s)` of column `i`: through the tree shadows and
    /// the `shadows` condition's, where any touches it, else the unshadowed factor.
    #[inline(always)]
    fn light_at(&self, i: usize, d: f64, s: f64) -> Rgb {
        let (ctx, gp, weather) = (&self.ctx, &self.gp, &self.frame.weather);
        let (lo, hi) = self.shadow_cols;
        let mut tree = if i < lo || i >= hi {
            None
        } else {
            tree_shadow(ctx, d, s, self.fe)
        };
        if gp.cond.shadows > 0.0 {
            let extra =
                gp.cond
                    .shadow(s, d, self.frame.poles_d, weather.shadow_dir, self.fs as f32);
            if extra > 0.0 {
                tree = Some(tree.unwrap_or(ctx.band_shadow).max(extra));
            }
        }
        let strength = self.frame.shadow_strength;
        match tree {
            Some(shadow) => self.light_k(weather.ambient + weather.sun * (1.0 - shadow * strength)),
            None => self.unshadowed,
        }
    }
}

/// Cells per side of the fine-grain tile.
const GRAIN_N: usize = 256;

/// The fine asphalt / grass grain: `hash2(i, j, salt)` on a tile of 256 × 256 cells (10.24 m
/// at 4 cm cells) per carriageway, quantised to 1/256, looked up (in [`grain_tile`]) instead
/// of hashed per pixel.
#[inline(always)]
fn grain(tile: &[u8], i: i64, j: i64, oncoming: bool) -> f32 {
    let m = GRAIN_N as i64 - 1;
    let k = ((oncoming as usize) * GRAIN_N + (i & m) as usize) * GRAIN_N + (j & m) as usize;
    tile[k] as f32 * (1.0 / 256.0) + (0.5 / 256.0)
}

/// The grain tile of both carriageways (built once).
pub(super) fn grain_tile() -> &'static [u8] {
    static TILE: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    TILE.get_or_init(|| {
        let mut t = Vec::with_capacity(2 * GRAIN_N * GRAIN_N);
        for salt in 0..2u32 {
            for a in 0..GRAIN_N as i64 {
                for b in 0..GRAIN_N as i64 {
                    t.push((hash2(a, b, salt) * 256.0) as u8);
                }
            }
        }
        t
    })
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
pub(super) struct GroundParams {
    pub w_cw: f32,
    pub inner: f32,
    pub outer: f32,
    pub lane_w: f32,
    pub inv_lane_w: f32,
    pub n_lanes: f32,
    pub tex_amp: f32,
    pub median_line: Rgb,
    pub cond: Cond,
    /// `cond.surface()`: whether a condition changes the paved surface.
    pub surface: bool,
    /// The fine-grain tile ([`grain_tile`]).
    pub tile: &'static [u8],
}

/// Shades the ground at distance `q` into a carriageway from its median edge line, with
/// the row's patch noise `patch` at this pixel; the markings over it when `MARKS`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn shade_ground<const MARKS: bool>(
    q: f32,
    oncoming: bool,
    s: f64,
    patch: f32,
    fs: f64,
    fp: &Footprint,
    ctx: &RowCtx,
    p: &GroundParams,
    pal: &Palette,
) -> Rgb {
    let tex = fine_grain(p.tile, s, q, oncoming, p.tex_amp);
    if q < -p.inner {
        return median_side(q, patch, tex, fp, ctx, p, pal);
    }
    let outer_edge = p.w_cw + p.outer;
    let (ramp, ramp_line) = exit_ramp(q, oncoming, fp, ctx, p);
    if q > outer_edge && ramp <= 0.0 {
        return outer_verge(q, patch, tex, outer_edge, fp, ctx, pal);
    }
    let mut c = lanes_and_shoulders(q, patch, tex, ctx, p, pal);
    if ramp > 0.0 && q > outer_edge {
        let g = lerp3(pal.grass, pal.grass_alt, 0.5);
        c = lerp3(g, c, ramp);
    }
    if p.surface {
        c = p.cond.asphalt(c, s, q, 2.0 * fp.h, fs as f32, oncoming);
    }
    if MARKS {
        markings(c, q, s, fs, ramp_line, oncoming, fp, p, pal)
    } else {
        c
    }
}

/// Fine grain (4 cm cells, faded out where a pixel covers several cells), centred on 0.
#[inline(always)]
fn fine_grain(tile: &[u8], s: f64, q: f32, oncoming: bool, tex_amp: f32) -> f32 {
    if tex_amp > 0.0 {
        (grain(
            tile,
            fast_floor(s * 25.0),
            fast_floor((q * 25.0) as f64),
            oncoming,
        ) - 0.5)
            * 0.5
            * tex_amp
    } else {
        0.0
    }
}

/// The median (grass) side, up to the paved inner shoulder.
#[inline(always)]
fn median_side(
    q: f32,
    patch: f32,
    tex: f32,
    fp: &Footprint,
    ctx: &RowCtx,
    p: &GroundParams,
    pal: &Palette,
) -> Rgb {
    let g = lerp3(pal.grass, pal.grass_alt, (patch + 0.5).clamp(0.0, 1.0));
    let paved = scale3(pal.shoulder, ctx.tone);
    let t = fp.edge(q, -p.inner);
    scale3(lerp3(g, paved, t), 1.0 + 0.25 * tex)
}

/// The exit ramp on the ego carriageway at `q`: (how much of the pixel is ramp, how much is
/// its line); (0, 0) on the oncoming carriageway and where there is no exit.
#[inline(always)]
fn exit_ramp(q: f32, oncoming: bool, fp: &Footprint, ctx: &RowCtx, p: &GroundParams) -> (f32, f32) {
    match (oncoming, ctx.exit) {
        (false, Some((gap, w))) if w > 0.05 => {
            let a = p.w_cw + gap;
            let b = a + w + 0.6;
            let inside = fp.edge(q, a - 0.1) * (1.0 - fp.edge(q, b));
            let line =
                fp.band(q - (a + w), 0.1) + if gap > 0.3 { fp.band(q - a, 0.1) } else { 0.0 };
            (inside, line.min(1.0))
        }
        _ => (0.0, 0.0),
    }
}

/// The verge beyond the outer shoulder (`outer_edge`): a gravel strip, then grass.
#[inline(always)]
fn outer_verge(
    q: f32,
    patch: f32,
    tex: f32,
    outer_edge: f32,
    fp: &Footprint,
    ctx: &RowCtx,
    pal: &Palette,
) -> Rgb {
    let g = lerp3(
        pal.grass,
        pal.grass_alt,
        (patch * 1.5 + 0.5).clamp(0.0, 1.0),
    );
    let gv = lerp3(pal.gravel, g, fp.edge(q, outer_edge + 0.8));
    let paved = scale3(pal.shoulder, ctx.tone);
    let c = lerp3(paved, gv, fp.edge(q, outer_edge));
    scale3(c, 1.0 + 0.3 * tex)
}

/// The paved surface: shoulders, and lanes with darker tyre tracks, with the grain.
#[inline(always)]
fn lanes_and_shoulders(
    q: f32,
    patch: f32,
    tex: f32,
    ctx: &RowCtx,
    p: &GroundParams,
    pal: &Palette,
) -> Rgb {
    let base_asph = scale3(pal.asphalt, ctx.tone * (1.0 + 0.12 * patch));
    let c = if q < 0.0 || q > p.w_cw {
        lerp3(base_asph, pal.shoulder, 0.7)
    } else {
        // Darker tyre tracks in each lane.
        let lq = q - p.lane_w * ((q * p.inv_lane_w) as i32) as f32 - 0.5 * p.lane_w;
        let track = (1.0 - ((lq.abs() - 0.85).abs() * (1.0 / 0.35)).min(1.0)) * 0.06;
        scale3(base_asph, 1.0 - track)
    };
    scale3(c, 1.0 + 0.22 * tex)
}

/// The markings over the paved colour `c`: the median edge line, the outer edge line, the
/// dashed lane lines and the exit ramp's line (`ramp_line`), worn.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn markings(
    mut c: Rgb,
    q: f32,
    s: f64,
    fs: f64,
    ramp_line: f32,
    oncoming: bool,
    fp: &Footprint,
    p: &GroundParams,
    pal: &Palette,
) -> Rgb {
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

/// The trees with `s0 ≤ s < s1` (the scenery's trees are sorted by `s`).
pub(super) fn near_trees(sc: &Scenery, s0: f64, s1: f64) -> &[Tree] {
    let i = sc.trees.partition_point(|t| t.s < s0);
    let n = sc.trees[i..].iter().take_while(|t| t.s < s1).count();
    &sc.trees[i..i + n]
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
        assert_eq!(Footprint::new(0.01).band(0.0, 0.1), 1.0);
        assert_eq!(Footprint::new(0.01).band(1.0, 0.1), 0.0);
        let c = Footprint::new(0.02).band(0.1, 0.1);
        assert!((c - 0.5).abs() < 1e-5, "{c}");
    }
}
