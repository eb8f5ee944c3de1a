//! The road region of interest: a simple polygon in fractions of the image size, and its
//! pixel mask.
//!
//! The paper restricts the attention analysis to the road ("excluding irrelevant areas such as
//! the sky, trees, and surrounding objects", Sec. IV.B, Fig. 4); here the same polygon also
//! restricts the lane search.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::{LanesError, Result};

/// A binary mask over a `width`×`height` grid, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask {
    width: u32,
    height: u32,
    data: Vec<bool>,
}

impl Mask {
    /// A mask with every pixel set to `value`.
    pub fn filled(width: u32, height: u32, value: bool) -> Self {
        Self {
            width,
            height,
            data: vec![value; width as usize * height as usize],
        }
    }

    /// A mask with pixel `(x, y)` set to `f(x, y)`.
    pub fn from_fn(width: u32, height: u32, mut f: impl FnMut(u32, u32) -> bool) -> Self {
        let mut data = Vec::with_capacity(width as usize * height as usize);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        Self {
            width,
            height,
            data,
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Row-major values, `width * height` of them.
    pub fn as_slice(&self) -> &[bool] {
        &self.data
    }

    /// The value at column `x`, row `y`; `false` outside the grid.
    pub fn get(&self, x: u32, y: u32) -> bool {
        x < self.width && y < self.height && self.data[(y * self.width + x) as usize]
    }

    /// Pixels set.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }

    /// Pixels set in both masks (panics only if the sizes differ, a programming error: all
    /// masks of one frame come from the same grid).
    pub fn and(&self, other: &Mask) -> Mask {
        assert_eq!(
            (self.width, self.height),
            (other.width, other.height),
            "masks of different sizes"
        );
        Mask {
            width: self.width,
            height: self.height,
            data: self
                .data
                .iter()
                .zip(&other.data)
                .map(|(a, b)| *a && *b)
                .collect(),
        }
    }

    /// The mask as a grey image, 255 where set.
    pub fn to_image(&self) -> image::GrayImage {
        image::GrayImage::from_fn(self.width, self.height, |x, y| {
            image::Luma([if self.get(x, y) { 255 } else { 0 }])
        })
    }
}

/// A road region of interest: a simple (non-self-intersecting) polygon whose vertices are
/// fractions of the image width (x, 0 = left border, 1 = right border) and height (y, 0 = top,
/// 1 = bottom), so one ROI fits any image size.
///
/// Built only through [`Roi::new`] (or deserialisation, or [`FromStr`]), which validate it. In
/// TOML: `roi = { vertices = [[0.0, 1.0], [0.0, 0.6], ...] }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RoiSpec", into = "RoiSpec")]
pub struct Roi {
    vertices: Vec<[f32; 2]>,
}

/// The serialised form of [`Roi`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RoiSpec {
    vertices: Vec<[f32; 2]>,
}

impl TryFrom<RoiSpec> for Roi {
    type Error = LanesError;
    fn try_from(s: RoiSpec) -> Result<Self> {
        Roi::new(s.vertices)
    }
}

impl From<Roi> for RoiSpec {
    fn from(r: Roi) -> Self {
        RoiSpec {
            vertices: r.vertices,
        }
    }
}

impl Default for Roi {
    /// The road area of the prepared 200×66 frame: a trapezoid from the full image width at
    /// 60 % of the height up to 40–60 % of the width at 8 % of the height (just below the
    /// vanishing point), standing on the full-width band below it (vertices
    /// `(0,1) (0,0.6) (0.4,0.08) (0.6,0.08) (1,0.6) (1,1)`). The band is needed because the
    /// ego lane's lines leave the prepared frame through its side borders (at 60–90 % of the
    /// height on the simulator's 62° camera).
    fn default() -> Self {
        Roi {
            vertices: vec![
                [0.0, 1.0],
                [0.0, 0.6],
                [0.4, 0.08],
                [0.6, 0.08],
                [1.0, 0.6],
                [1.0, 1.0],
            ],
        }
    }
}

impl Roi {
    /// A validated ROI: at least three vertices, each a finite fraction in `[0, 1]`, no two
    /// equal, no two non-adjacent edges touching, non-zero area. Errors name the vertex (or
    /// edges) and the value.
    pub fn new(vertices: Vec<[f32; 2]>) -> Result<Self> {
        let n = vertices.len();
        if n < 3 {
            return Err(LanesError::RoiTooFewVertices { count: n });
        }
        for (index, &[x, y]) in vertices.iter().enumerate() {
            let ok = |v: f32| v.is_finite() && (0.0..=1.0).contains(&v);
            if !(ok(x) && ok(y)) {
                return Err(LanesError::RoiVertexOutside { index, x, y });
            }
        }
        for i in 0..n {
            for j in i + 1..n {
                if vertices[i] == vertices[j] {
                    return Err(LanesError::RoiDuplicateVertex {
                        first: i,
                        second: j,
                        x: vertices[i][0],
                        y: vertices[i][1],
                    });
                }
            }
        }
        for a in 0..n {
            for b in a + 1..n {
                // Adjacent edges share a vertex; they are allowed to meet there.
                if b == a + 1 || (a == 0 && b == n - 1) {
                    continue;
                }
                let (p1, p2) = (vertices[a], vertices[(a + 1) % n]);
                let (q1, q2) = (vertices[b], vertices[(b + 1) % n]);
                if segments_touch(p1, p2, q1, q2) {
                    return Err(LanesError::RoiSelfIntersecting {
                        a,
                        a_next: (a + 1) % n,
                        b,
                        b_next: (b + 1) % n,
                    });
                }
            }
        }
        // Collinear overlap of adjacent edges (a spike doubling back).
        for a in 0..n {
            let (p0, p1, p2) = (vertices[a], vertices[(a + 1) % n], vertices[(a + 2) % n]);
            let d1 = [p1[0] - p0[0], p1[1] - p0[1]];
            let d2 = [p2[0] - p1[0], p2[1] - p1[1]];
            let cross = d1[0] * d2[1] - d1[1] * d2[0];
            let dot = d1[0] * d2[0] + d1[1] * d2[1];
            if cross.abs() < 1e-9 && dot < 0.0 {
                return Err(LanesError::RoiSelfIntersecting {
                    a,
                    a_next: (a + 1) % n,
                    b: (a + 1) % n,
                    b_next: (a + 2) % n,
                });
            }
        }
        let area2: f64 = (0..n)
            .map(|i| {
                let [x0, y0] = vertices[i];
                let [x1, y1] = vertices[(i + 1) % n];
                x0 as f64 * y1 as f64 - x1 as f64 * y0 as f64
            })
            .sum();
        if area2.abs() < 1e-9 {
            return Err(LanesError::RoiZeroArea { count: n });
        }
        Ok(Roi { vertices })
    }

    /// The vertices, fractions of width and height.
    pub fn vertices(&self) -> &[[f32; 2]] {
        &self.vertices
    }

    /// The vertices in continuous pixel coordinates of a `width`×`height` image.
    pub fn pixels(&self, width: u32, height: u32) -> Vec<[f32; 2]> {
        self.vertices
            .iter()
            .map(|&[x, y]| [x * width as f32, y * height as f32])
            .collect()
    }

    /// The ROI mask of a `width`×`height` image: pixel `(x, y)` is set when its centre
    /// `(x + 0.5, y + 0.5)` lies inside the polygon (even-odd rule; a centre exactly on the
    /// boundary counts as inside for left/top edges only, so shared edges never count twice).
    pub fn mask(&self, width: u32, height: u32) -> Mask {
        let poly = self.pixels(width, height);
        let n = poly.len();
        let mut m = Mask::filled(width, height, false);
        let mut xs: Vec<f32> = Vec::with_capacity(n);
        for y in 0..height {
            let cy = y as f32 + 0.5;
            xs.clear();
            for i in 0..n {
                let [x0, y0] = poly[i];
                let [x1, y1] = poly[(i + 1) % n];
                // Half-open rule: the edge covers rows with min(y) <= cy < max(y).
                if (y0 <= cy) != (y1 <= cy) {
                    xs.push(x0 + (cy - y0) / (y1 - y0) * (x1 - x0));
                }
            }
            xs.sort_by(f32::total_cmp);
            for pair in xs.chunks_exact(2) {
                let (a, b) = (pair[0], pair[1]);
                for x in 0..width {
                    let cx = x as f32 + 0.5;
                    if cx >= a && cx < b {
                        m.data[(y * width + x) as usize] = true;
                    }
                }
            }
        }
        m
    }

    /// Whether the continuous pixel point `(x, y)` of a `width`×`height` image is inside.
    pub fn contains_px(&self, width: u32, height: u32, x: f32, y: f32) -> bool {
        polygon_contains(&self.pixels(width, height), x, y)
    }

    /// The topmost and bottommost y of the polygon, in pixels of an image `height` rows high.
    pub fn y_range_px(&self, height: u32) -> (f32, f32) {
        let ys = self.vertices.iter().map(|v| v[1] * height as f32);
        let top = ys.clone().fold(f32::INFINITY, f32::min);
        let bottom = ys.fold(f32::NEG_INFINITY, f32::max);
        (top, bottom)
    }
}

impl FromStr for Roi {
    type Err = LanesError;
    /// Parses `x,y;x,y;...` (fractions), e.g. `0,1;0.4,0.1;0.6,0.1;1,1`, then validates.
    fn from_str(s: &str) -> Result<Self> {
        let vertices = s
            .split(';')
            .map(str::trim)
            .filter(|p| !p.is_empty())
            .enumerate()
            .map(|(index, p)| {
                let mut it = p.split(',').map(|v| v.trim().parse::<f32>());
                match (it.next(), it.next(), it.next()) {
                    (Some(Ok(x)), Some(Ok(y)), None) => Ok([x, y]),
                    _ => Err(LanesError::RoiParse {
                        index,
                        text: p.to_string(),
                    }),
                }
            })
            .collect::<Result<Vec<_>>>()?;
        Roi::new(vertices)
    }
}

impl fmt::Display for Roi {
    /// The `x,y;x,y;...` form that [`FromStr`] reads.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> = self
            .vertices
            .iter()
            .map(|[x, y]| format!("{x},{y}"))
            .collect();
        f.write_str(&parts.join(";"))
    }
}

/// Whether closed segments `p1p2` and `q1q2` share any point.
/// Whether the point `(x, y)` is inside the polygon `poly` (pixel vertices; even-odd rule).
pub(crate) fn polygon_contains(poly: &[[f32; 2]], x: f32, y: f32) -> bool {
    let n = poly.len();
    let mut inside = false;
    for i in 0..n {
        let [x0, y0] = poly[i];
        let [x1, y1] = poly[(i + 1) % n];
        if (y0 <= y) != (y1 <= y) && x < x0 + (y - y0) / (y1 - y0) * (x1 - x0) {
            inside = !inside;
        }
    }
    inside
}

fn segments_touch(p1: [f32; 2], p2: [f32; 2], q1: [f32; 2], q2: [f32; 2]) -> bool {
    let orient = |a: [f32; 2], b: [f32; 2], c: [f32; 2]| -> f64 {
        let v = (b[0] as f64 - a[0] as f64) * (c[1] as f64 - a[1] as f64)
            - (b[1] as f64 - a[1] as f64) * (c[0] as f64 - a[0] as f64);
        if v.abs() < 1e-12 { 0.0 } else { v.signum() }
    };
    let on_seg = |a: [f32; 2], b: [f32; 2], c: [f32; 2]| {
        c[0] >= a[0].min(b[0])
            && c[0] <= a[0].max(b[0])
            && c[1] >= a[1].min(b[1])
            && c[1] <= a[1].max(b[1])
    };
    let (o1, o2, o3, o4) = (
        orient(p1, p2, q1),
        orient(p1, p2, q2),
        orient(q1, q2, p1),
        orient(q1, q2, p2),
    );
    if o1 != o2 && o3 != o4 && o1 * o2 <= 0.0 && o3 * o4 <= 0.0 && (o1 != 0.0 || o2 != 0.0) {
        return true;
    }
    (o1 == 0.0 && on_seg(p1, p2, q1))
        || (o2 == 0.0 && on_seg(p1, p2, q2))
        || (o3 == 0.0 && on_seg(q1, q2, p1))
        || (o4 == 0.0 && on_seg(q1, q2, p2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_roi_is_valid_and_masks_the_road() {
        let r = Roi::default();
        assert!(Roi::new(r.vertices().to_vec()).is_ok());
        let m = r.mask(200, 66);
        assert!(m.get(100, 65) && m.get(0, 65) && m.get(199, 65));
        assert!(m.get(100, 10) && !m.get(5, 10) && !m.get(100, 2));
        // Every masked pixel's centre is inside by the point test too.
        for y in 0..66 {
            for x in 0..200 {
                assert_eq!(
                    m.get(x, y),
                    r.contains_px(200, 66, x as f32 + 0.5, y as f32 + 0.5),
                    "({x},{y})"
                );
            }
        }
    }

    #[test]
    fn full_image_square_masks_every_pixel() {
        let r: Roi = "0,0;1,0;1,1;0,1".parse().unwrap();
        assert_eq!(r.mask(7, 5).count(), 35);
        let half: Roi = "0,0;0.5,0;0.5,1;0,1".parse().unwrap();
        assert_eq!(half.mask(8, 4).count(), 16);
    }

    #[test]
    fn errors_name_the_vertex_and_value() {
        let e = Roi::new(vec![[0.0, 1.0], [0.5, 1.5], [1.0, 1.0]]).unwrap_err();
        let s = e.to_string();
        assert!(s.contains("vertex 1") && s.contains("1.5"), "{s}");
        let e = Roi::new(vec![[0.0, 1.0], [0.5, 0.5]]).unwrap_err();
        assert!(e.to_string().contains("at least 3"), "{e}");
        assert!(matches!(
            Roi::new(vec![]),
            Err(LanesError::RoiTooFewVertices { count: 0 })
        ));
        let e = Roi::new(vec![[0.0, 0.0], [f32::NAN, 0.5], [1.0, 1.0]]).unwrap_err();
        assert!(e.to_string().contains("vertex 1"), "{e}");
        // A bow tie.
        let e = "0,0;1,1;1,0;0,1".parse::<Roi>().unwrap_err();
        assert!(
            matches!(e, LanesError::RoiSelfIntersecting { a: 0, b: 2, .. }),
            "{e}"
        );
        assert!(e.to_string().contains("self-intersecting"), "{e}");
        let e = "0,0;0.5,0.5;1,1".parse::<Roi>().unwrap_err();
        assert!(
            matches!(
                e,
                LanesError::RoiZeroArea { .. } | LanesError::RoiSelfIntersecting { .. }
            ),
            "{e}"
        );
        let e = "0,0;1,x;1,1".parse::<Roi>().unwrap_err();
        assert!(
            e.to_string().contains("vertex 1") && e.to_string().contains("1,x"),
            "{e}"
        );
        let e = "0,0;1,0;0,0;0,1".parse::<Roi>().unwrap_err();
        assert!(
            matches!(
                e,
                LanesError::RoiDuplicateVertex {
                    first: 0,
                    second: 2,
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn roi_round_trips_through_toml_and_string_and_rejects_bad_toml() {
        #[derive(Serialize, Deserialize, PartialEq, Debug)]
        struct Cfg {
            roi: Roi,
        }
        let c = Cfg {
            roi: Roi::default(),
        };
        let t = toml::to_string(&c).unwrap();
        assert_eq!(toml::from_str::<Cfg>(&t).unwrap(), c);
        assert_eq!(c.roi.to_string().parse::<Roi>().unwrap(), c.roi);
        let e = toml::from_str::<Cfg>("roi = { vertices = [[0.0, 0.0], [2.0, 0.0], [1.0, 1.0]] }")
            .unwrap_err();
        assert!(e.to_string().contains("vertex 1"), "{e}");
    }
}
