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

use super::rows::{Finish, LabelRows, check_deg, parse_angle, timed_sequences};
use super::{Format, ImageRef, ReaderOptions, Recording, Sample};
use crate::error::{DataError, Result};

/// Reads a SullyChen `data.txt`.
pub fn read(path: &Path, opts: &ReaderOptions) -> Result<Recording> {
    let file = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    let mut parser = LineParser {
        base: path.parent().unwrap_or(Path::new(".")),
        source_fps: opts.source_fps,
        day0: None,
        needs_fps: false,
    };
    let mut rows = LabelRows::new(path, opts.skip_bad);
    for (i, line) in std::io::BufReader::new(file).lines().enumerate() {
        let lineno = i as u64 + 1;
        let line = line.map_err(|e| DataError::io(path, e))?;
        let text = line.trim();
        if text.is_empty() {
            continue;
        }
        let parsed = parser.sample(text, lineno, rows.samples.len());
        rows.push(lineno, parsed.map(Some))?;
    }
    // Dated lines: appended sessions start where the time goes back or jumps forward.
    let sequences = timed_sequences(
        path,
        parser.needs_fps,
        opts,
        "lines have no timestamps; pass --source-fps F to time frames at i / F",
    )?;
    rows.finish(Finish {
        format: Format::SullyChen,
        description: format!(
            "SullyChen {} (steering-wheel degrees, positive right → negated)",
            path.display()
        ),
        allow_equal: false,
        sequences,
        header: false,
    })
}

/// Turns the lines of `data.txt` into samples, keeping what carries from line to line.
struct LineParser<'a> {
    /// The folder of `data.txt`.
    base: &'a Path,
    source_fps: Option<f64>,
    /// The first dated line's day (days since 1970-01-01).
    day0: Option<i64>,
    /// Whether a line had no date.
    needs_fps: bool,
}

impl LineParser<'_> {
    /// The sample of the (trimmed, non-empty) line `text`, numbered `lineno`; `kept` samples
    /// came before it.
    fn sample(
        &mut self,
        text: &str,
        lineno: u64,
        kept: usize,
    ) -> std::result::Result<Sample, String> {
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
                let (day, secs) = parse_datetime(d)
                    .ok_or_else(|| format!("bad date {d:?} (expected YYYY-MM-DD HH:MM:SS:mmm)"))?;
                let d0 = *self.day0.get_or_insert(day);
                (day - d0) as f64 * 86_400.0 + secs
            }
            None => {
                self.needs_fps = true;
                kept as f64 / self.source_fps.unwrap_or(1.0)
            }
        };
        let mut img = self.base.join(name);
        if !img.is_file() {
            let alt = self.base.join("data").join(name);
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
    }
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
    // Hours and minutes are integers; seconds and milliseconds plain decimals (no `nan`,
    // `inf` or exponents, which `f64::from_str` would take).
    let decimal = |p: &str| -> Option<f64> {
        let p = p.trim();
        let ok = !p.is_empty()
            && p.bytes().all(|b| b.is_ascii_digit() || b == b'.')
            && p.bytes().filter(|&b| b == b'.').count() <= 1;
        ok.then(|| p.parse().ok()).flatten()
    };
    let h = f64::from(parts[0].trim().parse::<u8>().ok()?);
    let mi = f64::from(parts[1].trim().parse::<u8>().ok()?);
    let sec = decimal(parts[2])?;
    let ms = match parts.get(3) {
        Some(p) => decimal(p)?,
        None => 0.0,
    };
    // Years outside 1..=9999 are typos, and would overflow the day count.
    if !(1..=9999).contains(&y)
        || !(0.0..24.0).contains(&h)
        || !(0.0..60.0).contains(&mi)
        || !(0.0..61.0).contains(&sec)
        || !(0.0..1000.0).contains(&ms)
    {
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
        // Found by fuzzing: `nan` milliseconds gave a NaN timestamp; a 17-digit year
        // overflowed the day count.
        assert!(parse_datetime("6018-07-01 17:09:44:nan").is_none());
        assert!(parse_datetime("2018-07-01 17:09:inf:1").is_none());
        assert!(parse_datetime("2018-07-01 17:09:1e1:1").is_none());
        assert!(parse_datetime("99999999999999999-07-01 17:09:44:912").is_none());
        assert!(parse_datetime("2018-07-01 17:09:44:1000").is_none());
        assert!(parse_datetime("2018-07-01 17:09:44.5").is_some());
    }
}
