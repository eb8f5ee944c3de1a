//! The sprites: trees, signs, overpasses and vehicles, drawn as camera-facing rectangles from
//! far to near.

use super::{Scene, View, lerp3, put, scale3, to_cam};
use crate::driver::{FrameState, VehicleSnap};
use crate::rng::{value_noise, value_noise_1d};
use crate::scenery::{Rgb, Sign, Tree, TreeKind, Weather};

/// A sprite, by its index in the scenery's trees or signs or in the frame's vehicles.
#[derive(Clone, Copy)]
enum Sprite {
    Tree(usize),
    Sign(usize),
    Overpass,
    Vehicle(usize),
}

/// The sprites' buffer, kept from frame to frame: the frame's sprites as (forward, lateral,
/// sprite).
#[derive(Default)]
pub(super) struct SpriteScratch {
    items: Vec<(f64, f64, Sprite)>,
}

/// Sprites from this far behind the camera …
const SPRITES_BEHIND_M: f64 = 5.0;
/// … to this far ahead are drawn.
const SPRITES_AHEAD_M: f64 = 600.0;
/// Sprites nearer than this (forward, m) are not drawn.
const SPRITE_MIN_FWD_M: f64 = 1.0;
/// Vehicles less than this far ahead of the camera (along the road, m) are not drawn.
const VEHICLE_MIN_AHEAD_M: f64 = 3.0;

/// Every sprite in range as (forward, lateral, sprite), sorted far to near, into `items`.
fn collect_sprites(
    scene: &Scene,
    st: &FrameState,
    vehicles: &[VehicleSnap],
    items: &mut Vec<(f64, f64, Sprite)>,
) {
    let sc = scene.scenery;
    let (s0, s1) = (st.s_cam - SPRITES_BEHIND_M, st.s_cam + SPRITES_AHEAD_M);
    let trees = sc.trees.partition_point(|t| t.s < s0);
    let signs = sc.signs.partition_point(|t| t.s < s0);
    items.clear();
    // Room for every candidate, so the buffer grows only when a frame has more of them.
    let n_trees = sc.trees[trees..].iter().take_while(|t| t.s < s1).count();
    let n_signs = sc.signs[signs..].iter().take_while(|t| t.s < s1).count();
    items.reserve(n_trees + n_signs + sc.overpasses.len() + vehicles.len());
    let mut add = |s: f64, d: f64, sp: Sprite| {
        let (fwd, lat) = to_cam(scene.road, st, s, d);
        if fwd > SPRITE_MIN_FWD_M {
            items.push((fwd, lat, sp));
        }
    };
    for (k, t) in sc.trees.iter().enumerate().skip(trees).take(n_trees) {
        add(t.s, t.d, Sprite::Tree(k));
    }
    for (k, g) in sc.signs.iter().enumerate().skip(signs).take(n_signs) {
        add(g.s, g.d, Sprite::Sign(k));
    }
    for &o in sc.overpasses.iter().filter(|&&o| o > s0 && o < s1) {
        add(o - OVERPASS_HALF_DEPTH_M, 0.0, Sprite::Overpass);
    }
    for (k, v) in vehicles.iter().enumerate() {
        if v.s > st.s_cam + VEHICLE_MIN_AHEAD_M && v.s < s1 {
            add(v.s, v.d, Sprite::Vehicle(k));
        }
    }
    items.sort_by(|a, b| b.0.total_cmp(&a.0));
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

/// Draws the frame's sprites far to near over `buf`, seen through `light` (the weather and
/// the haze colour).
pub(super) fn draw_sprites(
    scene: &Scene,
    st: &FrameState,
    vehicles: &[VehicleSnap],
    view: &View,
    buf: &mut [u8],
    light: (&Weather, Rgb),
    scratch: &mut SpriteScratch,
) {
    let (weather, haze) = light;
    let items = &mut scratch.items;
    collect_sprites(scene, st, vehicles, items);
    let light = weather.ambient + weather.sun;
    let cam = &scene.cam;
    let sc = scene.scenery;
    let mut canvas = Canvas { view, buf };
    for (fwd, lat, sp) in items.iter() {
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
        match *sp {
            Sprite::Tree(k) => draw_tree(&mut canvas, &at, &sc.trees[k], &sc.palette),
            Sprite::Sign(k) => draw_sign(&mut canvas, &at, &sc.signs[k]),
            Sprite::Overpass => draw_overpass(&mut canvas, &at, scene),
            Sprite::Vehicle(k) => draw_vehicle(&mut canvas, &at, &vehicles[k]),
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

/// Draws sign `g`: its posts, then its board (each texel lit as it is drawn).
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

    canvas.rect(
        at.x(0.5 * bw),
        at.x(-0.5 * bw),
        at.y(top),
        at.y(g.bottom as f64),
        &|u, v| {
            let tx = ((u * g.tex_w as f64) as usize).min(g.tex_w - 1);
            let ty = ((v * g.tex_h as f64) as usize).min(g.tex_h - 1);
            Some(at.shade(g.tex[ty * g.tex_w + tx]))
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
}
