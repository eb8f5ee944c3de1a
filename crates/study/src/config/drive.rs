//! The drive stage (`[drive]`): closed-loop driving of every model on held-out routes.

use std::ops::Bound::{Excluded, Included};

use serde::{Deserialize, Serialize};

use super::check::{ConfigError, in_range};
use super::seeds::validate_seeds;

/// The drive stage: every model (every seed) drives the same held-out left-hand routes in
/// closed loop ([`steerlab_sim::closed_loop`]): NVIDIA's autonomy and interventions per km.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveConfig {
    /// Road seeds of the routes (none: no drive jobs). A route is the test unit of the
    /// driving figures.
    pub routes: Vec<u64>,
    /// Length of every route, km.
    pub km_per_route: f64,
    /// Camera frame rate of the drives, Hz (the left-hand data's 26 by default).
    pub fps: f64,
    /// Recovery trials per route (±0.5 m, ±3° starts; 0: none).
    pub recovery_trials: usize,
}

impl Default for DriveConfig {
    /// Four held-out routes of 150 m (0.6 km per model, about 21 s of driving; the road seeds
    /// of the test set's first four routes), no recovery trials: what the 4-minute share of
    /// the default study's time budget affords on 2 cores (measured: PilotNet drives 89
    /// camera frames/s per thread, ResNet-18 19; `steerlab drive` runs 20 recovery trials).
    fn default() -> Self {
        Self {
            routes: (1001..1005).collect(),
            km_per_route: 0.15,
            fps: 26.0,
            recovery_trials: 0,
        }
    }
}

impl DriveConfig {
    /// Checks the route length, the frame rate and the road seeds; the first bad one is
    /// returned.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let up_to_100 = (Excluded(0.0), Included(100.0));
        let km = "must be in (0, 100] km";
        in_range("drive.km_per_route", self.km_per_route, up_to_100, km)?;
        in_range(
            "drive.fps",
            self.fps,
            up_to_100,
            "must be in (0, 100] Hz (at most one frame per physics step)",
        )?;
        if self.routes.is_empty() {
            return Ok(());
        }
        validate_seeds("drive.routes", &self.routes)
    }
}
