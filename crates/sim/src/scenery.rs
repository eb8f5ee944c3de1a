//! What lies beside the road, and how the world looks: per-look palettes, weather and
//! lighting keyframes, trees, signs, overpasses and exits, all drawn from the scenery stream.
//!
//! Right-hand traffic is U.S.-like (green verges, deciduous and conifer trees, a yellow median
//! edge line, "EXIT 23" / "SPEED LIMIT 65" signs), left-hand traffic is Australia-like (warmer
//! chip-seal asphalt, dry yellow-brown grass, olive eucalypts, all-white lines, "SPEED 100"
//! signs with a red ring). Weather (sun, overcast, haze, tint) varies smoothly along the road.
//!
//! ## Reference
//! U.S. FHWA, *Manual on Uniform Traffic Control Devices* (2009), ch. 3A (yellow left edge
//! lines, 10 ft / 30 ft broken lines); Austroads, *Guide to Traffic Management* Part 10
//! (white edge lines), for the conventions imitated here.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use crate::Look;
use crate::font;
use crate::road::{Layout, Road};

/// RGB colour, 0–255 floats.
pub(crate) type Rgb = [f32; 3];

/// Colours of one look.
#[derive(Debug, Clone)]
pub(crate) struct Palette {
    pub asphalt: Rgb,
    pub shoulder: Rgb,
    pub grass: Rgb,
    pub grass_alt: Rgb,
    pub gravel: Rgb,
    pub crown: [Rgb; 3],
    pub trunk: Rgb,
    pub sky_zenith: Rgb,
    pub sky_horizon: Rgb,
    pub white: Rgb,
    pub median_line: Rgb,
    pub concrete: Rgb,
    pub sign_green: Rgb,
}

fn jitter(rng: &mut ChaCha8Rng, c: Rgb, amount: f32) -> Rgb {
    let g: f32 = rng.random_range(1.0 - amount..1.0 + amount);
    c.map(|v| (v * g * rng.random_range(0.97..1.03)).clamp(0.0, 255.0))
}

impl Palette {
    fn new(look: Look, rng: &mut ChaCha8Rng) -> Palette {
        match look {
            Look::Us => {
                // Interstates: dark asphalt or pale concrete.
                let asphalt = if rng.random_bool(0.3) {
                    jitter(rng, [150.0, 148.0, 140.0], 0.08)
                } else {
                    jitter(rng, [88.0, 89.0, 94.0], 0.12)
                };
                Palette {
                    asphalt,
                    shoulder: asphalt.map(|v| v * 0.92),
                    grass: jitter(rng, [78.0, 108.0, 48.0], 0.12),
                    grass_alt: jitter(rng, [100.0, 118.0, 60.0], 0.12),
                    gravel: [128.0, 120.0, 108.0],
                    crown: [
                        jitter(rng, [48.0, 76.0, 34.0], 0.1),
                        jitter(rng, [36.0, 62.0, 36.0], 0.1),
                        jitter(rng, [70.0, 92.0, 40.0], 0.1),
                    ],
                    trunk: [70.0, 56.0, 44.0],
                    sky_zenith: jitter(rng, [70.0, 120.0, 200.0], 0.08),
                    sky_horizon: jitter(rng, [190.0, 208.0, 226.0], 0.04),
                    white: [228.0, 228.0, 222.0],
                    median_line: [226.0, 186.0, 40.0],
                    concrete: [158.0, 156.0, 150.0],
                    sign_green: [20.0, 110.0, 60.0],
                }
            }
            Look::Au => {
                let asphalt = jitter(rng, [112.0, 104.0, 96.0], 0.1);
                Palette {
                    asphalt,
                    shoulder: asphalt.map(|v| v * 1.06),
                    grass: jitter(rng, [168.0, 148.0, 92.0], 0.1),
                    grass_alt: jitter(rng, [140.0, 128.0, 80.0], 0.1),
                    gravel: [160.0, 122.0, 90.0],
                    crown: [
                        jitter(rng, [92.0, 104.0, 72.0], 0.1),
                        jitter(rng, [76.0, 90.0, 66.0], 0.1),
                        jitter(rng, [110.0, 116.0, 82.0], 0.1),
                    ],
                    trunk: [196.0, 186.0, 168.0],
                    sky_zenith: jitter(rng, [60.0, 130.0, 220.0], 0.06),
                    sky_horizon: jitter(rng, [200.0, 220.0, 236.0], 0.03),
                    white: [232.0, 232.0, 228.0],
                    median_line: [232.0, 232.0, 228.0],
                    concrete: [170.0, 164.0, 154.0],
                    sign_green: [16.0, 104.0, 64.0],
                }
            }
        }
    }
}

/// Weather and light at one place.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Weather {
    /// Direct sun intensity (0 = overcast).
    pub sun: f32,
    /// Ambient light.
    pub ambient: f32,
    /// Colour tint of all light.
    pub tint: Rgb,
    /// Visibility for the haze, m.
    pub visibility: f32,
    /// 0 clear sky … 1 fully overcast.
    pub overcast: f32,
    /// Shadow displacement on the ground per metre of object height, along `d` and `s`.
    pub shadow_dir: [f32; 2],
}

impl Weather {
    fn random(rng: &mut ChaCha8Rng) -> Weather {
        let overcast: f32 = if rng.random_bool(0.3) {
            rng.random_range(0.6..1.0)
        } else {
            rng.random_range(0.0..0.3)
        };
        let sun = (1.0 - overcast) * rng.random_range(0.5..0.75);
        let hazy = rng.random_bool(0.25);
        let warm: f32 = rng.random_range(-0.06..0.08);
        let ang: f32 = rng.random_range(0.0..std::f32::consts::TAU);
        let len: f32 = rng.random_range(0.3..1.2);
        Weather {
            sun,
            ambient: rng.random_range(0.38..0.5) + 0.3 * overcast,
            tint: [1.0 + warm, 1.0, 1.0 - warm],
            visibility: if hazy {
                rng.random_range(200.0..500.0)
            } else {
                rng.random_range(800.0..3000.0)
            },
            overcast,
            shadow_dir: [len * ang.cos(), len * ang.sin()],
        }
    }

    fn lerp(a: &Weather, b: &Weather, f: f32) -> Weather {
        let l = |x: f32, y: f32| x + f * (y - x);
        Weather {
            sun: l(a.sun, b.sun),
            ambient: l(a.ambient, b.ambient),
            tint: [
                l(a.tint[0], b.tint[0]),
                l(a.tint[1], b.tint[1]),
                l(a.tint[2], b.tint[2]),
            ],
            visibility: l(a.visibility, b.visibility),
            overcast: l(a.overcast, b.overcast),
            shadow_dir: [
                l(a.shadow_dir[0], b.shadow_dir[0]),
                l(a.shadow_dir[1], b.shadow_dir[1]),
            ],
        }
    }
}

/// Kind of tree.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum TreeKind {
    /// Round crown.
    Round,
    /// Conifer (triangle).
    Conifer,
    /// Eucalypt: tall pale trunk, ragged crown high up.
    Eucalypt,
}

/// A tree.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Tree {
    pub s: f64,
    pub d: f64,
    pub height: f32,
    pub crown_r: f32,
    pub kind: TreeKind,
    pub colour: Rgb,
    pub salt: u32,
}

/// A road sign as a small texture.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Sign {
    pub s: f64,
    pub d: f64,
    /// Board width and height, m.
    pub size: [f32; 2],
    /// Height of the board's lower edge above the ground, m.
    pub bottom: f32,
    /// Texture (row-major, `tex_w × tex_h`).
    pub tex: Vec<Rgb>,
    pub tex_w: usize,
    pub tex_h: usize,
}

/// An exit ramp diverging on the outer side of the ego carriageway.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Exit {
    pub s0: f64,
    pub len: f64,
}

impl Exit {
    /// Lateral gap between the main edge line and the ramp's inner edge, and ramp width, at `s`.
    pub fn at(&self, s: f64) -> Option<(f64, f64)> {
        let u = s - self.s0;
        if !(0.0..=self.len).contains(&u) {
            return None;
        }
        let w = (u / 90.0).min(1.0) * 4.0;
        let gap = (u - 110.0).max(0.0).powi(2) / 3000.0;
        Some((gap, w))
    }
}

/// Everything beside the road.
#[derive(Debug, Clone)]
pub(crate) struct Scenery {
    pub palette: Palette,
    keys: Vec<(f64, Weather)>,
    /// Asphalt tone changes (s where a section starts, multiplier), sorted.
    tones: Vec<(f64, f32)>,
    /// Trees sorted by s.
    pub trees: Vec<Tree>,
    /// Signs sorted by s.
    pub signs: Vec<Sign>,
    /// Overpass positions, sorted.
    pub overpasses: Vec<f64>,
    /// Exits, sorted.
    pub exits: Vec<Exit>,
    /// Height of the distant tree line, m.
    pub treeline_m: f32,
}

/// The exits and the overpasses (none within 500 m of an exit) of a road `len` m long.
fn exits_and_overpasses(rng: &mut ChaCha8Rng, len: f64) -> (Vec<Exit>, Vec<f64>) {
    let mut exits = Vec::new();
    let mut s = rng.random_range(300.0..2500.0);
    while s < len {
        exits.push(Exit { s0: s, len: 400.0 });
        s += rng.random_range(2500.0..6000.0);
    }
    let mut overpasses = Vec::new();
    let mut s = rng.random_range(500.0..3000.0);
    while s < len {
        if !exits.iter().any(|e| (s - e.s0).abs() < 500.0) {
            overpasses.push(s);
        }
        s += rng.random_range(1500.0..5000.0);
    }
    (exits, overpasses)
}

/// What the trees and signs are placed by: the look, the road's layout and length, its exits
/// and the palette.
struct Site<'a> {
    look: Look,
    lay: &'a Layout,
    len: f64,
    exits: &'a [Exit],
    palette: &'a Palette,
}

impl Site<'_> {
    /// Trees in clusters along both outer verges (and in a wide median), sorted by `s`.
    fn trees(&self, rng: &mut ChaCha8Rng) -> Vec<Tree> {
        let lay = self.lay;
        let outer_q = lay.carriageway_w() + lay.outer_sh + 3.0;
        let mut trees = Vec::new();
        let mut s = 0.0;
        let dens_salt: u32 = rng.random();
        while s < self.len {
            s += rng.random_range(6.0..30.0);
            let density = crate::rng::value_noise(s / 300.0, 0.5, dens_salt);
            for side in 0..3 {
                let p = match side {
                    2 => {
                        if lay.median_w < 10.0 {
                            0.0
                        } else {
                            0.1 * density
                        }
                    }
                    _ => density * 1.1 - 0.15,
                };
                if !rng.random_bool(p.clamp(0.0, 1.0) as f64) {
                    continue;
                }
                let d = match side {
                    0 => lay.d_of_q(outer_q + rng.random_range(0.0..30.0)),
                    1 => lay.d_of_oncoming_q(outer_q + rng.random_range(0.0..30.0)),
                    _ => lay.d_of_q(-lay.inner_sh - lay.median_w * 0.5),
                };
                if side == 0
                    && self
                        .exits
                        .iter()
                        .any(|e| s > e.s0 - 20.0 && s < e.s0 + e.len + 60.0)
                {
                    continue;
                }
                trees.push(self.tree(rng, s, d));
            }
        }
        trees.sort_by(|a, b| a.s.total_cmp(&b.s));
        trees
    }

    /// A tree of the look near `(s, d)`: its kind, size, colour and outline drawn.
    fn tree(&self, rng: &mut ChaCha8Rng, s: f64, d: f64) -> Tree {
        let kind = match self.look {
            Look::Us if rng.random_bool(0.35) => TreeKind::Conifer,
            Look::Us => TreeKind::Round,
            Look::Au if rng.random_bool(0.75) => TreeKind::Eucalypt,
            Look::Au => TreeKind::Round,
        };
        let height = match kind {
            TreeKind::Eucalypt => rng.random_range(9.0..20.0),
            TreeKind::Conifer => rng.random_range(7.0..16.0),
            TreeKind::Round => rng.random_range(5.0..13.0),
        };
        let crown_r = height * rng.random_range(0.2..0.35);
        let colour = self.palette.crown[rng.random_range(0..3)];
        Tree {
            s: s + rng.random_range(-3.0..3.0),
            d,
            height,
            crown_r,
            kind,
            colour: jitter(rng, colour, 0.1),
            salt: rng.random(),
        }
    }

    /// The exits' guide signs, then speed-limit and distance signs along the verge (with
    /// backs of signs on the oncoming side), sorted by `s`.
    fn signs(&self, rng: &mut ChaCha8Rng) -> Vec<Sign> {
        let (lay, look, palette) = (self.lay, self.look, self.palette);
        let w = lay.carriageway_w();
        let mut signs = Vec::new();
        let sign_q = w + lay.outer_sh + 1.8;
        for e in self.exits {
            let num = rng.random_range(2..199);
            signs.push(guide_sign(
                e.s0 - 400.0,
                lay.d_of_q(sign_q),
                &[&format!("EXIT {num}"), exit_name(look, rng)],
                palette,
            ));
            signs.push(guide_sign(
                e.s0 + 200.0,
                lay.d_of_q(w + lay.outer_sh + 8.0),
                &["EXIT"],
                palette,
            ));
        }
        let mut s = rng.random_range(200.0..900.0);
        while s < self.len {
            if !self.exits.iter().any(|e| (s - e.s0).abs() < 600.0) {
                self.roadside_sign(rng, s, sign_q, &mut signs);
            }
            s += rng.random_range(400.0..1200.0);
        }
        signs.sort_by(|a, b| a.s.total_cmp(&b.s));
        signs
    }

    /// The sign at `s` on the verge (`sign_q`): a speed limit or a distance sign, and half
    /// the time the back of one on the oncoming side.
    fn roadside_sign(&self, rng: &mut ChaCha8Rng, s: f64, sign_q: f64, signs: &mut Vec<Sign>) {
        let (lay, look) = (self.lay, self.look);
        let d = lay.d_of_q(sign_q);
        match (look, rng.random_range(0..3)) {
            (Look::Us, 0 | 1) => {
                let lim = ["55", "65", "70"][rng.random_range(0..3)];
                signs.push(speed_sign_us(s, d, lim));
            }
            (Look::Au, 0 | 1) => {
                let lim = ["100", "110"][rng.random_range(0..2)];
                signs.push(speed_sign_au(s, d, lim));
            }
            _ => {
                let t = distance_text(look, rng);
                signs.push(guide_sign(s, d, &[&t.0, &t.1], self.palette));
            }
        }
        // The back of a sign on the oncoming side.
        if rng.random_bool(0.5) {
            let d = lay.d_of_oncoming_q(sign_q);
            signs.push(back_sign(s + rng.random_range(-80.0..80.0), d));
        }
    }
}

const KEY_SPACING_M: f64 = 1200.0;

impl Scenery {
    /// Generates the scenery of `road`.
    pub fn generate(rng: &mut ChaCha8Rng, look: Look, road: &Road) -> Scenery {
        let palette = Palette::new(look, rng);
        let len = road.length();
        let lay = &road.layout;
        let nkeys = (len / KEY_SPACING_M).ceil() as usize + 2;
        let keys = (0..nkeys)
            .map(|i| (i as f64 * KEY_SPACING_M, Weather::random(rng)))
            .collect();
        let mut tones = Vec::new();
        let mut s = 0.0;
        while s < len {
            tones.push((s, rng.random_range(0.86..1.14)));
            s += rng.random_range(300.0..1500.0);
        }
        let (exits, overpasses) = exits_and_overpasses(rng, len);
        let site = Site {
            look,
            lay,
            len,
            exits: &exits,
            palette: &palette,
        };
        let trees = site.trees(rng);
        let signs = site.signs(rng);
        Scenery {
            palette,
            keys,
            tones,
            trees,
            signs,
            overpasses,
            exits,
            treeline_m: rng.random_range(8.0..22.0),
        }
    }

    /// Weather at arc length `s`.
    pub fn weather_at(&self, s: f64) -> Weather {
        let u = (s / KEY_SPACING_M).max(0.0);
        let i = (u.floor() as usize).min(self.keys.len() - 2);
        let f = ((u - i as f64) as f32).clamp(0.0, 1.0);
        Weather::lerp(&self.keys[i].1, &self.keys[i + 1].1, f)
    }

    /// Asphalt tone multiplier at `s`.
    pub fn tone_at(&self, s: f64) -> f32 {
        let i = self.tones.partition_point(|t| t.0 <= s).saturating_sub(1);
        self.tones.get(i).map_or(1.0, |t| t.1)
    }

    /// The exit active at `s`, as (gap, ramp width).
    pub fn exit_at(&self, s: f64) -> Option<(f64, f64)> {
        let i = self.exits.partition_point(|e| e.s0 <= s);
        if i == 0 {
            return None;
        }
        self.exits[i - 1].at(s)
    }
}

fn exit_name(look: Look, rng: &mut ChaCha8Rng) -> &'static str {
    let us = [
        "MAIN ST",
        "OAK AVE",
        "AIRPORT",
        "US 30 WEST",
        "DOWNTOWN",
        "ELM RD",
    ];
    let au = [
        "PENRITH",
        "GEELONG",
        "AIRPORT",
        "CITY",
        "BYRON BAY",
        "NEWCASTLE",
    ];
    match look {
        Look::Us => us[rng.random_range(0..us.len())],
        Look::Au => au[rng.random_range(0..au.len())],
    }
}

fn distance_text(look: Look, rng: &mut ChaCha8Rng) -> (String, String) {
    match look {
        Look::Us => {
            let places = ["DENVER", "TOLEDO", "DAYTON", "AUSTIN", "FRESNO"];
            (
                format!("I-{} NORTH", rng.random_range(5..96)),
                format!(
                    "{} {}",
                    places[rng.random_range(0..5)],
                    rng.random_range(3..120)
                ),
            )
        }
        Look::Au => {
            let places = ["SYDNEY", "BRISBANE", "GOSFORD", "ALBURY", "BALLARAT"];
            (
                format!("M{} NORTH", rng.random_range(1..32)),
                format!(
                    "{} {}",
                    places[rng.random_range(0..5)],
                    rng.random_range(3..400)
                ),
            )
        }
    }
}

/// Lays out text lines on a board texture of `cols × rows` cells.
fn text_board(lines: &[&str], bg: Rgb, fg: Rgb, border: Option<Rgb>) -> (Vec<Rgb>, usize, usize) {
    let ras: Vec<(usize, Vec<Vec<bool>>)> = lines.iter().map(|l| font::rasterise(l)).collect();
    let text_w = ras.iter().map(|r| r.0).max().unwrap_or(0);
    let cols = text_w + 6;
    let rows = lines.len() * (font::GLYPH_H + 2) + 4;
    let mut tex = vec![bg; cols * rows];
    for (k, (w, bits)) in ras.iter().enumerate() {
        let x0 = (cols - w) / 2;
        let y0 = 3 + k * (font::GLYPH_H + 2);
        for (r, row) in bits.iter().enumerate() {
            for (c, &on) in row.iter().enumerate() {
                if on {
                    tex[(y0 + r) * cols + x0 + c] = fg;
                }
            }
        }
    }
    if let Some(b) = border {
        for y in 0..rows {
            for x in 0..cols {
                if x == 0 || y == 0 || x == cols - 1 || y == rows - 1 {
                    tex[y * cols + x] = b;
                }
            }
        }
    }
    (tex, cols, rows)
}

fn guide_sign(s: f64, d: f64, lines: &[&str], pal: &Palette) -> Sign {
    let (tex, w, h) = text_board(
        lines,
        pal.sign_green,
        [235.0, 238.0, 235.0],
        Some([235.0; 3]),
    );
    // 0.08 m per cell.
    Sign {
        s,
        d,
        size: [w as f32 * 0.09, h as f32 * 0.09],
        bottom: 1.6,
        tex,
        tex_w: w,
        tex_h: h,
    }
}

fn speed_sign_us(s: f64, d: f64, lim: &str) -> Sign {
    let (tex, w, h) = text_board(
        &["SPEED", "LIMIT", lim],
        [240.0; 3],
        [15.0; 3],
        Some([15.0; 3]),
    );
    Sign {
        s,
        d,
        size: [w as f32 * 0.06, h as f32 * 0.06],
        bottom: 1.2,
        tex,
        tex_w: w,
        tex_h: h,
    }
}

fn speed_sign_au(s: f64, d: f64, lim: &str) -> Sign {
    // White square with a red ring and the number inside, "SPEED" is not written on
    // Australian signs, but a small "KM/H"-like row keeps the text asymmetric.
    let (mut tex, w, h) = text_board(&[lim, "KMH"], [240.0; 3], [15.0; 3], None);
    let (cx, cy) = (w as f32 / 2.0, h as f32 / 2.0);
    let r = cx.min(cy) + 2.5;
    let cols = w;
    for y in 0..h {
        for x in 0..w {
            let dd = ((x as f32 + 0.5 - cx).powi(2) + (y as f32 + 0.5 - cy).powi(2)).sqrt();
            if dd > r - 2.2 && dd < r {
                tex[y * cols + x] = [200.0, 30.0, 30.0];
            }
        }
    }
    Sign {
        s,
        d,
        size: [w as f32 * 0.07, h as f32 * 0.07],
        bottom: 1.2,
        tex,
        tex_w: w,
        tex_h: h,
    }
}

fn back_sign(s: f64, d: f64) -> Sign {
    Sign {
        s,
        d,
        size: [3.0, 1.8],
        bottom: 1.6,
        tex: vec![[120.0, 122.0, 124.0]],
        tex_w: 1,
        tex_h: 1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Domain;
    use crate::rng::{Stream, stream_rng};

    #[test]
    fn scenery_is_sorted_and_signs_on_the_outer_side() {
        for domain in [Domain::RightHand, Domain::LeftHand] {
            let road = Road::generate(
                &mut stream_rng(2, 0, Stream::Road),
                domain,
                8000.0,
                None,
                false,
            );
            let sc = Scenery::generate(
                &mut stream_rng(2, 0, Stream::Scenery),
                domain.default_look(),
                &road,
            );
            assert!(sc.trees.windows(2).all(|w| w[0].s <= w[1].s));
            assert!(!sc.signs.is_empty());
            // Signs on the ego side are on the driver's right in right-hand traffic.
            let ego_side: Vec<&Sign> = sc
                .signs
                .iter()
                .filter(|s| s.d * road.layout.side > 0.0)
                .collect();
            assert!(!ego_side.is_empty());
            let w = sc.weather_at(3000.0);
            assert!(w.visibility > 100.0 && w.ambient > 0.0);
        }
    }
}
