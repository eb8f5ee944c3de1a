//! The SullyChen driving dataset: `data.txt`, one frame per line.
//!
//! Both published variants are read:
//! - `12.jpg 3.24` (2017 set): image and steering-wheel angle in degrees; no timestamps, so
//!   `--source-fps` is required;
//! - `12.jpg 3.24,2018-07-01 17:09:44:912` (2018 set): with date and time (milliseconds after
//!   the last colon); timestamps are seconds since the first frame's date at midnight.
//!
//! The dataset's angles are positive for a right turn (its viewer rotates the wheel image by
//! the negated angle), so `steering_deg = −value`. Images are looked up beside `data.txt`, then
//! in a `data/` folder beside it.

use std::io::BufRead;
use std::path::Path;

use super::{
    Format, ImageRef, ReaderOptions, Recording, RowErrors, Sample, check_deg, check_monotonic,
    parse_angle,
};
use crate::error::{DataError, Result};

/// Reads a SullyChen `data.txt`.
pub fn read(path: &Path, opts: &ReaderOptions) -> Result<Recording> {
    let file = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut errors = RowErrors::new(opts.skip_bad);
    let mut samples = Vec::new();
    let mut day0: Option<i64> = None;
    let mut needs_fps = false;
    for (i, line) in std::io::BufReader::new(file).lines().enumerate() {
        let lineno = i as u64 + 1;
        let line = line.map_err(|e| DataError::io(path, e))?;
        let text = line.trim();
        if text.is_empty() {
            continue;
        }
        let parsed = (|| -> std::result::Result<Sample, String> {
            let (name, rest) = text
                .split_once(char::is_whitespace)
                .ok_or_else(|| format!("expected `IMAGE ANGLE[,DATE TIME]`, got {text:?}"))?;
            let rest = rest.trim();
            let (angle_raw, date) = match rest.split_once(',') {
                Some((a, d)) => (a.trim(), Some(d.trim())),
                None => (rest, None),
            };
            let deg = check_deg(-parse_angle(angle_raw, "angle")?, "angle", angle_raw)?;
            let timestamp_s = match date {
                Some(d) => {
                    let (day, secs) = parse_datetime(d).ok_or_else(|| {
                        format!("bad date {d:?} (expected YYYY-MM-DD HH:MM:SS:mmm)")
                    })?;
                    let d0 = *day0.get_or_insert(day);
                    (day - d0) as f64 * 86_400.0 + secs
                }
                None => {
                    needs_fps = true;
                    samples.len() as f64 / opts.source_fps.unwrap_or(1.0)
                }
            };
            let mut img = base.join(name);
            if !img.is_file() {
                let alt = base.join("data").join(name);
                if alt.is_file() {
                    img = alt;
                } else {
                    return Err(format!("image {} is listed but not found", img.display()));
                }
            }
            Ok(Sample {
                image: ImageRef::File(img),
                steering_deg: deg,
                timestamp_s,
                sequence_id: 0,
                speed_mps: None,
                lanes: None,
                line: lineno,
            })
        })();
        match parsed {
            Ok(s) => samples.push(s),
            Err(m) => errors.handle(path, lineno, m)?,
        }
    }
    if needs_fps && opts.source_fps.is_none() {
        return Err(DataError::Invalid(format!(
            "{}: lines have no timestamps; pass --source-fps F to time frames at i / F",
            path.display()
        )));
    }
    check_monotonic(&mut samples, path, &mut errors, false)?;
    Ok(Recording {
        format: Format::SullyChen,
        label_file: path.into(),
        description: format!(
            "SullyChen {} (steering-wheel degrees, positive right → negated)",
            path.display()
        ),
        samples,
        skipped: errors.skipped,
        video: None,
    })
}

/// Parses `2018-07-01 17:09:44:912` into (days since 1970-01-01, seconds of the day).
fn parse_datetime(s: &str) -> Option<(i64, f64)> {
    let (date, time) = s.split_once(' ')?;
    let mut d = date.split('-').map(|p| p.parse::<i64>().ok());
    let (y, m, dd) = (d.next()??, d.next()??, d.next()??);
    if d.next().is_some() || !(1..=12).contains(&m) || !(1..=31).contains(&dd) {
        return None;
    }
    let parts: Vec<&str> = time.trim().split(':').collect();
    if parts.len() < 3 || parts.len() > 4 {
        return None;
    }
    let h: f64 = parts[0].parse().ok()?;
    let mi: f64 = parts[1].parse().ok()?;
    let sec: f64 = parts[2].parse().ok()?;
    let ms: f64 = match parts.get(3) {
        Some(p) => p.parse().ok()?,
        None => 0.0,
    };
    if !(0.0..24.0).contains(&h) || !(0.0..60.0).contains(&mi) || !(0.0..61.0).contains(&sec) {
        return None;
    }
    Some((
        days_from_civil(y, m, dd),
        h * 3600.0 + mi * 60.0 + sec + ms / 1000.0,
    ))
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's algorithm).
pub(crate) fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates() {
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(days_from_civil(2018, 7, 1), 17_713);
        let (d, s) = parse_datetime("2018-07-01 17:09:44:912").unwrap();
        assert_eq!(d, 17_713);
        assert!((s - (17.0 * 3600.0 + 9.0 * 60.0 + 44.912)).abs() < 1e-9);
        assert!(parse_datetime("2018-13-01 17:09:44:912").is_none());
    }
}
