//! Ground-truth lane lines and the road region of interest of one frame.
//!
//! The simulator knows where the ego lane's lines are; it writes them to `lanes.csv` (native
//! frame pixels) and into `.steer` files (prepared-grid pixels), so that lane detection can be
//! measured against the truth. Coordinates are continuous pixel coordinates: `x` from the left
//! border (0) to the right border (`width`), `y` from the top (0) down.
//!
//! `lanes.csv` has the header `frame,left,right,roi`; each of the last three cells is a list of
//! points `x y` separated by `;`, e.g. `812.0 1200.0;901.5 700.2`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};

/// Most points of one lane line kept in a `.steer` file.
pub const LANE_POINTS: usize = 16;
/// Most vertices of the ROI polygon kept in a `.steer` file.
pub const ROI_POINTS: usize = 8;
/// `f32` values of one frame's lanes record in a `.steer` file.
pub const LANES_RECORD_F32: usize = 2 * (2 * LANE_POINTS + ROI_POINTS);

/// The ego lane's left and right lines (polylines, bottom of the image first) and the road ROI
/// polygon, in pixels.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FrameLanes {
    /// Points of the ego lane's left line.
    pub left: Vec<[f32; 2]>,
    /// Points of the ego lane's right line.
    pub right: Vec<[f32; 2]>,
    /// Vertices of the road region of interest.
    pub roi: Vec<[f32; 2]>,
}

impl FrameLanes {
    /// Applies `f` to every point.
    pub fn map(&self, f: impl Fn([f32; 2]) -> [f32; 2]) -> FrameLanes {
        FrameLanes {
            left: self.left.iter().map(|&p| f(p)).collect(),
            right: self.right.iter().map(|&p| f(p)).collect(),
            roi: self.roi.iter().map(|&p| f(p)).collect(),
        }
    }

    /// The lanes of the horizontally mirrored frame `width` pixels wide: x ↦ width − x, and the
    /// left and right lines swap.
    pub fn mirrored(&self, width: f32) -> FrameLanes {
        let m = self.map(|[x, y]| [width - x, y]);
        FrameLanes {
            left: m.right,
            right: m.left,
            roi: m.roi,
        }
    }

    /// Packs into the fixed-size `.steer` record, NaN-padded; longer lists are resampled.
    pub fn to_record(&self) -> [f32; LANES_RECORD_F32] {
        let mut out = [f32::NAN; LANES_RECORD_F32];
        let mut put = |pts: &[[f32; 2]], cap: usize, off: usize| {
            let pts = resample(pts, cap);
            for (i, p) in pts.iter().enumerate() {
                out[off + 2 * i] = p[0];
                out[off + 2 * i + 1] = p[1];
            }
        };
        put(&self.left, LANE_POINTS, 0);
        put(&self.right, LANE_POINTS, 2 * LANE_POINTS);
        put(&self.roi, ROI_POINTS, 4 * LANE_POINTS);
        out
    }

    /// Unpacks a `.steer` record.
    pub fn from_record(rec: &[f32]) -> FrameLanes {
        let take = |off: usize, cap: usize| -> Vec<[f32; 2]> {
            (0..cap)
                .map(|i| [rec[off + 2 * i], rec[off + 2 * i + 1]])
                .take_while(|p| p[0].is_finite() && p[1].is_finite())
                .collect()
        };
        FrameLanes {
            left: take(0, LANE_POINTS),
            right: take(2 * LANE_POINTS, LANE_POINTS),
            roi: take(4 * LANE_POINTS, ROI_POINTS),
        }
    }
}

/// Keeps at most `cap` points, evenly spread over the list (first and last kept).
fn resample(pts: &[[f32; 2]], cap: usize) -> Vec<[f32; 2]> {
    if pts.len() <= cap {
        return pts.to_vec();
    }
    (0..cap)
        .map(|i| pts[(i * (pts.len() - 1) + (cap - 1) / 2) / (cap - 1)])
        .collect()
}

/// Formats a point list as a `lanes.csv` cell.
pub fn format_points(pts: &[[f32; 2]]) -> String {
    pts.iter()
        .map(|p| format!("{:.1} {:.1}", p[0], p[1]))
        .collect::<Vec<_>>()
        .join(";")
}

/// Parses a `lanes.csv` cell; `what` names the column in errors.
pub fn parse_points(cell: &str, path: &Path, line: u64, what: &str) -> Result<Vec<[f32; 2]>> {
    let cell = cell.trim();
    if cell.is_empty() {
        return Ok(Vec::new());
    }
    cell.split(';')
        .map(|p| {
            let mut it = p.split_whitespace().map(str::parse::<f32>);
            match (it.next(), it.next(), it.next()) {
                (Some(Ok(x)), Some(Ok(y)), None) if x.is_finite() && y.is_finite() => Ok([x, y]),
                _ => Err(DataError::parse(
                    path,
                    line,
                    format!("column `{what}`: bad point {p:?} (expected `x y`)"),
                )),
            }
        })
        .collect()
}

/// Writes `lanes.csv` rows.
pub struct LanesCsvWriter<W: std::io::Write> {
    out: W,
}

impl<W: std::io::Write> LanesCsvWriter<W> {
    /// Starts a `lanes.csv`, writing the header.
    pub fn new(mut out: W) -> std::io::Result<Self> {
        writeln!(out, "frame,left,right,roi")?;
        Ok(Self { out })
    }

    /// Writes the row of one frame.
    pub fn write(&mut self, frame: &str, lanes: &FrameLanes) -> std::io::Result<()> {
        writeln!(
            self.out,
            "{frame},{},{},{}",
            format_points(&lanes.left),
            format_points(&lanes.right),
            format_points(&lanes.roi)
        )
    }

    /// Flushes and returns the writer.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// Reads `lanes.csv` into (frame name, lanes) pairs.
pub fn read_lanes_csv(path: &Path) -> Result<Vec<(String, FrameLanes)>> {
    let text = crate::csv_text::CsvText::read(path)?;
    let mut rdr = text.reader(csv::ReaderBuilder::new().has_headers(true));
    let headers = rdr
        .headers()
        .map_err(|e| DataError::parse(path, 1, e.to_string()))?
        .clone();
    let want = ["frame", "left", "right", "roi"];
    if headers.iter().collect::<Vec<_>>() != want {
        return Err(DataError::parse(
            path,
            1,
            format!(
                "header is {:?}, expected `frame,left,right,roi`",
                headers.iter().collect::<Vec<_>>()
            ),
        ));
    }
    let mut out = Vec::new();
    for rec in rdr.records() {
        let rec =
            rec.map_err(|e| DataError::parse(path, text.line(e.position()), e.to_string()))?;
        let line = text.line(rec.position());
        let lanes = FrameLanes {
            left: parse_points(&rec[1], path, line, "left")?,
            right: parse_points(&rec[2], path, line, "right")?,
            roi: parse_points(&rec[3], path, line, "roi")?,
        };
        out.push((rec[0].to_string(), lanes));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> FrameLanes {
        FrameLanes {
            left: vec![[10.0, 66.0], [90.0, 20.0]],
            right: vec![[190.0, 66.0], [110.0, 20.0]],
            roi: vec![[0.0, 66.0], [80.0, 10.0], [120.0, 10.0], [200.0, 66.0]],
        }
    }

    #[test]
    fn record_round_trip() {
        let l = sample();
        assert_eq!(FrameLanes::from_record(&l.to_record()), l);
    }

    #[test]
    fn mirror_twice_is_identity_and_swaps_sides() {
        let l = sample();
        let m = l.mirrored(200.0);
        assert_eq!(m.left[0], [10.0, 66.0]);
        assert_eq!(m.mirrored(200.0), l);
    }

    #[test]
    fn long_lines_are_resampled_keeping_ends() {
        let pts: Vec<[f32; 2]> = (0..40).map(|i| [i as f32, 0.0]).collect();
        let r = resample(&pts, LANE_POINTS);
        assert_eq!(r.len(), LANE_POINTS);
        assert_eq!(r[0], [0.0, 0.0]);
        assert_eq!(r[LANE_POINTS - 1], [39.0, 0.0]);
    }

    #[test]
    fn bad_point_names_line_and_value() {
        let e = parse_points("1 2;3 x", Path::new("lanes.csv"), 7, "left").unwrap_err();
        let s = e.to_string();
        assert!(s.contains("lanes.csv:7") && s.contains("3 x"), "{s}");
    }
}
