//! Left / Center / Right region masks between the ego lane's lines, and the share of a
//! saliency map in each (the paper's "saliency spread", Sec. IV.B, Figs. 3, 4 and 8).
//!
//! Row by row, at pixel centres `(x + 0.5, y + 0.5)`: **Left** from the left border to the
//! left line (`x + 0.5 < x_left(y + 0.5)`), **Center** between the lines (inclusive), **Right**
//! from the right line to the right border (`x + 0.5 > x_right(y + 0.5)`). In a row where the
//! lines cross (left line right of the right line, possible above their meeting point) Center
//! is empty and the row splits at the lines' mean column. "With ROI" intersects the three with
//! the ROI mask.

use serde::{Deserialize, Serialize};

use crate::detect::EgoLanes;
use crate::error::{LanesError, Result};
use crate::line::LaneLine;
use crate::roi::{Mask, Roi};

/// One of the three regions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Region {
    /// Left border to left line.
    Left,
    /// Between the lines.
    Center,
    /// Right line to right border.
    Right,
}

/// The three region masks of one frame (disjoint; without ROI they cover the image).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RegionMasks {
    /// Left region.
    pub left: Mask,
    /// Center region.
    pub center: Mask,
    /// Right region.
    pub right: Mask,
}

impl RegionMasks {
    /// The regions of a `width`×`height` image cut by lines `left` and `right` (module docs).
    pub fn from_lines(width: u32, height: u32, left: &LaneLine, right: &LaneLine) -> Self {
        let mut labels = Vec::with_capacity(width as usize * height as usize);
        for y in 0..height {
            let cy = y as f32 + 0.5;
            let (xl, xr) = (left.x_at(cy), right.x_at(cy));
            let crossed = xl > xr;
            let m = 0.5 * (xl + xr);
            for x in 0..width {
                let cx = x as f32 + 0.5;
                labels.push(if crossed {
                    if cx < m { Region::Left } else { Region::Right }
                } else if cx < xl {
                    Region::Left
                } else if cx <= xr {
                    Region::Center
                } else {
                    Region::Right
                });
            }
        }
        let mask = |r: Region| {
            let mut i = 0;
            Mask::from_fn(width, height, |_, _| {
                i += 1;
                labels[i - 1] == r
            })
        };
        RegionMasks {
            left: mask(Region::Left),
            center: mask(Region::Center),
            right: mask(Region::Right),
        }
    }

    /// The regions of a frame's [`EgoLanes`]; an error names a missing side.
    pub fn from_lanes(width: u32, height: u32, lanes: &EgoLanes) -> Result<Self> {
        let l = lanes
            .left
            .line
            .ok_or(LanesError::MissingLine { side: "left" })?;
        let r = lanes
            .right
            .line
            .ok_or(LanesError::MissingLine { side: "right" })?;
        Ok(Self::from_lines(width, height, &l, &r))
    }

    /// The three masks intersected with `roi`.
    pub fn with_roi(&self, roi: &Mask) -> Self {
        RegionMasks {
            left: self.left.and(roi),
            center: self.center.and(roi),
            right: self.right.and(roi),
        }
    }

    /// The region of pixel `(x, y)`, if any.
    pub fn region_at(&self, x: u32, y: u32) -> Option<Region> {
        if self.left.get(x, y) {
            Some(Region::Left)
        } else if self.center.get(x, y) {
            Some(Region::Center)
        } else if self.right.get(x, y) {
            Some(Region::Right)
        } else {
            None
        }
    }

    /// Width of the grid.
    pub fn width(&self) -> u32 {
        self.left.width()
    }

    /// Height of the grid.
    pub fn height(&self) -> u32 {
        self.left.height()
    }

    /// Shares of `map` in the three regions; see [`region_shares`].
    pub fn shares(&self, map: &[f32]) -> Result<RegionShares> {
        shares_impl(map, self, "in the regions")
    }
}

/// Region masks of one frame without and with the ROI.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameRegions {
    /// Whole image.
    pub without_roi: RegionMasks,
    /// Cut to the ROI.
    pub with_roi: RegionMasks,
}

impl FrameRegions {
    /// Both sets of regions for a `width`×`height` frame.
    pub fn new(width: u32, height: u32, lanes: &EgoLanes, roi: &Roi) -> Result<Self> {
        let without_roi = RegionMasks::from_lanes(width, height, lanes)?;
        let with_roi = without_roi.with_roi(&roi.mask(width, height));
        Ok(Self {
            without_roi,
            with_roi,
        })
    }

    /// Shares of `map` without and with the ROI (each may fail on its own, e.g. a map with mass
    /// only outside the ROI).
    pub fn shares(&self, map: &[f32]) -> (Result<RegionShares>, Result<RegionShares>) {
        (
            shares_impl(map, &self.without_roi, "without ROI"),
            shares_impl(map, &self.with_roi, "with ROI"),
        )
    }
}

/// Percentages of saliency in the three regions (sum 100).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RegionShares {
    /// Left, %.
    pub left: f64,
    /// Center, %.
    pub center: f64,
    /// Right, %.
    pub right: f64,
}

impl RegionShares {
    /// The share of `r`, %.
    pub fn get(&self, r: Region) -> f64 {
        match r {
            Region::Left => self.left,
            Region::Center => self.center,
            Region::Right => self.right,
        }
    }

    /// The shares of the mirrored image (left and right swap).
    pub fn mirrored(&self) -> Self {
        RegionShares {
            left: self.right,
            center: self.center,
            right: self.left,
        }
    }
}

/// Shares (%) of the saliency map `map` (row-major, `height × width` values, non-negative,
/// e.g. |IG attributions| summed over channels) in the regions of `masks`, summing to 100.
///
/// Only pixels inside one of the three masks count, so with ROI-cut masks the shares are of
/// the saliency inside the ROI. Errors, never NaN: [`LanesError::BufferSize`] for a map of
/// the wrong length, [`LanesError::BadSaliency`] for a negative or non-finite value (naming
/// it), [`LanesError::NoSaliency`] when the map sums to 0 over the region pixels (an all-zero
/// map, or empty masks).
pub fn region_shares(map: &[f32], masks: &RegionMasks) -> Result<RegionShares> {
    shares_impl(map, masks, "in the regions")
}

fn shares_impl(map: &[f32], masks: &RegionMasks, which: &'static str) -> Result<RegionShares> {
    let (w, h) = (masks.width(), masks.height());
    let n = w as usize * h as usize;
    if map.len() != n {
        return Err(LanesError::BufferSize {
            what: "saliency map",
            width: w,
            height: h,
            expected: n,
            got: map.len(),
        });
    }
    let mut sums = [0.0f64; 3];
    let mut pixels = 0;
    let (l, c, r) = (
        masks.left.as_slice(),
        masks.center.as_slice(),
        masks.right.as_slice(),
    );
    for (i, &v) in map.iter().enumerate() {
        if !(v.is_finite() && v >= 0.0) {
            return Err(LanesError::BadSaliency {
                index: i,
                row: i / w as usize,
                col: i % w as usize,
                value: v,
            });
        }
        let k = if l[i] {
            0
        } else if c[i] {
            1
        } else if r[i] {
            2
        } else {
            continue;
        };
        sums[k] += v as f64;
        pixels += 1;
    }
    let total: f64 = sums.iter().sum();
    if total <= 0.0 {
        return Err(LanesError::NoSaliency {
            which,
            total,
            pixels,
        });
    }
    Ok(RegionShares {
        left: 100.0 * sums[0] / total,
        center: 100.0 * sums[1] / total,
        right: 100.0 * sums[2] / total,
    })
}

/// Mean and standard deviation of region shares over images.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ShareStats {
    /// Images aggregated.
    pub count: usize,
    /// Mean share per region, % (the means sum to 100).
    pub mean: RegionShares,
    /// Sample standard deviation per region (n − 1 in the denominator; 0 for one image), %.
    pub sd: RegionShares,
}

/// Mean and standard deviation of `shares`; `None` for an empty list. Images whose shares are
/// undefined (an error from [`region_shares`]) must be left out by the caller, who should
/// count them.
pub fn share_stats(shares: &[RegionShares]) -> Option<ShareStats> {
    let n = shares.len();
    if n == 0 {
        return None;
    }
    let stat = |f: fn(&RegionShares) -> f64| {
        let mean = shares.iter().map(f).sum::<f64>() / n as f64;
        let var = if n > 1 {
            shares.iter().map(|s| (f(s) - mean).powi(2)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        (mean, var.sqrt())
    };
    let (ml, sl) = stat(|s| s.left);
    let (mc, sc) = stat(|s| s.center);
    let (mr, sr) = stat(|s| s.right);
    Some(ShareStats {
        count: n,
        mean: RegionShares {
            left: ml,
            center: mc,
            right: mr,
        },
        sd: RegionShares {
            left: sl,
            center: sc,
            right: sr,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::SideLine;

    fn lanes() -> EgoLanes {
        EgoLanes {
            left: SideLine::detected(LaneLine::straight([40.0, 66.0], [90.0, 0.0])),
            right: SideLine::detected(LaneLine::straight([160.0, 66.0], [110.0, 0.0])),
        }
    }

    #[test]
    fn regions_partition_the_image_row_by_row() {
        let m = RegionMasks::from_lanes(200, 66, &lanes()).unwrap();
        assert_eq!(
            m.left.count() + m.center.count() + m.right.count(),
            200 * 66
        );
        // Bottom row centre y = 65.5: x_left = 40 - 50/66*0.5 ≈ 39.62.
        assert_eq!(m.region_at(38, 65), Some(Region::Left));
        assert_eq!(m.region_at(40, 65), Some(Region::Center));
        assert_eq!(m.region_at(100, 0), Some(Region::Center));
        assert_eq!(m.region_at(170, 30), Some(Region::Right));
        let missing = EgoLanes {
            left: SideLine::missing(),
            ..lanes()
        };
        let e = RegionMasks::from_lanes(200, 66, &missing).unwrap_err();
        assert!(e.to_string().contains("left line is missing"), "{e}");
    }

    #[test]
    fn crossing_lines_split_at_their_mean() {
        let l = LaneLine::straight([60.0, 10.0], [120.0, 0.0]);
        let r = LaneLine::straight([140.0, 10.0], [80.0, 0.0]);
        let m = RegionMasks::from_lines(200, 11, &l, &r);
        // Row 0 (y = 0.5): x_left = 117, x_right = 83; split at 100, no Center.
        assert!((0..200).all(|x| !m.center.get(x, 0)));
        assert!(m.left.get(99, 0) && m.right.get(100, 0));
    }

    #[test]
    fn centre_concentrated_map_is_all_center_and_mirrors() {
        let f = FrameRegions::new(200, 66, &lanes(), &Roi::default()).unwrap();
        let mut map = vec![0.0f32; 200 * 66];
        for y in 40..60 {
            for x in 90..110 {
                map[y * 200 + x] = 1.0;
            }
        }
        map[65 * 200] = 0.01; // A trace in the bottom-left corner (Left).
        let (a, b) = f.shares(&map);
        let (a, b) = (a.unwrap(), b.unwrap());
        assert!(a.center > 99.9 && a.left > 0.0 && a.right == 0.0, "{a:?}");
        assert!((a.left + a.center + a.right - 100.0).abs() < 1e-9);
        assert!(b.center > 99.9, "{b:?}");
        // Mirrored map with mirrored lanes: shares swap sides.
        let mirrored_map: Vec<f32> = (0..66 * 200)
            .map(|i| map[(i / 200) * 200 + 199 - i % 200])
            .collect();
        let fm = FrameRegions::new(200, 66, &lanes().mirrored(200.0), &Roi::default()).unwrap();
        let am = fm.shares(&mirrored_map).0.unwrap();
        assert!((am.right - a.left).abs() < 1e-9 && am.left == 0.0, "{am:?}");
    }

    #[test]
    fn zero_and_bad_maps_are_errors_not_nan() {
        let f = FrameRegions::new(200, 66, &lanes(), &Roi::default()).unwrap();
        let zero = vec![0.0f32; 200 * 66];
        let (a, b) = f.shares(&zero);
        assert!(matches!(
            a,
            Err(LanesError::NoSaliency {
                which: "without ROI",
                ..
            })
        ));
        assert!(matches!(
            b,
            Err(LanesError::NoSaliency {
                which: "with ROI",
                ..
            })
        ));
        // Mass only outside the ROI (top-left corner): defined without, undefined with ROI.
        let mut corner = zero.clone();
        corner[0] = 1.0;
        let (a, b) = f.shares(&corner);
        assert_eq!(a.unwrap().left, 100.0);
        assert!(b.is_err());
        let mut neg = zero.clone();
        neg[205] = -1.0;
        let e = region_shares(&neg, &f.without_roi).unwrap_err();
        assert!(
            e.to_string().contains("row 1, column 5") && e.to_string().contains("-1"),
            "{e}"
        );
        assert!(region_shares(&zero[..10], &f.without_roi).is_err());
    }

    #[test]
    fn stats_give_mean_and_sample_sd() {
        let s = [
            RegionShares {
                left: 20.0,
                center: 50.0,
                right: 30.0,
            },
            RegionShares {
                left: 40.0,
                center: 50.0,
                right: 10.0,
            },
        ];
        let st = share_stats(&s).unwrap();
        assert_eq!(st.count, 2);
        assert!((st.mean.left - 30.0).abs() < 1e-12 && (st.mean.right - 20.0).abs() < 1e-12);
        assert!((st.sd.left - 200f64.sqrt()).abs() < 1e-9 && st.sd.center == 0.0);
        assert!(share_stats(&[]).is_none());
    }
}
