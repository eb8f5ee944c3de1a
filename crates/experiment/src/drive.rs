//! A trained model drives the simulator in closed loop ([`steerlab_sim::closed_loop`]): the
//! drive of a route, the simulator's own driver on the same route as the reference, and
//! recovery trials from starts off the lane centre. What `steerlab drive` and the study's
//! drive jobs run; the figures are [`steerlab_sim::drive_metrics`].
//!
//! A drive folder holds `drive.json` ([`DriveReport`]) and `drive.csv` (one row per camera
//! frame: [`DRIVE_CSV_HEADER`]), both written atomically. A drive stopped by Ctrl-C writes
//! what it has, with `"partial": true`.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use steerlab_data::PreprocessConfig;
use steerlab_data::atomic::write_atomic;
use steerlab_nn::SteeringModel;
use steerlab_sim::drive_metrics::{DriveMetrics, PENALTY_S, RecoveryMetrics};
use steerlab_sim::{
    ClosedLoop, DriveOptions, DriveStep, Intervention, Pilot, PreparedFrame, SimConfig,
};

/// Schema of `drive.json`.
pub const DRIVE_SCHEMA_VERSION: u32 = 1;

/// File names of a drive folder.
pub mod files {
    pub use steerlab_spec::run::files::{DRIVE_CSV, DRIVE_DIR, DRIVE_JSON};
}

pub use steerlab_spec::run::DRIVE_CSV_HEADER;

/// How long a recovered car must stay inside the band, s.
pub const RECOVERY_HOLD_S: f64 = 1.0;

/// Recovery trials: starts off the lane centre, evenly spaced along the route, cycling
/// through the four sign combinations of offset and heading (the driver's bias off). A trial
/// is recovered when the car's centre is within `within_m` of the lane centre by `within_s`
/// and stays there for [`RECOVERY_HOLD_S`]; its time is when it entered the band.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecoverySpec {
    /// Trials (0: none).
    pub trials: usize,
    /// Start offset magnitude, m.
    pub offset_m: f64,
    /// Start heading magnitude, degrees.
    pub yaw_deg: f64,
    /// Recovered once the car's centre is within this of the lane centre, m.
    pub within_m: f64,
    /// … within this time, s.
    pub within_s: f64,
}

impl Default for RecoverySpec {
    fn default() -> Self {
        Self {
            trials: 20,
            offset_m: 0.5,
            yaw_deg: 3.0,
            within_m: 0.3,
            within_s: 3.0,
        }
    }
}

/// Everything a drive needs besides the model.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveSpec {
    /// The route: domain, road seed (`seed`), frame rate, physics rate, camera, conditions.
    pub sim: SimConfig,
    /// Length, start, actuator and intervention threshold.
    pub options: DriveOptions,
    /// Seconds charged per intervention (NVIDIA: 6).
    pub penalty_s: f64,
    /// Recovery trials.
    pub recovery: RecoverySpec,
}

/// `drive.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriveReport {
    /// [`DRIVE_SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The model's run folder, as given.
    pub model: String,
    /// Its architecture.
    pub arch: String,
    /// Driving side of the route.
    pub domain: steerlab_sim::Domain,
    /// Look of the route when it is not its side's own (`--look`; absent: the side's own).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub look: Option<steerlab_sim::Look>,
    /// Whether the route is drawn from the shared world of both sides (`--shared-world`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub shared_world: bool,
    /// Road seed of the route.
    pub route_seed: u64,
    /// Camera frame rate, Hz.
    pub fps: f64,
    /// Physics rate, Hz.
    pub physics_hz: f64,
    /// The drive's options.
    pub options: DriveOptions,
    /// Seconds charged per intervention.
    pub penalty_s: f64,
    /// The model's drive.
    pub metrics: DriveMetrics,
    /// The simulator's driver's own drive of the route.
    pub reference: DriveMetrics,
    /// The model's interventions.
    pub interventions: Vec<Intervention>,
    /// The recovery trials' settings.
    pub recovery_spec: RecoverySpec,
    /// The model's recovery (none when no trials ran).
    pub recovery: Option<RecoveryMetrics>,
    /// The reference driver's recovery.
    pub reference_recovery: Option<RecoveryMetrics>,
    /// Stopped before the end (Ctrl-C): the figures cover what was driven.
    pub partial: bool,
}

impl DriveReport {
    /// The route's world in words: `left-hand`, `left-hand, us look`, with `, shared world`
    /// when it is drawn from the shared world.
    pub fn world_label(&self) -> String {
        let mut w = match self.look {
            Some(l) => format!("{}, {l} look", self.domain),
            None => self.domain.to_string(),
        };
        if self.shared_world {
            w.push_str(", shared world");
        }
        w
    }

    /// The drive in a few lines for a terminal: km, route, seconds and `frames_per_s` (the
    /// loop's measured speed), autonomy with interventions per km and their interval, the
    /// reference driver's autonomy, offsets, time over a line by side, and the recovery
    /// trials when they ran. Each line ends with a newline.
    pub fn summary(&self, frames_per_s: f64) -> String {
        let (m, r) = (&self.metrics, &self.reference);
        let mut text = format!(
            "{}: {:.2} km of {} route {} in {:.0} s ({:.0} frames/s){}\n\
             autonomy {:.1} % ({} interventions, {:.2} /km [{:.2}, {:.2}]); reference driver {:.1} %\n\
             |offset| mean {:.2} m, p95 {:.2} m; over a line {:.1} s median side, {:.1} s shoulder side\n",
            self.model,
            m.km,
            self.world_label(),
            self.route_seed,
            m.elapsed_s,
            frames_per_s,
            if self.partial {
                " — PARTIAL (stopped)"
            } else {
                ""
            },
            m.autonomy_pct,
            m.interventions,
            m.interventions_per_km.rate,
            m.interventions_per_km.lo,
            m.interventions_per_km.hi,
            r.autonomy_pct,
            m.offset_mean_abs_m,
            m.offset_p95_abs_m,
            m.over_line_median_s,
            m.over_line_shoulder_s,
        );
        if let (Some(rc), Some(rr)) = (&self.recovery, &self.reference_recovery) {
            text += &format!(
                "recovery {} of {} ({:.0} % [{:.0}, {:.0}]); reference {} of {}\n",
                rc.recovered,
                rc.trials,
                100.0 * rc.share.rate,
                100.0 * rc.share.lo,
                100.0 * rc.share.hi,
                rr.recovered,
                rr.trials
            );
        }
        text
    }
}

/// One camera frame of the model's drive, for a movie.
pub struct DriveFrame<'a> {
    /// The car's state at the frame.
    pub step: &'a DriveStep,
    /// What the camera saw.
    pub frame: &'a PreparedFrame,
    /// The model's command after it.
    pub model_deg: f64,
    /// Interventions so far.
    pub interventions: usize,
}

/// The model's prediction for one prepared YUV frame, degrees.
fn predict(model: &SteeringModel, frame: &PreparedFrame, device: tch::Device) -> Result<f64> {
    let x = tch::Tensor::from_slice(&frame.yuv)
        .view([1, 3, frame.height as i64, frame.width as i64])
        .to_device(device);
    Ok(model
        .predict_deg(&steerlab_nn::normalize_batch(&x))?
        .double_value(&[0, 0]))
}

/// Checks that the simulator's frames, prepared as `pre`, are what `model` takes.
pub fn check_preprocessing(pre: &PreprocessConfig, what: &str) -> Result<()> {
    let (w, h) = (
        steerlab_nn::model::INPUT_WIDTH as u32,
        steerlab_nn::model::INPUT_HEIGHT as u32,
    );
    if pre.width != w || pre.height != h {
        bail!(
            "{what} prepares {}×{} frames, but the model takes {w}×{h} (YUV): the simulator \
             renders frames prepared as the run's training data, which this model cannot read",
            pre.width,
            pre.height
        );
    }
    Ok(())
}

/// Drives `model` (its frames prepared as `pre`) over `spec`'s route, then the reference
/// driver and the recovery trials. `on_frame` sees every frame of the model's drive (for a
/// movie); `stop` ends the drive early (the report is then `partial`).
pub fn drive(
    model: &SteeringModel,
    model_name: &str,
    pre: &PreprocessConfig,
    spec: &DriveSpec,
    device: tch::Device,
    stop: Option<&AtomicBool>,
    on_frame: &mut dyn FnMut(DriveFrame<'_>) -> Result<()>,
) -> Result<(DriveReport, Vec<(DriveStep, f64)>)> {
    check_preprocessing(pre, model_name)?;
    let stopped = || stop.is_some_and(|s| s.load(Ordering::Relaxed));
    let mut cl = ClosedLoop::new(&spec.sim, pre, &spec.options, Pilot::Model)?;
    let mut steps: Vec<(DriveStep, f64)> = Vec::new();
    let mut partial = false;
    while let Some(step) = cl.next_frame() {
        if stopped() {
            partial = true;
            break;
        }
        let frame = cl.render().expect("a frame after next_frame");
        let deg = predict(model, &frame, device)?;
        cl.command(deg);
        on_frame(DriveFrame {
            step: &step,
            frame: &frame,
            model_deg: deg,
            interventions: cl.interventions().len(),
        })?;
        steps.push((step, deg));
    }
    let interventions = cl.interventions().to_vec();
    let only: Vec<DriveStep> = steps.iter().map(|s| s.0).collect();
    let metrics = DriveMetrics::of(&only, &interventions, spec.sim.fps, spec.penalty_s);
    let reference = reference_drive(spec)?;
    let (recovery, reference_recovery) = if partial || spec.recovery.trials == 0 {
        (None, None)
    } else {
        let mut model_pilot = |frame: &PreparedFrame| predict(model, frame, device);
        (
            Some(recovery(spec, pre, Some(&mut model_pilot), stop)?),
            Some(recovery(spec, pre, None, stop)?),
        )
    };
    let report = DriveReport {
        schema_version: DRIVE_SCHEMA_VERSION,
        model: model_name.to_string(),
        arch: model.arch().to_string(),
        domain: spec.sim.domain,
        look: spec.sim.look,
        shared_world: spec.sim.shared_world,
        route_seed: spec.sim.seed,
        fps: spec.sim.fps,
        physics_hz: spec.sim.physics_hz,
        options: spec.options.clone(),
        penalty_s: spec.penalty_s,
        metrics,
        reference,
        interventions,
        recovery_spec: spec.recovery.clone(),
        recovery,
        reference_recovery,
        partial: partial || stopped(),
    };
    Ok((report, steps))
}

/// The reference driver's own drive of the route.
fn reference_drive(spec: &DriveSpec) -> Result<DriveMetrics> {
    let mut cl = ClosedLoop::new(
        &spec.sim,
        &PreprocessConfig::default(),
        &spec.options,
        Pilot::Driver,
    )?;
    let mut steps = Vec::new();
    while let Some(s) = cl.next_frame() {
        steps.push(s);
    }
    Ok(DriveMetrics::of(
        &steps,
        cl.interventions(),
        spec.sim.fps,
        spec.penalty_s,
    ))
}

/// The model as a pilot: its command for a camera frame, degrees.
type FramePilot<'a> = &'a mut dyn FnMut(&PreparedFrame) -> Result<f64>;

/// Recovery trials of `pilot` (the model), or of the reference driver when `None`.
fn recovery(
    spec: &DriveSpec,
    pre: &PreprocessConfig,
    mut pilot: Option<FramePilot<'_>>,
    stop: Option<&AtomicBool>,
) -> Result<RecoveryMetrics> {
    let r = &spec.recovery;
    let n = r.trials;
    let route_m = spec.options.km * 1000.0;
    let mut times = Vec::with_capacity(n);
    for i in 0..n {
        if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            break;
        }
        let sign = |b: bool| if b { 1.0 } else { -1.0 };
        let opts = DriveOptions {
            // A few seconds of road at highway speed, then the trial ends.
            km: (r.within_s + RECOVERY_HOLD_S + 1.0) * 40.0 / 1000.0,
            start_s_m: spec.options.start_s_m + route_m * (i as f64 + 0.5) / n as f64,
            start_offset_m: sign(i % 2 == 0) * r.offset_m,
            start_yaw_deg: sign((i / 2) % 2 == 0) * r.yaw_deg,
            driver_bias: false,
            ..spec.options.clone()
        };
        let kind = if pilot.is_some() {
            Pilot::Model
        } else {
            Pilot::Driver
        };
        let mut cl = ClosedLoop::new(&spec.sim, pre, &opts, kind)?;
        // Back: inside the band by `within_s` and still inside `RECOVERY_HOLD_S` later (a car
        // that only swings through the centre has not recovered).
        let mut entered: Option<f64> = None;
        let mut back = None;
        while let Some(step) = cl.next_frame() {
            if !cl.interventions().is_empty() {
                break;
            }
            if step.lateral_offset_m.abs() <= r.within_m {
                let t = *entered.get_or_insert(step.t_s);
                if step.t_s - t >= RECOVERY_HOLD_S {
                    back = Some(t);
                    break;
                }
            } else {
                entered = None;
                if step.t_s > r.within_s {
                    break;
                }
            }
            if let Some(p) = pilot.as_mut() {
                let frame = cl.render().expect("a frame after next_frame");
                cl.command(p(&frame)?);
            }
        }
        times.push(back);
    }
    Ok(RecoveryMetrics::of(
        &times, r.offset_m, r.yaw_deg, r.within_m, r.within_s,
    ))
}

/// Writes `drive.json` and `drive.csv` into `out` (created), atomically.
pub fn write_drive(out: &Path, report: &DriveReport, steps: &[(DriveStep, f64)]) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut csv = Vec::with_capacity(steps.len() * 96);
    writeln!(csv, "{DRIVE_CSV_HEADER}")?;
    for (s, model_deg) in steps {
        writeln!(
            csv,
            "{:.4},{:.3},{:.4},{:.4},{:.3},{:.4},{:.4},{:.4},{},{}",
            s.t_s,
            s.distance_m,
            s.lateral_offset_m,
            s.heading_error_deg,
            s.speed_mps,
            s.steering_deg,
            model_deg,
            s.reference_deg,
            s.over_line.map_or(String::new(), |l| l.to_string()),
            s.interventions
        )?;
    }
    write_atomic(&out.join(files::DRIVE_CSV), &csv)?;
    let json = serde_json::to_string_pretty(report)? + "\n";
    write_atomic(&out.join(files::DRIVE_JSON), json.as_bytes())?;
    Ok(())
}

/// Default seconds per intervention, re-exported for callers.
pub const DEFAULT_PENALTY_S: f64 = PENALTY_S;

/// The folder of a study run's drive of `route`: `RUN/drive/route-<seed>/`.
pub fn study_drive_dir(
    dir: &Path,
    planned: &steerlab_study::PlannedRun,
    route: u64,
) -> std::path::PathBuf {
    dir.join(planned.dir())
        .join(files::DRIVE_DIR)
        .join(format!("route-{route}"))
}

/// The drive of `route` in the study `cfg`: left-hand (the target's side and look when it
/// sets them), the target side's conditions, the drive stage's length, frame rate and
/// recovery trials, NVIDIA's 6 s penalty.
pub fn study_spec(cfg: &steerlab_study::ExperimentConfig, route: u64) -> DriveSpec {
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

/// The drive of `route` in `world` of the side × look ablation: [`study_spec`] in that world,
/// drawn from the shared world of both sides.
pub fn ablation_spec(
    cfg: &steerlab_study::ExperimentConfig,
    route: u64,
    world: steerlab_study::World,
) -> DriveSpec {
    let spec = study_spec(cfg, route);
    DriveSpec {
        sim: world.sim_config(spec.sim.clone()),
        ..spec
    }
}

fn study_spec_of(cfg: &steerlab_study::ExperimentConfig, sim: SimConfig) -> DriveSpec {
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

/// The drive job of `planned`: its best model drives every route of the drive stage;
/// `RUN/drive/route-<seed>/drive.json` and `drive.csv` each. Stopped (Ctrl-C), it fails
/// without writing the route in progress (a rerun drives it again).
pub(crate) fn study_drive_job(
    cfg: &steerlab_study::ExperimentConfig,
    dir: &Path,
    planned: &steerlab_study::PlannedRun,
    device: tch::Device,
    stop: &AtomicBool,
) -> Result<()> {
    let (model, pre) = study_model(cfg, dir, planned, device)?;
    let name = planned.dir();
    drive_routes(cfg, &model, &name, &pre, device, stop, |route| {
        (study_spec(cfg, route), study_drive_dir(dir, planned, route))
    })
}

/// `planned`'s best model and the preprocessing of the study's target data, which its drives
/// render camera frames with.
pub(crate) fn study_model(
    cfg: &steerlab_study::ExperimentConfig,
    dir: &Path,
    planned: &steerlab_study::PlannedRun,
    device: tch::Device,
) -> Result<(SteeringModel, PreprocessConfig)> {
    let best = dir
        .join(planned.dir())
        .join(steerlab_spec::run::files::BEST);
    let (model, _) = steerlab_nn::load_model(&best, device)
        .with_context(|| format!("loading {}", best.display()))?;
    let data = dir.join(steerlab_study::jobs::DataPaths::of(cfg).target);
    let pre = steerlab_data::SteerDataset::open_unverified(&data)
        .with_context(|| format!("reading {}", data.display()))?
        .meta()
        .preprocessing
        .clone();
    Ok((model, pre))
}

/// Drives every route of the drive stage with `model`: `spec_and_dir(route)` gives the
/// route's drive and the folder its `drive.json` and `drive.csv` go to.
pub(crate) fn drive_routes(
    cfg: &steerlab_study::ExperimentConfig,
    model: &SteeringModel,
    name: &str,
    pre: &PreprocessConfig,
    device: tch::Device,
    stop: &AtomicBool,
    spec_and_dir: impl Fn(u64) -> (DriveSpec, std::path::PathBuf),
) -> Result<()> {
    for &route in &cfg.drive.routes {
        let (spec, out) = spec_and_dir(route);
        let (report, steps) = drive(model, name, pre, &spec, device, Some(stop), &mut |_| Ok(()))?;
        if report.partial {
            bail!("stopped while driving route {route}");
        }
        write_drive(&out, &report, &steps)?;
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

/// Reads a run's `drive.json` of `route`.
pub fn read_drive(path: &Path) -> Result<DriveReport> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// The pooled driving figures of `planned`'s drives of the study's routes.
pub(crate) fn study_drive_summary(
    cfg: &steerlab_study::ExperimentConfig,
    dir: &Path,
    planned: &steerlab_study::PlannedRun,
) -> Result<DriveSummary> {
    drive_summary(cfg, |route| study_drive_dir(dir, planned, route))
}

/// The pooled driving figures of the drives of the study's routes in the folders
/// `dir_of(route)`.
pub(crate) fn drive_summary(
    cfg: &steerlab_study::ExperimentConfig,
    dir_of: impl Fn(u64) -> std::path::PathBuf,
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
    fn frames_the_model_cannot_read_are_refused_naming_both_sizes() {
        let small = PreprocessConfig {
            width: 100,
            height: 34,
            ..PreprocessConfig::default()
        };
        let e = check_preprocessing(&small, "runs/x")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("runs/x") && e.contains("100×34") && e.contains("200×66"),
            "{e}"
        );
        assert!(check_preprocessing(&PreprocessConfig::default(), "runs/x").is_ok());
    }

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
