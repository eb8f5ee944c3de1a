//! The options of a synthetic recording as `steerlab synth` takes them ([`SynthOptions`]):
//! a conditions preset with single intensities over it and the recovery views, checked with
//! messages that name the options (`--grain 2: …`); and the text of a finished run
//! ([`SynthSummary::report`]).

use std::fmt::Write as _;
use std::path::Path;

use crate::{Conditions, PRESETS, RecoveryViews, SimConfig, SynthSummary};

/// A setting of [`SynthOptions`] out of its range, as the option and its value:
/// `--grain 2: must be in [0, 1]`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct SynthOptionError(String);

/// The settings of a recording beyond its world (side and look), as options.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthOptions {
    /// Number of frames.
    pub frames: usize,
    /// Frames per second.
    pub fps: f64,
    /// The seed.
    pub seed: u64,
    /// Native frame width, pixels.
    pub width: u32,
    /// Native frame height, pixels.
    pub height: u32,
    /// The conditions preset ([`PRESETS`]).
    pub conditions: String,
    /// Single intensities over the preset, by key (`grain`, `cracks`, …).
    pub intensities: Vec<(&'static str, Option<f64>)>,
    /// Recovery views: share, largest offset (m) and largest yaw (degrees).
    pub recovery: (f64, f64, f64),
}

impl SynthOptions {
    /// The conditions: the preset with the single intensities applied, validated (the error
    /// names the option and its range).
    pub fn conditions(&self) -> Result<Conditions, SynthOptionError> {
        let mut c = Conditions::preset(&self.conditions).ok_or_else(|| {
            SynthOptionError(format!(
                "--conditions {}: expected one of {}",
                self.conditions,
                PRESETS.join(", ")
            ))
        })?;
        for &(key, v) in &self.intensities {
            if let Some(v) = v {
                *c.get_mut(key).expect("a condition key") = v;
            }
        }
        if let Err(e) = c.validate() {
            return Err(SynthOptionError(format!(
                "--{} {}: {}",
                e.key, e.value, e.reason
            )));
        }
        Ok(c)
    }

    /// The simulator's configuration of these options, with `world` applied to it (side and
    /// look), the recovery views checked (the error names the option).
    pub fn sim_config(
        &self,
        world: impl FnOnce(SimConfig) -> SimConfig,
    ) -> Result<SimConfig, SynthOptionError> {
        let (share, max_offset_m, max_yaw_deg) = self.recovery;
        let cfg = world(SimConfig {
            frames: self.frames,
            fps: self.fps,
            seed: self.seed,
            width: self.width,
            height: self.height,
            conditions: self.conditions()?,
            recovery: RecoveryViews {
                share,
                max_offset_m,
                max_yaw_deg,
                ..RecoveryViews::default()
            },
            ..SimConfig::default()
        });
        if let Err((field, value, reason)) = cfg.recovery.check() {
            let option = match field {
                "recovery.share" => "--recovery-share",
                "recovery.max_offset_m" => "--recovery-offset-m",
                _ => "--recovery-yaw-deg",
            };
            return Err(SynthOptionError(format!("{option} {value}: {reason}")));
        }
        Ok(cfg)
    }
}

impl SynthSummary {
    /// What a finished run of `cfg` written to `out` in `secs` seconds says: what was
    /// written, the steering range and the recovery views (lines, each ending in a newline).
    pub fn report(&self, cfg: &SimConfig, out: &Path, secs: f64) -> String {
        let mut s = format!(
            "wrote {} {} frames ({:.1} s of driving, {} lanes per direction) to {} in {:.1} s ({:.0} frames/s)\n",
            self.frames,
            cfg.world_label(),
            self.duration_s,
            self.lanes_per_direction,
            out.display(),
            secs,
            self.frames as f64 / secs.max(1e-9)
        );
        let _ = writeln!(
            s,
            "steering_deg: min {:.2}, mean {:.2}, max {:.2}",
            self.steering_min_deg, self.steering_mean_deg, self.steering_max_deg
        );
        if self.recovery_views > 0 {
            let _ = writeln!(
                s,
                "{} recovery views besides the recorded frames (listed in {})",
                self.recovery_views,
                crate::recovery_sidecar(out).display()
            );
        }
        s
    }
}
