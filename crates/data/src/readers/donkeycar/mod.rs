//! DonkeyCar Tub v2 folders (`--format donkeycar`): the "tubs" DonkeyCar's `TubWriter`
//! records on the car.
//!
//! A tub is a folder with `manifest.json` (see `manifest.rs`), catalog files `catalog_N.catalog`
//! (one JSON record per line) and `images/`, where record `i`'s camera image is
//! `images/<i>_cam_image_array_.jpg` (the record names its file). The input is one tub, or
//! a folder whose sub-folders are tubs (read in the natural order of their names). A Tub v1
//! (`meta.json` with `record_N.json` files) is refused with a message.
//!
//! - **Deleted records** (the manifest's `deleted_indexes`, what `donkey tubclean` and the
//!   car's "delete last N records" button mark) are skipped, matched by the record's
//!   `_index`.
//! - **Who drove**: [`DonkeyAngle::User`] (the default, `--donkeycar-angle user`) reads
//!   `user/angle` of the records the human drove (`user/mode` = `user`, or no mode recorded);
//!   [`DonkeyAngle::Pilot`] reads `pilot/angle` of the records the autopilot steered
//!   (`user/mode` = `local_angle` or `local`). The other records are left out and counted,
//!   never mixed in.
//! - **Steering**: the angle is DonkeyCar's normalised steering in [−1, 1], positive = right
//!   turn; steerlab's `steering_deg` is positive = left, so `steering_deg = −angle ×
//!   norm_range_deg × steering_ratio`. Both factors must be given (`--norm-range-deg`: the
//!   road-wheel angle at full lock; `--steering-ratio`: steering-wheel : road-wheel, 1 for a car
//!   without a steering wheel to keep road-wheel degrees): DonkeyCar records no angle in
//!   degrees, so there is no default. An angle outside [−1, 1] is a bad record.
//! - **Order and sequences**: records in the order of their index (catalogs in the manifest's
//!   order, lines in file order); one sequence per tub and `_session_id` (a session is one
//!   run of the car's recording loop: DonkeyCar starts a new one each time it opens the tub).
//!   `timestamp_s` is `_timestamp_ms / 1000`, counted from the earliest record read. DonkeyCar
//!   stamps `_timestamp_ms` when it writes the record, not when the camera took the frame,
//!   so it says how far apart records are, and the order is the index's; within a sequence it
//!   must increase (a record whose time does not is bad).
//! - **Bad records** (a catalog line that is not JSON, an angle outside the range, a missing
//!   image, an image of another size than the first, a catalog the manifest lists but that is
//!   missing) are errors naming the file and line, or with `--skip-bad` skipped and counted.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::sequences::sequence_infos;
use super::{Format, ImageRef, ReaderOptions, Recording, Sample, check_deg};
use crate::error::{DataError, Result};
use crate::readers::rows::RowErrors;

mod manifest;

pub(crate) use manifest::detect;
use manifest::{Manifest, tubs_in};

/// Whose steering a DonkeyCar tub is read with (`--donkeycar-angle`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DonkeyAngle {
    /// `user/angle` of the records a human drove (`user/mode` = `user`).
    #[default]
    User,
    /// `pilot/angle` of the records the autopilot steered (`user/mode` = `local_angle` or
    /// `local`).
    Pilot,
}

impl DonkeyAngle {
    /// The names of `--donkeycar-angle`, each with its help.
    pub const CHOICES: &'static [(&'static str, &'static str)] = &[
        ("user", "user/angle of the records a human drove"),
        ("pilot", "pilot/angle of the records the autopilot steered"),
    ];

    /// The record key of the angle.
    pub fn key(self) -> &'static str {
        match self {
            DonkeyAngle::User => "user/angle",
            DonkeyAngle::Pilot => "pilot/angle",
        }
    }

    /// Whether a record driven in `mode` (`user/mode`, `None` when not recorded) is read.
    fn reads(self, mode: Option<&str>) -> bool {
        match self {
            DonkeyAngle::User => mode.is_none_or(|m| m == "user"),
            DonkeyAngle::Pilot => mode.is_none_or(|m| m != "user"),
        }
    }
}

impl std::str::FromStr for DonkeyAngle {
    type Err = DataError;

    /// `user` or `pilot`.
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "user" => Ok(DonkeyAngle::User),
            "pilot" => Ok(DonkeyAngle::Pilot),
            _ => Err(DataError::Invalid(format!(
                "unknown DonkeyCar angle {s:?} (expected user or pilot)"
            ))),
        }
    }
}

/// What reading the tubs counted, for the user.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TubCounts {
    /// Tubs read.
    pub tubs: usize,
    /// Records in the catalogs (every line).
    pub records: usize,
    /// Records marked deleted, skipped.
    pub deleted: usize,
    /// Records driven by the other driver (the autopilot when reading `user/angle`, the
    /// human when reading `pilot/angle`), left out.
    pub other_driver: usize,
    /// Bad records skipped (`--skip-bad`).
    pub bad: usize,
    /// Records read.
    pub read: usize,
}

/// Reads the DonkeyCar tub `input` (its folder or its `manifest.json`), or the folder of
/// tubs; see the module docs.
pub fn read(input: &Path, opts: &ReaderOptions) -> Result<Recording> {
    let (range, ratio) = factors(opts)?;
    let mut r = TubReader {
        opts,
        scale: range * ratio,
        errors: RowErrors::new(opts.skip_bad),
        samples: Vec::new(),
        times_ms: Vec::new(),
        sessions: HashMap::new(),
        last: HashMap::new(),
        size: None,
        counts: TubCounts::default(),
    };
    // `--input TUB/manifest.json` reads the tub.
    let input = match input.file_name() {
        Some(n) if n == "manifest.json" && input.is_file() => input.parent().unwrap_or(input),
        _ => input,
    };
    for (t, tub) in tubs_in(input)?.iter().enumerate() {
        r.tub(t, tub)?;
    }
    r.finish(input, range, ratio)
}

/// `--norm-range-deg` and `--steering-ratio`, both required and positive.
fn factors(opts: &ReaderOptions) -> Result<(f64, f64)> {
    let need = |v: Option<f64>, key: &str, flag: &str, what: &str| -> Result<f64> {
        match v {
            None => Err(DataError::Invalid(format!(
                "a DonkeyCar tub records its steering normalised to [-1, 1]; pass {flag} \
                 ({what}): there is no default for a DonkeyCar"
            ))),
            Some(x) if !(x.is_finite() && x > 0.0) => {
                Err(DataError::option(key, x, "must be a positive number"))
            }
            Some(x) => Ok(x),
        }
    };
    Ok((
        need(
            opts.norm_range_deg,
            "reader.norm_range_deg",
            "--norm-range-deg DEG",
            "the road-wheel angle at full lock, degrees",
        )?,
        need(
            opts.steering_ratio,
            "reader.steering_ratio",
            "--steering-ratio R",
            "steering-wheel : road-wheel ratio; 1 keeps road-wheel degrees",
        )?,
    ))
}

/// The records of the tubs as they are read.
struct TubReader<'a> {
    opts: &'a ReaderOptions,
    /// `norm_range_deg × steering_ratio`.
    scale: f64,
    errors: RowErrors,
    samples: Vec<Sample>,
    /// `_timestamp_ms` of each sample.
    times_ms: Vec<f64>,
    /// Sequence id of each (tub, `_session_id`).
    sessions: HashMap<(usize, String), u32>,
    /// Per sequence, the last `_timestamp_ms` and where it was read.
    last: HashMap<u32, (f64, String)>,
    /// The first image's size and file.
    size: Option<((u32, u32), PathBuf)>,
    counts: TubCounts,
}

/// One catalog line being read: where it is, for errors.
struct At<'a> {
    tub: usize,
    dir: &'a Path,
    catalog: &'a Path,
    line: u64,
}

/// A record parsed, before its size and time are checked against the others.
struct Parsed {
    sample: Sample,
    dims: (u32, u32),
    time_ms: f64,
    session: String,
}

impl TubReader<'_> {
    /// Reads the tub `dir`, the `t`-th.
    fn tub(&mut self, t: usize, dir: &Path) -> Result<()> {
        let m = Manifest::read(dir)?;
        let image_key = m.image_key()?;
        let key = self.opts.donkeycar_angle.key();
        if m.type_of(key).is_none() {
            let why = match self.opts.donkeycar_angle {
                DonkeyAngle::User => "",
                DonkeyAngle::Pilot => {
                    " (DonkeyCar records it only with RECORD_DURING_AI; read user/angle with \
                     --donkeycar-angle user)"
                }
            };
            let inputs = m.inputs.join(", ");
            let msg = format!("the tub records no {key}{why}; inputs: {inputs}");
            return Err(DataError::parse(&m.path, 1, msg));
        }
        self.counts.tubs += 1;
        let mut index = 0u64;
        for name in &m.catalogs {
            let catalog = dir.join(name);
            let text = match std::fs::read_to_string(&catalog) {
                Ok(t) => t,
                Err(e) => {
                    let msg = format!(
                        "lists the catalog {name}, which cannot be read ({e}); its records \
                         would be lost"
                    );
                    self.errors.handle(&m.path, m.catalogs_line, msg)?;
                    continue;
                }
            };
            for (i, line) in text.lines().enumerate() {
                if line.trim().is_empty() {
                    continue;
                }
                self.counts.records += 1;
                let at = At {
                    tub: t,
                    dir,
                    catalog: &catalog,
                    line: i as u64 + 1,
                };
                self.record(&at, line, &mut index, &m, &image_key)?;
            }
        }
        Ok(())
    }

    /// Reads one catalog line: kept, left out (deleted, the other driver) or bad.
    fn record(
        &mut self,
        at: &At<'_>,
        line: &str,
        index: &mut u64,
        m: &Manifest,
        image_key: &str,
    ) -> Result<()> {
        let running = *index;
        *index += 1;
        let rec: serde_json::Map<String, Value> = match serde_json::from_str(line) {
            Ok(r) => r,
            Err(e) => {
                let msg = format!("not a JSON record ({e}): {line:.80}");
                return self.errors.handle(at.catalog, at.line, msg);
            }
        };
        let idx = rec.get("_index").and_then(Value::as_u64).unwrap_or(running);
        *index = idx + 1;
        if m.deleted.contains(&idx) {
            self.counts.deleted += 1;
            return Ok(());
        }
        let mode = rec.get("user/mode").and_then(Value::as_str);
        if !self.opts.donkeycar_angle.reads(mode) {
            self.counts.other_driver += 1;
            return Ok(());
        }
        let checked = self
            .parse(at, &rec, image_key)
            .and_then(|p| self.check(at, p));
        match checked {
            Ok(p) => {
                self.size.get_or_insert_with(|| {
                    let ImageRef::File(f) = &p.sample.image else {
                        unreachable!("tub images are files")
                    };
                    (p.dims, f.clone())
                });
                let next = self.sessions.len() as u32;
                let seq = *self.sessions.entry((at.tub, p.session)).or_insert(next);
                let here = format!("{}:{}", at.catalog.display(), at.line);
                self.last.insert(seq, (p.time_ms, here));
                self.times_ms.push(p.time_ms);
                self.samples.push(Sample {
                    sequence_id: seq,
                    ..p.sample
                });
                Ok(())
            }
            Err(msg) => self.errors.handle(at.catalog, at.line, msg),
        }
    }

    /// The record's angle, image and time, each checked on its own.
    fn parse(
        &self,
        at: &At<'_>,
        rec: &serde_json::Map<String, Value>,
        image_key: &str,
    ) -> std::result::Result<Parsed, String> {
        let key = self.opts.donkeycar_angle.key();
        let v = match rec.get(key) {
            Some(Value::Number(n)) => n.as_f64().unwrap_or(f64::NAN),
            Some(other) => return Err(format!("{key} is {other}, not a number")),
            None => return Err(format!("the record has no {key}")),
        };
        if v.is_nan() || v.abs() > 1.0 + 1e-6 {
            return Err(format!(
                "{key} {v} is outside DonkeyCar's normalised range [-1, 1]"
            ));
        }
        let deg = check_deg(-v * self.scale, key, &v.to_string())?;
        let name = match rec.get(image_key) {
            Some(Value::String(s)) => s,
            _ => return Err(format!("the record names no image ({image_key})")),
        };
        let img = at.dir.join("images").join(name);
        if !img.is_file() {
            return Err(format!("image {} is not found", img.display()));
        }
        let dims = image::image_dimensions(&img)
            .map_err(|e| format!("image {} cannot be read: {e}", img.display()))?;
        let time_ms = match rec.get("_timestamp_ms") {
            Some(Value::Number(n)) => n.as_f64().unwrap_or(f64::NAN),
            _ => return Err("the record has no _timestamp_ms".into()),
        };
        let session = match rec.get("_session_id") {
            Some(Value::String(s)) => s.clone(),
            Some(other) => other.to_string(),
            None => String::new(),
        };
        Ok(Parsed {
            sample: Sample {
                image: ImageRef::File(img),
                steering_deg: deg,
                timestamp_s: 0.0,
                sequence_id: 0,
                speed_mps: None,
                lanes: None,
                line: 0,
            },
            dims,
            time_ms,
            session,
        })
    }

    /// `p` when its image has the first image's size and its time is after its session's
    /// previous record's.
    fn check(&self, at: &At<'_>, p: Parsed) -> std::result::Result<Parsed, String> {
        if let Some((want, first)) = &self.size {
            if *want != p.dims {
                let ImageRef::File(f) = &p.sample.image else {
                    unreachable!("tub images are files")
                };
                return Err(format!(
                    "image {} is {}×{} but the first image ({}) is {}×{}: all frames must \
                     have one size",
                    f.display(),
                    p.dims.0,
                    p.dims.1,
                    first.display(),
                    want.0,
                    want.1
                ));
            }
        }
        let seq = self.sessions.get(&(at.tub, p.session.clone()));
        if let Some((t, where_)) = seq.and_then(|s| self.last.get(s)) {
            if p.time_ms <= *t {
                return Err(format!(
                    "_timestamp_ms {} is not after {t} ({where_}): times must increase within \
                     a session",
                    p.time_ms
                ));
            }
        }
        Ok(p)
    }

    /// The recording, with times counted from the earliest record.
    fn finish(mut self, input: &Path, range: f64, ratio: f64) -> Result<Recording> {
        let c = &mut self.counts;
        c.read = self.samples.len();
        c.bad = self.errors.skipped.len();
        let driver = match self.opts.donkeycar_angle {
            DonkeyAngle::User => "driven by the autopilot",
            DonkeyAngle::Pilot => "driven by the user",
        };
        let counted = format!(
            "{} records: {} read, {} deleted, {} {driver}, {} bad",
            c.records, c.read, c.deleted, c.other_driver, c.bad
        );
        if self.samples.is_empty() {
            let first = self.errors.skipped.first().map_or(String::new(), |s| {
                format!(
                    " (first bad, {}:{}: {})",
                    s.path.display(),
                    s.line,
                    s.reason
                )
            });
            return Err(DataError::Format {
                path: input.into(),
                message: format!("no frames to read: {counted}{first}"),
            });
        }
        let t0 = self.times_ms.iter().copied().fold(f64::INFINITY, f64::min);
        for (s, t) in self.samples.iter_mut().zip(&self.times_ms) {
            s.timestamp_s = (t - t0) / 1000.0;
        }
        let sequences = sequence_infos(&self.samples, &[]);
        let key = self.opts.donkeycar_angle.key();
        let description = format!(
            "DonkeyCar tubs {} ({} tubs, {} sessions; {counted}; steering_deg = -{key} × {range} \
             × {ratio})",
            input.display(),
            c.tubs,
            sequences.len(),
        );
        tracing::info!("{description}");
        Ok(Recording {
            format: Format::DonkeyCar,
            label_file: input.into(),
            samples: self.samples,
            sequences,
            skipped: self.errors.skipped,
            video: None,
            description,
            labelled: true,
        })
    }
}

#[cfg(test)]
mod tests;
