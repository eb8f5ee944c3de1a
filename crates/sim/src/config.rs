//! The configuration of one run ([`SimConfig`]) and its validation.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::conditions::Conditions;
use crate::recovery::RecoveryViews;
use crate::render::Camera;
use crate::rng::{Stream, stream_rng};
use crate::{Domain, Look, SimError};

/// Configuration of one simulator run; every field has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Driving side: the geometry and traffic rules (ego lane, median side, oncoming
    /// carriageway, exits, sign side).
    pub domain: Domain,
    /// How the world looks; `None` (the default, omitted from `sim_config.json`) is the
    /// domain's own look ([`Domain::default_look`]), so a domain alone renders as it always
    /// has. [`SimConfig::look`] resolves it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub look: Option<Look>,
    /// Draw the road, the traffic, the driver and the scenery from streams that do not depend
    /// on the side: the same seed then gives the same world on both sides, mirrored (the
    /// routes of the side × look ablation). Off by default (and omitted from
    /// `sim_config.json`): each side has its own worlds, as it always had.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub shared_world: bool,
    /// Number of frames to produce (≥ 1).
    pub frames: usize,
    /// Frames per second (0 < fps ≤ 1000).
    pub fps: f64,
    /// Seed of every random choice.
    pub seed: u64,
    /// Native frame width, px (64–8192).
    pub width: u32,
    /// Native frame height, px (64–8192).
    pub height: u32,
    /// Horizontal field of view, degrees (20–120).
    pub hfov_deg: f64,
    /// Camera (driver-eye) height above the road, m (0.5–3).
    pub camera_height_m: f64,
    /// Horizon row as a fraction of the height (0.05–0.9; default 0.3167 = row 380 of 1200).
    pub horizon_frac: f64,
    /// Lanes per direction (2 or 3); `None` draws it from the seed.
    pub lanes_per_direction: Option<u8>,
    /// Physics rate, Hz (20–1000).
    pub physics_hz: f64,
    /// Ground-truth lane lines reach this far ahead, m (10–150).
    pub lanes_max_dist_m: f64,
    /// JPEG quality of folder output (1–100).
    pub jpeg_quality: u8,
    /// `.steer` output: render at this multiple of the prepared size, then box-average (1–8).
    pub steer_supersample: u32,
    /// Harder road and light conditions (grain, cracks, worn paint, shadows, glare, wet, dusk);
    /// all off by default, which renders exactly the clean simulator. Omitted from
    /// `sim_config.json` when all off.
    #[serde(skip_serializing_if = "Conditions::is_clean")]
    pub conditions: Conditions,
    /// Recovery views ([`recovery`](crate::recovery)): extra frames seen from shifted and
    /// rotated poses, labelled with the steering back to the lane centre; off by default (and
    /// then omitted from `sim_config.json`). Written to `.steer` output only.
    #[serde(skip_serializing_if = "RecoveryViews::is_off")]
    pub recovery: RecoveryViews,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            domain: Domain::RightHand,
            look: None,
            shared_world: false,
            frames: 2000,
            fps: 10.0,
            seed: 1,
            width: 1920,
            height: 1200,
            hfov_deg: 62.0,
            camera_height_m: 1.2,
            horizon_frac: 380.0 / 1200.0,
            lanes_per_direction: None,
            physics_hz: 100.0,
            lanes_max_dist_m: 75.0,
            jpeg_quality: 90,
            steer_supersample: 2,
            conditions: Conditions::default(),
            recovery: RecoveryViews::default(),
        }
    }
}

/// The [`SimError::InvalidConfig`] field name of a condition key (`conditions.grain`, …).
fn condition_field(key: &str) -> &'static str {
    const FIELDS: [&str; 8] = [
        "conditions.grain",
        "conditions.cracks",
        "conditions.patches",
        "conditions.faded",
        "conditions.shadows",
        "conditions.glare",
        "conditions.wet",
        "conditions.dusk",
    ];
    Conditions::KEYS
        .iter()
        .position(|k| *k == key)
        .map_or("conditions", |i| FIELDS[i])
}

/// The stream index of [`SimConfig::shared_world`] (the sides' own are 0 and 1).
const SHARED_WORLD: u64 = 2;

/// Longest simulated drive, s (one day).
const MAX_DURATION_S: f64 = 86_400.0;

/// The [`SimError::InvalidConfig`] of `field`: its value and what is allowed.
fn bad(field: &'static str, value: impl fmt::Display, reason: &str) -> SimError {
    SimError::InvalidConfig {
        field,
        value: value.to_string(),
        reason: reason.into(),
    }
}

/// Whether `v` is a finite number in `[lo, hi]`.
fn in_range(v: f64, lo: f64, hi: f64) -> bool {
    v.is_finite() && v >= lo && v <= hi
}

impl SimConfig {
    /// The look rendered: [`SimConfig::look`] if given, else the domain's own.
    pub fn look(&self) -> Look {
        self.look.unwrap_or(self.domain.default_look())
    }

    /// Sets the look, kept as `None` when it is the domain's own (so `--side left-hand
    /// --look au` writes the same `sim_config.json` as `--domain left-hand`).
    pub fn with_look(mut self, look: Look) -> Self {
        self.look = (look != self.domain.default_look()).then_some(look);
        self
    }

    /// The world in words: the side, and the look when it is not the side's own
    /// (`left-hand`, `left-hand, us look`).
    pub fn world_label(&self) -> String {
        match self.look {
            Some(l) => format!("{}, {l} look", self.domain),
            None => self.domain.to_string(),
        }
    }

    /// The random stream `stream` of this run: per seed and side, or per seed alone with
    /// [`SimConfig::shared_world`].
    pub(crate) fn rng(&self, stream: Stream) -> rand_chacha::ChaCha8Rng {
        let world = if self.shared_world {
            SHARED_WORLD
        } else {
            self.domain.index()
        };
        stream_rng(self.seed, world, stream)
    }

    /// Checks every field; the error names the field and the value.
    pub fn validate(&self) -> Result<(), SimError> {
        self.check_run()?;
        self.check_camera()?;
        self.check_rest()
    }

    /// The length of the run: frames, frame rate and duration.
    fn check_run(&self) -> Result<(), SimError> {
        if self.frames == 0 {
            return Err(bad("frames", self.frames, "must be at least 1"));
        }
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= 1000.0) {
            return Err(bad("fps", self.fps, "must be a number in (0, 1000]"));
        }
        let dur = self.frames as f64 / self.fps;
        if dur > MAX_DURATION_S {
            return Err(bad(
                "frames",
                self.frames,
                &format!(
                    "{dur:.0} s of driving at {} fps; at most {MAX_DURATION_S} s",
                    self.fps
                ),
            ));
        }
        Ok(())
    }

    /// The frame size and the camera.
    fn check_camera(&self) -> Result<(), SimError> {
        for (field, v) in [("width", self.width), ("height", self.height)] {
            if !(64..=8192).contains(&v) {
                return Err(bad(field, v, "must be 64–8192 pixels"));
            }
        }
        if !in_range(self.hfov_deg, 20.0, 120.0) {
            return Err(bad("hfov_deg", self.hfov_deg, "must be 20–120 degrees"));
        }
        if !in_range(self.camera_height_m, 0.5, 3.0) {
            return Err(bad(
                "camera_height_m",
                self.camera_height_m,
                "must be 0.5–3 m",
            ));
        }
        if !in_range(self.horizon_frac, 0.05, 0.9) {
            return Err(bad("horizon_frac", self.horizon_frac, "must be 0.05–0.9"));
        }
        Ok(())
    }

    /// The road, physics, lanes, output and the conditions and recovery views.
    fn check_rest(&self) -> Result<(), SimError> {
        if let Some(n) = self.lanes_per_direction.filter(|n| !(2..=3).contains(n)) {
            return Err(bad("lanes_per_direction", n, "must be 2 or 3"));
        }
        if !in_range(self.physics_hz, 20.0, 1000.0) {
            return Err(bad("physics_hz", self.physics_hz, "must be 20–1000 Hz"));
        }
        if !in_range(self.lanes_max_dist_m, 10.0, 150.0) {
            return Err(bad(
                "lanes_max_dist_m",
                self.lanes_max_dist_m,
                "must be 10–150 m",
            ));
        }
        if !(1..=100).contains(&self.jpeg_quality) {
            return Err(bad("jpeg_quality", self.jpeg_quality, "must be 1–100"));
        }
        if let Err(e) = self.conditions.validate() {
            return Err(bad(condition_field(e.key), e.value, e.reason));
        }
        if let Err((field, value, reason)) = self.recovery.check() {
            return Err(bad(field, value, reason));
        }
        if !(1..=8).contains(&self.steer_supersample) {
            return Err(bad(
                "steer_supersample",
                self.steer_supersample,
                "must be 1–8",
            ));
        }
        Ok(())
    }

    /// The pinhole camera of this configuration, in native-frame pixels.
    pub(crate) fn camera(&self) -> Camera {
        let w = self.width as f64;
        let h = self.height as f64;
        Camera {
            width: w,
            height: h,
            f: 0.5 * w / (0.5 * self.hfov_deg.to_radians()).tan(),
            cx: 0.5 * w,
            yh: (self.horizon_frac * h).round(),
            h: self.camera_height_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render_frame_rgb;

    #[test]
    fn bad_configs_are_errors_naming_the_field() {
        let base = SimConfig::default();
        let cases: Vec<(SimConfig, &str)> = vec![
            (
                SimConfig {
                    frames: 0,
                    ..base.clone()
                },
                "frames",
            ),
            (
                SimConfig {
                    fps: 0.0,
                    ..base.clone()
                },
                "fps",
            ),
            (
                SimConfig {
                    fps: f64::NAN,
                    ..base.clone()
                },
                "fps",
            ),
            (
                SimConfig {
                    fps: -3.0,
                    ..base.clone()
                },
                "fps",
            ),
            (
                SimConfig {
                    width: 10,
                    ..base.clone()
                },
                "width",
            ),
            (
                SimConfig {
                    height: 0,
                    ..base.clone()
                },
                "height",
            ),
            (
                SimConfig {
                    lanes_per_direction: Some(5),
                    ..base.clone()
                },
                "lanes_per_direction",
            ),
            (
                SimConfig {
                    frames: usize::MAX,
                    ..base.clone()
                },
                "frames",
            ),
        ];
        for (c, field) in cases {
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
            assert!(render_frame_rgb(&c, 0).is_err());
        }
        assert!(base.validate().is_ok());
    }

    #[test]
    fn horizon_is_above_the_paper_crop() {
        let cam = SimConfig::default().camera();
        assert!(cam.yh <= 400.0 && cam.yh >= 300.0, "{}", cam.yh);
    }
}
