//! The drive stage (`[drive]`): closed-loop driving of every model on held-out routes.

use std::ops::Bound::{Excluded, Included};

use serde::{Deserialize, Serialize};
use steerlab_spec::Arch;

use super::check::{ConfigError, in_range};
use super::seeds::validate_seeds;

/// The drive stage: every model (every replicate) drives the same held-out left-hand routes
/// in closed loop ([`steerlab_sim::closed_loop`], all routes of a model in lockstep):
/// NVIDIA's autonomy and interventions per km.
///
/// The rule of the defaults: every model drives all 20 held-out test routes; the models of the
/// primary questions (each question's compared and baseline strategy: by default finetuned and
/// finetuned-flipped of each architecture) drive farther and get recovery starts, because they
/// are what the study asks about first; the distances are what the driving share of the default
/// study's wall time (8 minutes on a 2-core machine) affords at the measured lockstep speed of
/// each architecture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveConfig {
    /// Road seeds of the routes (none: no drive jobs). A route is the test unit of the
    /// driving figures.
    pub routes: Vec<u64>,
    /// Length of every route, km, for every model but the primary questions'.
    pub km_per_route: f64,
    /// Camera frame rate of the drives, Hz (the left-hand data's 26 by default).
    pub fps: f64,
    /// Recovery trials per route (±0.5 m, ±3° starts; 0: none), for every model but the
    /// primary questions'.
    pub recovery_trials: usize,
    /// The primary questions' models: their length per route and recovery trials per route.
    pub primary: PrimaryDrive,
}

/// How far the primary questions' models drive (`[drive.primary]`), per architecture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PrimaryDrive {
    /// PilotNet: length of every route, km.
    pub pilotnet_km_per_route: f64,
    /// ResNet-18: length of every route, km.
    pub resnet18_km_per_route: f64,
    /// PilotNet: recovery trials per route.
    pub pilotnet_recovery_trials: usize,
    /// ResNet-18: recovery trials per route.
    pub resnet18_recovery_trials: usize,
}

impl Default for PrimaryDrive {
    fn default() -> Self {
        Self {
            pilotnet_km_per_route: 0.5,
            resnet18_km_per_route: 0.2,
            pilotnet_recovery_trials: 1,
            resnet18_recovery_trials: 1,
        }
    }
}

impl PrimaryDrive {
    /// The same as every other model's: `km` per route and `trials` recovery trials.
    pub fn same(km: f64, trials: usize) -> Self {
        Self {
            pilotnet_km_per_route: km,
            resnet18_km_per_route: km,
            pilotnet_recovery_trials: trials,
            resnet18_recovery_trials: trials,
        }
    }

    /// `arch`'s length per route, km, and recovery trials per route.
    pub fn of(&self, arch: Arch) -> (f64, usize) {
        match arch {
            Arch::PilotNet => (self.pilotnet_km_per_route, self.pilotnet_recovery_trials),
            Arch::ResNet18 => (self.resnet18_km_per_route, self.resnet18_recovery_trials),
        }
    }
}

impl Default for DriveConfig {
    /// The 20 held-out test routes (road seeds 1001–1020); 0.1 km per route for every model
    /// but the primary questions' ([`PrimaryDrive::default`]: PilotNet 0.5 km, ResNet-18
    /// 0.2 km, one recovery start per route, so 20 per model). See the type's docs for the
    /// rule.
    fn default() -> Self {
        Self {
            routes: (1001..=1020).collect(),
            km_per_route: 0.1,
            fps: 26.0,
            recovery_trials: 0,
            primary: PrimaryDrive::default(),
        }
    }
}

impl super::ExperimentConfig {
    /// How far `run`'s model drives each route, km, and its recovery trials per route:
    /// [`DriveConfig::primary`] for a Table I model of a primary question's strategy, the
    /// stage's `km_per_route` and `recovery_trials` for every other model (budget-curve runs
    /// included).
    pub fn drive_of(&self, run: &crate::PlannedRun) -> (f64, usize) {
        let primary =
            run.budget.is_none()
                && self.findings.resolve(&self.archs).iter().any(
                    |&(arch, compared, baseline, _)| {
                        arch == run.arch && (run.strategy == compared || run.strategy == baseline)
                    },
                );
        if primary {
            self.drive.primary.of(run.arch)
        } else {
            (self.drive.km_per_route, self.drive.recovery_trials)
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
        let p = &self.primary;
        in_range(
            "drive.primary.pilotnet_km_per_route",
            p.pilotnet_km_per_route,
            up_to_100,
            km,
        )?;
        in_range(
            "drive.primary.resnet18_km_per_route",
            p.resnet18_km_per_route,
            up_to_100,
            km,
        )?;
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
