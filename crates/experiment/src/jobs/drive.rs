//! The drive jobs: a study model drives every route of the drive stage in closed loop
//! ([`crate::drive::drive`]); and the pooled driving figures of a model's drives, read back
//! for the report.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use steerlab_data::PreprocessConfig;
use steerlab_nn::SteeringModel;
use steerlab_sim::drive_metrics::PENALTY_S;
use steerlab_sim::{DriveOptions, SimConfig};
use steerlab_study::{ExperimentConfig, PlannedRun};

use super::Ctx;
use crate::drive::{DriveSpec, RecoverySpec, drive_fleet, files, read_drive, write_drive};
use crate::error::{Result, ResultExt, bail};

/// The folder of a study run's drive of `route`: `RUN/drive/route-<seed>/`.
pub fn study_drive_dir(dir: &Path, planned: &PlannedRun, route: u64) -> PathBuf {
    dir.join(planned.dir())
        .join(files::DRIVE_DIR)
        .join(format!("route-{route}"))
}

/// The drive of `route` in the study `cfg`: left-hand (the target's side and look when it
/// sets them), the target side's conditions, the drive stage's length, frame rate and
/// recovery trials, NVIDIA's 6 s penalty.
pub fn study_spec(cfg: &ExperimentConfig, route: u64) -> DriveSpec {
    let side = cfg.target.side.unwrap_or(steerlab_sim::Domain::LeftHand);
    let sim = SimConfig {
        domain: side,
        seed: route,
        fps: cfg.drive.fps,
        conditions: cfg.target.conditions.clone(),
        ..SimConfig::default()
    }
    .with_look(cfg.target.look.unwrap_or(side.default_look()));
    study_spec_of(cfg, sim)
}

/// The drive of `route` by `planned`'s model: [`study_spec`] at the model's own length and
/// recovery trials ([`ExperimentConfig::drive_of`]: the primary questions' models farther).
pub fn study_spec_for(cfg: &ExperimentConfig, planned: &PlannedRun, route: u64) -> DriveSpec {
    let (km, trials) = cfg.drive_of(planned);
    let spec = study_spec(cfg, route);
    DriveSpec {
        options: DriveOptions { km, ..spec.options },
        recovery: RecoverySpec {
            trials,
            ..spec.recovery
        },
        ..spec
    }
}

/// The drive of `route` in `world` of the side × look ablation: [`study_spec`] in that world,
/// drawn from the shared world of both sides.
pub fn ablation_spec(
    cfg: &ExperimentConfig,
    route: u64,
    world: steerlab_study::World,
) -> DriveSpec {
    let spec = study_spec(cfg, route);
    DriveSpec {
        sim: world.sim_config(spec.sim.clone()),
        ..spec
    }
}

fn study_spec_of(cfg: &ExperimentConfig, sim: SimConfig) -> DriveSpec {
    DriveSpec {
        sim,
        options: DriveOptions {
            km: cfg.drive.km_per_route,
            ..DriveOptions::default()
        },
        penalty_s: PENALTY_S,
        recovery: RecoverySpec {
            trials: cfg.drive.recovery_trials,
            ..RecoverySpec::default()
        },
    }
}

/// The drive job of `planned`: its best model drives every route of the drive stage, all at
/// once in lockstep; `RUN/drive/route-<seed>/drive.json` and `drive.csv` each. Stopped
/// (Ctrl-C), it fails without writing them (a rerun drives them again).
pub(crate) fn run(ctx: &Ctx<'_>, planned: &PlannedRun) -> Result<()> {
    let (cfg, dir, device, stop) = (ctx.cfg, ctx.dir, ctx.device, ctx.stop);
    let (model, pre) = study_model(cfg, dir, planned, device)?;
    let name = planned.dir();
    drive_routes(cfg, &model, &name, &pre, device, stop, |route| {
        (
            study_spec_for(cfg, planned, route),
            study_drive_dir(dir, planned, route),
        )
    })
}

/// `planned`'s best model and the preprocessing of the study's target data, which its drives
/// render camera frames with.
pub(crate) fn study_model(
    cfg: &ExperimentConfig,
    dir: &Path,
    planned: &PlannedRun,
    device: tch::Device,
) -> Result<(SteeringModel, PreprocessConfig)> {
    let best = dir
        .join(planned.dir())
        .join(steerlab_spec::run::files::BEST);
    let (model, _) = steerlab_nn::load_model(&best, device)
        .with_context(|| format!("loading {}", best.display()))?;
    let data = dir.join(steerlab_study::jobs::DataPaths::of(cfg).target(planned.seed));
    let pre = steerlab_data::SteerDataset::open_unverified(&data)
        .with_context(|| format!("reading {}", data.display()))?
        .meta()
        .preprocessing
        .clone();
    Ok((model, pre))
}

/// Drives every route of the drive stage with `model`, all at once in lockstep
/// ([`drive_fleet`]): `spec_and_dir(route)` gives the route's drive and the folder its
/// `drive.json` and `drive.csv` go to. Stopped, it writes none of them.
pub(crate) fn drive_routes(
    cfg: &ExperimentConfig,
    model: &SteeringModel,
    name: &str,
    pre: &PreprocessConfig,
    device: tch::Device,
    stop: &AtomicBool,
    spec_and_dir: impl Fn(u64) -> (DriveSpec, PathBuf),
) -> Result<()> {
    let (specs, dirs): (Vec<DriveSpec>, Vec<PathBuf>) =
        cfg.drive.routes.iter().map(|&r| spec_and_dir(r)).unzip();
    let drives = drive_fleet(model, name, pre, &specs, device, Some(stop), &mut |_, _| {
        Ok(())
    })?;
    if drives.iter().any(|(r, _)| r.partial) {
        bail!("stopped while driving routes {:?}", cfg.drive.routes);
    }
    for ((report, steps), out) in drives.iter().zip(&dirs) {
        write_drive(out, report, steps)?;
    }
    Ok(())
}

/// A study run's driving figures over all its routes pooled, and per route.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveSummary {
    /// NVIDIA autonomy of the pooled drives, %.
    pub autonomy_pct: f64,
    /// Interventions per km of the pooled drives.
    pub interventions_per_km: f64,
    /// Km driven.
    pub km: f64,
    /// Each route's drive, in the study's route order.
    pub routes: Vec<steerlab_study::RouteDrive>,
}

/// The pooled driving figures of `planned`'s drives of the study's routes.
pub(crate) fn study_drive_summary(
    cfg: &ExperimentConfig,
    dir: &Path,
    planned: &PlannedRun,
) -> Result<DriveSummary> {
    drive_summary(cfg, |route| study_drive_dir(dir, planned, route))
}

/// The pooled driving figures of the drives of the study's routes in the folders
/// `dir_of(route)`.
pub(crate) fn drive_summary(
    cfg: &ExperimentConfig,
    dir_of: impl Fn(u64) -> PathBuf,
) -> Result<DriveSummary> {
    let (mut n, mut secs, mut km) = (0u64, 0.0, 0.0);
    let mut routes = Vec::with_capacity(cfg.drive.routes.len());
    for &route in &cfg.drive.routes {
        let r = read_drive(&dir_of(route).join(files::DRIVE_JSON))?;
        n += r.metrics.interventions;
        secs += r.metrics.elapsed_s;
        km += r.metrics.km;
        routes.push(steerlab_study::RouteDrive {
            route,
            km: r.metrics.km,
            elapsed_s: r.metrics.elapsed_s,
            interventions: r.metrics.interventions,
            autonomy_pct: r.metrics.autonomy_pct,
        });
    }
    Ok(DriveSummary {
        autonomy_pct: steerlab_sim::drive_metrics::autonomy_pct(n, secs, PENALTY_S),
        interventions_per_km: if km > 0.0 { n as f64 / km } else { 0.0 },
        km,
        routes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_study_drives_left_hand_routes_at_its_settings() {
        let cfg = steerlab_study::ExperimentConfig::default();
        let s = study_spec(&cfg, 1003);
        assert_eq!(s.sim.domain, steerlab_sim::Domain::LeftHand);
        assert_eq!(s.sim.seed, 1003);
        assert_eq!(s.options.km, cfg.drive.km_per_route);
        assert_eq!(s.penalty_s, 6.0);
        assert_eq!(s.options.intervention_threshold_m, 1.0);
    }
}
