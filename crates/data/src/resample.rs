//! Time resampling of recordings to a frame rate, and selection of frames by time ranges.
//!
//! The paper downsampled its U.S. source to 10 FPS ([`resample_fps`]) and kept 5 h 05 min of
//! highway driving, excluding urban driving, by time ranges ([`read_time_ranges`],
//! [`filter_time_ranges`]).
//!
//! **Resampling.** Each sequence gets its own time grid `t0 + k / fps` from its first frame
//! `t0` to its last; for every grid time the nearest frame within half a period (`0.5 / fps`) is kept, each
//! frame at most once, so frames are never duplicated and a gap in the recording leaves a gap
//! in the output. A sequence recorded at a rate lower than or equal to `fps` (median frame
//! interval) is kept whole; when the requested rate is higher a warning is logged.
//!
//! **Time ranges** are CSV files with a header `start_s,end_s` or `start_s,end_s,label` and one
//! range per line; a frame is kept when `start_s <= t < end_s` for any range. Lines starting
//! with `#` are comments; fields are trimmed.
//!
//! ```text
//! start_s,end_s,label
//! 0,1830.5,highway A1
//! 2400,18300,highway A7
//! ```

use std::path::Path;

use crate::error::{DataError, Result};

/// Relative slack when comparing frame rates and half periods (rounding of timestamps).
const RATE_SLACK: f64 = 1e-3;

/// The frame indices in (sequence, time, index) order: the order in which resampling and
/// frame selection go through a recording.
pub(crate) fn sequence_time_order(timestamps_s: &[f64], sequence_ids: &[u32]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..timestamps_s.len()).collect();
    order.sort_unstable_by(|&a, &b| {
        sequence_ids[a]
            .cmp(&sequence_ids[b])
            .then(timestamps_s[a].total_cmp(&timestamps_s[b]))
            .then(a.cmp(&b))
    });
    order
}

/// Indices (ascending) of the frames kept when each sequence is resampled to `fps` frames per
/// second; see the module docs.
///
/// Frame `i` has time `timestamps_s[i]` (seconds) in sequence `sequence_ids[i]`; frames need not
/// be sorted.
///
/// # Errors
///
/// [`DataError::Invalid`] when `fps` is not a positive finite number, the slices differ in
/// length, or a timestamp is not finite (naming the frame and value).
pub fn resample_fps(timestamps_s: &[f64], sequence_ids: &[u32], fps: f64) -> Result<Vec<usize>> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(DataError::option(
            "fps",
            fps,
            "must be a positive number of frames per second",
        ));
    }
    if timestamps_s.len() != sequence_ids.len() {
        return Err(DataError::Invalid(format!(
            "resampling: {} timestamps but {} sequence ids (must be equal)",
            timestamps_s.len(),
            sequence_ids.len()
        )));
    }
    if let Some(i) = timestamps_s.iter().position(|t| !t.is_finite()) {
        return Err(DataError::Invalid(format!(
            "frame {i}: timestamp_s {} is not a finite number",
            timestamps_s[i]
        )));
    }
    let order = sequence_time_order(timestamps_s, sequence_ids);
    let mut kept = Vec::new();
    for seq in order.chunk_by(|&a, &b| sequence_ids[a] == sequence_ids[b]) {
        let t: Vec<f64> = seq.iter().map(|&i| timestamps_s[i]).collect();
        match median_rate(&t) {
            Some(rate) if fps < rate * (1.0 - RATE_SLACK) => {
                kept.extend(resample_sorted(&t, fps).into_iter().map(|j| seq[j]));
            }
            rate => {
                if let Some(rate) = rate.filter(|&r| fps > r * (1.0 + RATE_SLACK)) {
                    tracing::warn!(
                        sequence = sequence_ids[seq[0]],
                        source_fps = rate,
                        fps,
                        "fps {fps} is higher than the source rate ({rate:.2} FPS) of sequence {}; keeping all its frames",
                        sequence_ids[seq[0]]
                    );
                }
                kept.extend_from_slice(seq);
            }
        }
    }
    kept.sort_unstable();
    Ok(kept)
}

/// Frame rate from the median positive interval of sorted times, when there is one.
fn median_rate(t: &[f64]) -> Option<f64> {
    let mut dt: Vec<f64> = t
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    if dt.is_empty() {
        return None;
    }
    let k = dt.len() / 2;
    let (_, m, _) = dt.select_nth_unstable_by(k, f64::total_cmp);
    Some(1.0 / *m)
}

/// Positions in `t` (sorted) kept by the grid `t[0] + k / fps`: for each grid time the nearest
/// unused frame within half a period, for grid times up to the last frame. Runs in `O(len)`:
/// grid times in gaps are skipped.
fn resample_sorted(t: &[f64], fps: f64) -> Vec<usize> {
    let Some(&t0) = t.first() else {
        return Vec::new();
    };
    let half = 0.5 / fps * (1.0 + RATE_SLACK);
    let mut out: Vec<usize> = Vec::new();
    let mut j = 0usize; // first frame not yet used or passed
    let t_last = t[t.len() - 1];
    let mut k = 0u64;
    while j < t.len() {
        let g = t0 + k as f64 / fps;
        if g > t_last + half * RATE_SLACK {
            break; // the grid covers the sequence's time span [t0, t_last] only
        }
        // Advance j to the last frame at or before g (frames before it can no longer be nearest).
        while j + 1 < t.len() && t[j + 1] <= g {
            j += 1;
        }
        let mut best: Option<usize> = None;
        for c in [j, j + 1] {
            if c < t.len()
                && (t[c] - g).abs() <= half
                && best.is_none_or(|b| (t[c] - g).abs() < (t[b] - g).abs())
            {
                best = Some(c);
            }
        }
        if let Some(b) = best {
            out.push(b);
            j = b + 1;
            k += 1;
        } else if t[j] > g {
            // The next frame lies beyond this grid time: jump to the first grid time near it.
            let next = ((t[j] - half - t0) * fps).ceil().max(k as f64 + 1.0);
            k = next as u64;
        } else {
            k += 1;
        }
    }
    out
}

/// A time range `[start_s, end_s)` in seconds, with an optional label.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeRange {
    /// Start, seconds (inclusive).
    pub start_s: f64,
    /// End, seconds (exclusive; greater than `start_s`).
    pub end_s: f64,
    /// What the range is (e.g. `highway A7`), when given.
    pub label: Option<String>,
}

/// Reads a time-ranges CSV (module docs).
///
/// # Errors
///
/// [`DataError::Io`] when the file cannot be read; [`DataError::Parse`] naming the file, the
/// line and quoting the value for a missing or wrong header, a missing or extra column, a value
/// that is not a finite number, or an `end_s` not after its `start_s`.
pub fn read_time_ranges(path: &Path) -> Result<Vec<TimeRange>> {
    let text = crate::csv_text::CsvText::read(path)?.with_comment(b'#');
    let mut rdr = text.reader(
        csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .comment(Some(b'#')),
    );
    let line_of = |pos: Option<&csv::Position>| text.line(pos);
    let mut records = rdr.records();
    let header = match records.next() {
        None => {
            return Err(DataError::parse(
                path,
                1,
                "empty file: expected a header `start_s,end_s` or `start_s,end_s,label`",
            ));
        }
        Some(Err(e)) => return Err(DataError::parse(path, line_of(e.position()), e.to_string())),
        Some(Ok(h)) => h,
    };
    let has_label = time_ranges_header(&header, path, line_of(header.position()))?;
    let mut out = Vec::new();
    for rec in records {
        let rec = rec.map_err(|e| DataError::parse(path, line_of(e.position()), e.to_string()))?;
        let line = line_of(rec.position());
        if let Some(r) = time_range_row(&rec, has_label, path, line)? {
            out.push(r);
        }
    }
    tracing::debug!(path = %path.display(), ranges = out.len(), "read time ranges");
    Ok(out)
}

/// Whether the time-ranges header `header` (on `line`) has the `label` column.
fn time_ranges_header(header: &csv::StringRecord, path: &Path, line: u64) -> Result<bool> {
    let names: Vec<String> = header
        .iter()
        .enumerate()
        .map(|(i, h)| {
            if i == 0 {
                h.trim_start_matches('\u{feff}')
            } else {
                h
            }
            .to_string()
        })
        .collect();
    match names.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["start_s", "end_s"] => Ok(false),
        ["start_s", "end_s", "label"] => Ok(true),
        _ => Err(DataError::parse(
            path,
            line,
            format!(
                "header is {:?}, expected `start_s,end_s` or `start_s,end_s,label`",
                header.iter().collect::<Vec<_>>().join(",")
            ),
        )),
    }
}

/// The time range of the row `rec` on `line`; `None` for a blank line.
fn time_range_row(
    rec: &csv::StringRecord,
    has_label: bool,
    path: &Path,
    line: u64,
) -> Result<Option<TimeRange>> {
    let err = |m: String| DataError::parse(path, line, m);
    if rec.len() == 1 && rec[0].is_empty() {
        return Ok(None); // blank line
    }
    let ncols = if has_label { 3 } else { 2 };
    if rec.len() > ncols {
        return Err(err(format!(
            "{} columns, expected {ncols} ({:?})",
            rec.len(),
            rec.iter().collect::<Vec<_>>().join(",")
        )));
    }
    let num = |col: usize, name: &str| -> Result<f64> {
        let cell = rec
            .get(col)
            .ok_or_else(|| err(format!("missing column `{name}`")))?;
        match cell.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(err(format!("{name} {cell:?} is not a finite number"))),
            Err(_) if cell.is_empty() => Err(err(format!("missing value in column `{name}`"))),
            Err(_) => Err(err(format!("{name} {cell:?} is not a number"))),
        }
    };
    let start_s = num(0, "start_s")?;
    let end_s = num(1, "end_s")?;
    if end_s <= start_s {
        return Err(err(format!(
            "end_s {:?} is not after start_s {:?}",
            &rec[1], &rec[0]
        )));
    }
    let label = rec
        .get(2)
        .filter(|l| has_label && !l.is_empty())
        .map(str::to_string);
    Ok(Some(TimeRange {
        start_s,
        end_s,
        label,
    }))
}

/// Indices (ascending) of the frames whose time lies in any of `ranges`
/// (`start_s <= t < end_s`). Non-finite timestamps are never in a range.
pub fn filter_time_ranges(timestamps_s: &[f64], ranges: &[TimeRange]) -> Vec<usize> {
    // Merge into disjoint sorted intervals, then binary-search each timestamp.
    let mut iv: Vec<(f64, f64)> = ranges
        .iter()
        .filter(|r| r.start_s < r.end_s)
        .map(|r| (r.start_s, r.end_s))
        .collect();
    iv.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut merged: Vec<(f64, f64)> = Vec::with_capacity(iv.len());
    for (s, e) in iv {
        match merged.last_mut() {
            Some(last) if s <= last.1 => last.1 = last.1.max(e),
            _ => merged.push((s, e)),
        }
    }
    timestamps_s
        .iter()
        .enumerate()
        .filter(|&(_, &t)| {
            let k = merged.partition_point(|iv| iv.0 <= t);
            k > 0 && t < merged[k - 1].1
        })
        .map(|(i, _)| i)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downsamples_26_to_10_fps() {
        let ts: Vec<f64> = (0..2600).map(|i| i as f64 / 26.0).collect(); // 100 s
        let sq = vec![0u32; ts.len()];
        let kept = resample_fps(&ts, &sq, 10.0).unwrap();
        assert_eq!(kept.len(), 1000, "one frame per 0.1 s over [0, 99.96]");
        for (k, &i) in kept.iter().enumerate() {
            assert!(
                (ts[i] - k as f64 / 10.0).abs() <= 0.5 / 26.0 + 1e-9,
                "grid {k}: {}",
                ts[i]
            );
        }
        assert!(kept.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn sequences_get_their_own_grid_and_gaps_stay_gaps() {
        // Sequence 1 at 30 FPS starting at 1000.013 s, with a 60 s hole; sequence 0 at 20 FPS.
        let mut ts = Vec::new();
        let mut sq = Vec::new();
        for i in 0..600 {
            let t = 1000.013 + i as f64 / 30.0;
            if !(5.0..15.0).contains(&(t - 1000.013)) {
                ts.push(t);
                sq.push(1);
            }
        }
        for i in 0..200 {
            ts.push(i as f64 / 20.0);
            sq.push(0);
        }
        let kept = resample_fps(&ts, &sq, 10.0).unwrap();
        let s1: Vec<f64> = kept
            .iter()
            .filter(|&&i| sq[i] == 1)
            .map(|&i| ts[i])
            .collect();
        let s0 = kept.iter().filter(|&&i| sq[i] == 0).count();
        assert_eq!(s0, 100);
        // [0, 5) s and [15, 20) s: 50 + 50 frames on the sequence's own grid, none in the hole.
        assert!((99..=101).contains(&s1.len()), "{}", s1.len());
        assert!((s1[0] - 1000.013).abs() < 1e-9);
        let steps: Vec<f64> = s1.windows(2).map(|w| w[1] - w[0]).collect();
        assert_eq!(steps.iter().filter(|d| **d > 1.0).count(), 1, "one gap");
        // 0.1 s apart, except next to the hole, where the grid time after the last frame may
        // still take it (it lies within half a period): never closer than half a period.
        let regular = steps.iter().filter(|d| (**d - 0.1).abs() < 1e-6).count();
        assert!(regular >= steps.len() - 2, "{steps:?}");
        assert!(steps.iter().all(|d| *d > 0.05 - 1e-6), "{steps:?}");
    }

    #[test]
    fn higher_rate_than_source_keeps_all_frames() {
        let ts: Vec<f64> = (0..50).map(|i| i as f64 / 10.0).collect();
        let sq = vec![3u32; 50];
        assert_eq!(
            resample_fps(&ts, &sq, 30.0).unwrap(),
            (0..50).collect::<Vec<_>>()
        );
        assert_eq!(
            resample_fps(&ts, &sq, 10.0).unwrap(),
            (0..50).collect::<Vec<_>>()
        );
        // One frame, or all at the same time: nothing to resample.
        assert_eq!(resample_fps(&[5.0, 5.0], &[0, 0], 1.0).unwrap(), vec![0, 1]);
    }

    #[test]
    fn unsorted_input_and_far_apart_times() {
        // Jittered 25 FPS, shuffled, around a huge time offset with a 10^6 s gap (no hang).
        let mut ts: Vec<f64> = (0..500)
            .map(|i| 1.7e9 + i as f64 / 25.0 + if i % 2 == 0 { 0.004 } else { -0.003 })
            .collect();
        ts.extend((0..500).map(|i| 1.7e9 + 1e6 + i as f64 / 25.0));
        ts.reverse();
        let sq = vec![0u32; ts.len()];
        let kept = resample_fps(&ts, &sq, 5.0).unwrap();
        // 100 + 1 frames before the gap (grid 20.004 s takes the last frame, 19.957 s, which
        // lies within half a period) and 100 after it.
        assert_eq!(kept.len(), 201);
        assert!(kept.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn bad_fps_and_timestamps() {
        for fps in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = resample_fps(&[0.0], &[0], fps).unwrap_err().to_string();
            assert!(e.starts_with("fps = "), "{e}");
        }
        let e = resample_fps(&[0.0, f64::NAN], &[0, 0], 10.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("frame 1: timestamp_s NaN"), "{e}");
        assert!(resample_fps(&[0.0], &[], 10.0).is_err());
    }

    fn write(dir: &tempfile::TempDir, text: &str) -> std::path::PathBuf {
        let p = dir.path().join("ranges.csv");
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn reads_ranges_with_and_without_labels() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            &dir,
            "start_s,end_s,label\n0,1830.5,highway A1\n# urban: skipped\n2400, 18300 ,\n",
        );
        let r = read_time_ranges(&p).unwrap();
        assert_eq!(
            r,
            vec![
                TimeRange {
                    start_s: 0.0,
                    end_s: 1830.5,
                    label: Some("highway A1".into())
                },
                TimeRange {
                    start_s: 2400.0,
                    end_s: 18300.0,
                    label: None
                },
            ]
        );
        let p = write(&dir, "\u{feff}start_s,end_s\n1,2\n\n3,4\n");
        assert_eq!(read_time_ranges(&p).unwrap().len(), 2);
    }

    #[test]
    fn bad_ranges_name_file_line_and_value() {
        let dir = tempfile::tempdir().unwrap();
        let cases = [
            ("", ":1:", "empty file"),
            ("start,end\n1,2\n", ":1:", "\"start,end\""),
            (
                "start_s,end_s\n1,2\nabc,5\n",
                ":3:",
                "start_s \"abc\" is not a number",
            ),
            (
                "start_s,end_s\n1,NaN\n",
                ":2:",
                "end_s \"NaN\" is not a finite number",
            ),
            (
                "start_s,end_s\n10,5\n",
                ":2:",
                "end_s \"5\" is not after start_s \"10\"",
            ),
            ("start_s,end_s\n10,10\n", ":2:", "not after"),
            ("start_s,end_s\n1,2\n10\n", ":3:", "missing column `end_s`"),
            (
                "start_s,end_s\n1,\n",
                ":2:",
                "missing value in column `end_s`",
            ),
            ("start_s,end_s\n1,2,x\n", ":2:", "3 columns, expected 2"),
        ];
        for (text, line, what) in cases {
            let p = write(&dir, text);
            let e = read_time_ranges(&p).unwrap_err().to_string();
            assert!(e.contains(&format!("ranges.csv{line}")), "{text:?}: {e}");
            assert!(e.contains(what), "{text:?}: {e}");
        }
        let missing = dir.path().join("nope.csv");
        assert!(
            read_time_ranges(&missing)
                .unwrap_err()
                .to_string()
                .contains("nope.csv")
        );
    }

    #[test]
    fn filters_half_open_overlapping_ranges() {
        let r = |s, e| TimeRange {
            start_s: s,
            end_s: e,
            label: None,
        };
        let ranges = [r(10.0, 20.0), r(0.0, 5.0), r(15.0, 25.0)];
        let ts = [0.0, 4.999, 5.0, 9.0, 10.0, 19.0, 24.9, 25.0, f64::NAN, -1.0];
        assert_eq!(filter_time_ranges(&ts, &ranges), vec![0, 1, 4, 5, 6]);
        assert!(filter_time_ranges(&ts, &[]).is_empty());
    }
}
