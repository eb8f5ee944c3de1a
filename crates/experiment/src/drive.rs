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

pub use crate::drive_outputs::check_outputs;
use crate::error::{Result, ResultExt, bail};
pub use crate::jobs::drive::{DriveSummary, ablation_spec, study_drive_dir, study_spec};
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

/// Reads a run's `drive.json` of `route`.
pub fn read_drive(path: &Path) -> Result<DriveReport> {
    crate::jobs::read_json(path)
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
}
