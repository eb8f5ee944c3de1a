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
pub use crate::jobs::drive::{
    DriveSummary, ablation_spec, study_drive_dir, study_spec, study_spec_for,
};
use serde::{Deserialize, Serialize};
use steerlab_data::PreprocessConfig;
use steerlab_data::atomic::write_atomic;
use steerlab_nn::{BatchPredictor, SteeringModel};
use steerlab_sim::drive_metrics::{DriveMetrics, PENALTY_S, RecoveryMetrics};
use steerlab_sim::fleet::Fleet;
use steerlab_sim::{
    ClosedLoop, DriveOptions, DriveStep, Intervention, Pilot, PreparedFrame, SimConfig,
};

use crate::lockstep::{self, FleetCar, ModelCar, RecoveryCar};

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

impl DriveSpec {
    /// The same drive on the route of road seed `seed`.
    pub fn with_route(&self, seed: u64) -> Self {
        Self {
            sim: SimConfig {
                seed,
                ..self.sim.clone()
            },
            ..self.clone()
        }
    }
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
             autonomy {:.1} % ({} interventions{}, {:.2} /km [{:.2}, {:.2}]); reference driver {:.1} %\n\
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
            unusual_interventions(m),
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
/// driver and the recovery trials: [`drive_fleet`] with one car (the same bytes as that
/// route driven with others). `on_frame` sees every frame of the model's drive (for a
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
    let specs = std::slice::from_ref(spec);
    let mut all = drive_fleet(model, model_name, pre, specs, device, stop, &mut |_, f| {
        on_frame(f)
    })?;
    Ok(all.pop().expect("one drive per route"))
}

/// A route's drive: its report and its frames with the model's commands.
pub type RouteDrive = (DriveReport, Vec<(DriveStep, f64)>);

/// Drives `model` over every route of `specs` at once, in lockstep ([`crate::lockstep`]:
/// one batched forward pass per step, rendering over libtorch's thread count), then the
/// reference driver on each route, then every recovery trial of every route as one more
/// lockstep fleet. `on_frame(i, frame)` sees every frame of route `i`'s drive; `stop` ends
/// the drives early (every report is then `partial`, without recovery). Errors before
/// driving: frames the model cannot read, a route's bad setting (naming the route), more
/// cars than the memory free holds.
pub fn drive_fleet(
    model: &SteeringModel,
    model_name: &str,
    pre: &PreprocessConfig,
    specs: &[DriveSpec],
    device: tch::Device,
    stop: Option<&AtomicBool>,
    on_frame: &mut dyn FnMut(usize, DriveFrame<'_>) -> Result<()>,
) -> Result<Vec<RouteDrive>> {
    check_preprocessing(pre, model_name)?;
    let fleet = Fleet::new(usize::try_from(tch::get_num_threads()).unwrap_or(1))?;
    let mut predictor = BatchPredictor::new(model, device);
    let (cars, done) = model_drives(specs, pre, &mut predictor, &fleet, stop, on_frame)?;
    let stopped = || !done || stop.is_some_and(|s| s.load(Ordering::Relaxed));
    let mut refs: Vec<&DriveSpec> = specs.iter().collect();
    let references = fleet.map(&mut refs, |spec| reference_drive(spec));
    let (recovery, reference_recovery) = if stopped() {
        (vec![None; specs.len()], vec![None; specs.len()])
    } else {
        recovery_fleet(specs, pre, &mut predictor, &fleet, stop)?
    };
    let partial = stopped();
    let mut out = Vec::with_capacity(specs.len());
    for ((((spec, (_, car)), reference), recovery), reference_recovery) in specs
        .iter()
        .zip(cars)
        .zip(references)
        .zip(recovery)
        .zip(reference_recovery)
    {
        let (steps, interventions) = car.finish();
        let only: Vec<DriveStep> = steps.iter().map(|s| s.0).collect();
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
            metrics: DriveMetrics::of(&only, &interventions, spec.sim.fps, spec.penalty_s),
            reference: reference?,
            interventions,
            recovery_spec: spec.recovery.clone(),
            recovery,
            reference_recovery,
            partial,
        };
        out.push((report, steps));
    }
    Ok(out)
}

/// The model's drives of `specs` in lockstep; `false`: stopped first.
fn model_drives(
    specs: &[DriveSpec],
    pre: &PreprocessConfig,
    predictor: &mut BatchPredictor<'_>,
    fleet: &Fleet,
    stop: Option<&AtomicBool>,
    on_frame: &mut dyn FnMut(usize, DriveFrame<'_>) -> Result<()>,
) -> Result<(Vec<(usize, ModelCar)>, bool)> {
    let loops = new_loops(
        fleet,
        specs,
        |s| (s.sim.clone(), s.options.clone()),
        pre,
        Pilot::Model,
    )?;
    let mut cars: Vec<(usize, ModelCar)> =
        loops.into_iter().map(ModelCar::new).enumerate().collect();
    let done = lockstep::run(&mut cars, predictor, fleet, stop, &mut |(i, car), deg| {
        let (step, frame, interventions) = car.current().expect("a frame before a command");
        on_frame(
            *i,
            DriveFrame {
                step,
                frame,
                model_deg: deg,
                interventions,
            },
        )
    })?;
    Ok((cars, done))
}

impl FleetCar for (usize, ModelCar) {
    fn advance(&mut self) -> bool {
        self.1.advance()
    }
    fn frame(&self) -> &PreparedFrame {
        self.1.frame()
    }
    fn command(&mut self, steering_deg: f64) {
        self.1.command(steering_deg);
    }
}

/// The closed loops of `items` (`what(item)`: its route and options), built on the fleet's
/// threads, after a check that they fit in memory (measured on the first). A bad setting's
/// error names the route.
fn new_loops<T: Sync>(
    fleet: &Fleet,
    items: &[T],
    what: impl Fn(&T) -> (SimConfig, DriveOptions) + Sync,
    pre: &PreprocessConfig,
    pilot: Pilot,
) -> Result<Vec<ClosedLoop>> {
    let build = |item: &&T| {
        let (sim, opts) = what(item);
        ClosedLoop::new(&sim, pre, &opts, pilot)
            .map_err(crate::error::Error::from)
            .with_context(|| format!("route {}", sim.seed))
    };
    let mut refs: Vec<&T> = items.iter().collect();
    let Some(first) = refs.first() else {
        return Ok(Vec::new());
    };
    let before = lockstep::resident_bytes();
    let first = build(first)?;
    if let (Some(a), Some(b)) = (before, lockstep::resident_bytes()) {
        // The car as built, and the frames its drive will keep (at 20 m/s, slower than
        // any route's speed profile).
        let (sim, opts) = what(refs[0]);
        let frames = opts.km * 1000.0 / 20.0 * sim.fps;
        let steps = frames as u64 * std::mem::size_of::<(DriveStep, f64)>() as u64;
        let per_car = b.saturating_sub(a).max(1) + steps;
        lockstep::check_memory(
            items.len(),
            per_car,
            steerlab_nn::memory::free_bytes(tch::Device::Cpu),
        )?;
    }
    let mut loops = vec![first];
    for l in fleet.map(&mut refs[1..], |item| build(item)) {
        loops.push(l?);
    }
    Ok(loops)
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

/// Per route, its recovery trials' figures (none without trials).
type Recoveries = Vec<Option<RecoveryMetrics>>;

/// Recovery trials at once.
const RECOVERY_WAVE: usize = 4 * steerlab_nn::DRIVE_BATCH;

/// The recovery trials of every route: the model's as lockstep fleets of at most
/// [`RECOVERY_WAVE`] trials, the reference driver's on the fleet's threads. Per route: the
/// model's and the driver's (none when the route has no trials).
fn recovery_fleet(
    specs: &[DriveSpec],
    pre: &PreprocessConfig,
    predictor: &mut BatchPredictor<'_>,
    fleet: &Fleet,
    stop: Option<&AtomicBool>,
) -> Result<(Recoveries, Recoveries)> {
    let trials: Vec<(usize, DriveOptions)> = specs
        .iter()
        .enumerate()
        .flat_map(|(i, s)| trial_options(s).into_iter().map(move |o| (i, o)))
        .collect();
    let mut model_times: Vec<Vec<Option<f64>>> = vec![Vec::new(); specs.len()];
    for wave in trials.chunks(RECOVERY_WAVE) {
        let what = |(i, o): &(usize, DriveOptions)| (specs[*i].sim.clone(), o.clone());
        let mut cars: Vec<RecoveryCar> = new_loops(fleet, wave, what, pre, Pilot::Model)?
            .into_iter()
            .zip(wave)
            .map(|(cl, (i, _))| {
                let r = &specs[*i].recovery;
                RecoveryCar::new(cl, r.within_m, r.within_s, true)
            })
            .collect();
        if !lockstep::run(&mut cars, predictor, fleet, stop, &mut |_, _| Ok(()))? {
            return Ok((vec![None; specs.len()], vec![None; specs.len()]));
        }
        for (car, (i, _)) in cars.iter().zip(wave) {
            model_times[*i].push(car.time_back());
        }
    }
    let mut driver: Vec<&(usize, DriveOptions)> = trials.iter().collect();
    let driver_times = fleet.map(&mut driver, |(i, o)| -> Result<Option<f64>> {
        let s = &specs[*i];
        let cl = ClosedLoop::new(&s.sim, pre, o, Pilot::Driver)?;
        Ok(RecoveryCar::new(cl, s.recovery.within_m, s.recovery.within_s, false).run_alone())
    });
    let mut ref_times: Vec<Vec<Option<f64>>> = vec![Vec::new(); specs.len()];
    for (t, (i, _)) in driver_times.into_iter().zip(&trials) {
        ref_times[*i].push(t?);
    }
    let metrics = |times: Vec<Vec<Option<f64>>>| -> Recoveries {
        specs
            .iter()
            .zip(times)
            .map(|(s, t)| {
                let r = &s.recovery;
                (r.trials > 0)
                    .then(|| RecoveryMetrics::of(&t, r.offset_m, r.yaw_deg, r.within_m, r.within_s))
            })
            .collect()
    };
    Ok((metrics(model_times), metrics(ref_times)))
}

/// The drive options of `spec`'s recovery trials: starts off the lane centre, evenly spaced
/// along the route, cycling through the four sign combinations of offset and heading, the
/// driver's bias off, a few seconds of road each.
fn trial_options(spec: &DriveSpec) -> Vec<DriveOptions> {
    let r = &spec.recovery;
    let n = r.trials;
    let route_m = spec.options.km * 1000.0;
    let sign = |b: bool| if b { 1.0 } else { -1.0 };
    (0..n)
        .map(|i| DriveOptions {
            // A few seconds of road at highway speed, then the trial ends.
            km: (r.within_s + RECOVERY_HOLD_S + 1.0) * 40.0 / 1000.0,
            start_s_m: spec.options.start_s_m + route_m * (i as f64 + 0.5) / n as f64,
            start_offset_m: sign(i % 2 == 0) * r.offset_m,
            start_yaw_deg: sign((i / 2) % 2 == 0) * r.yaw_deg,
            driver_bias: false,
            ..spec.options.clone()
        })
        .collect()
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

/// The folder of route `seed` in the output folder of a drive of several routes:
/// `OUT/route-<seed>/` (the study's layout).
pub fn route_dir(out: &Path, seed: u64) -> std::path::PathBuf {
    out.join(format!("route-{seed}"))
}

/// Writes every route's `drive.json` and `drive.csv` into [`route_dir`] of `out`.
pub fn write_fleet(out: &Path, drives: &[RouteDrive]) -> Result<()> {
    for (report, steps) in drives {
        write_drive(&route_dir(out, report.route_seed), report, steps)?;
    }
    Ok(())
}

/// Writes the drives of `steerlab drive` into `out` and says what they did: several routes
/// (`fleet`) as `out/route-<seed>/` with [`fleet_summary`], one route as `out/drive.json`
/// and `drive.csv` with [`DriveReport::summary`]; then `wrote …`. `frames_per_s` is the loop's
/// measured speed, summed over the cars.
pub fn write_drives(
    out: &Path,
    drives: &[RouteDrive],
    fleet: bool,
    frames_per_s: f64,
) -> Result<String> {
    if fleet {
        write_fleet(out, drives)?;
        return Ok(fleet_summary(drives, frames_per_s) + &format!("wrote {}", out.display()));
    }
    let (report, steps) = &drives[0];
    write_drive(out, report, steps)?;
    let json = out.join(files::DRIVE_JSON);
    Ok(report.summary(frames_per_s) + &format!("wrote {}", json.display()))
}

/// Several routes' drives in a few lines for a terminal: one line per route (km, autonomy,
/// interventions, recovery), then the total with `frames_per_s` (the loop's measured speed,
/// summed over the cars). Each line ends with a newline.
pub fn fleet_summary(drives: &[RouteDrive], frames_per_s: f64) -> String {
    let mut text = String::new();
    let (mut km, mut n, mut secs) = (0.0, 0, 0.0);
    for (r, _) in drives {
        let m = &r.metrics;
        text += &format!(
            "route {}: {:.2} km, autonomy {:.1} % ({} interventions{}){}{}\n",
            r.route_seed,
            m.km,
            m.autonomy_pct,
            m.interventions,
            unusual_interventions(m),
            r.recovery.as_ref().map_or(String::new(), |rc| format!(
                ", recovered {} of {}",
                rc.recovered, rc.trials
            )),
            if r.partial {
                " — PARTIAL (stopped)"
            } else {
                ""
            },
        );
        (km, n, secs) = (km + m.km, n + m.interventions, secs + m.elapsed_s);
    }
    let model = drives.first().map_or("", |(r, _)| r.model.as_str());
    text += &format!(
        "{model}: {} routes, {km:.2} km in {secs:.0} s simulated ({frames_per_s:.0} frames/s): \
         autonomy {:.1} %, {n} interventions\n",
        drives.len(),
        steerlab_sim::drive_metrics::autonomy_pct(n, secs, DEFAULT_PENALTY_S),
    );
    text
}

/// `", 2 off the road, 1 steering not a number"` when some interventions were not lane
/// departures; empty otherwise.
fn unusual_interventions(m: &DriveMetrics) -> String {
    let mut t = String::new();
    if m.interventions_off_road > 0 {
        t += &format!(", {} off the road", m.interventions_off_road);
    }
    if m.interventions_nan_steering > 0 {
        t += &format!(", {} steering not a number", m.interventions_nan_steering);
    }
    t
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

    use steerlab_nn::{Arch, ModelConfig};

    fn spec(seed: u64, km: f64, trials: usize) -> DriveSpec {
        DriveSpec {
            sim: SimConfig {
                domain: steerlab_sim::Domain::LeftHand,
                seed,
                fps: 26.0,
                ..SimConfig::default()
            },
            options: DriveOptions {
                km,
                ..DriveOptions::default()
            },
            penalty_s: PENALTY_S,
            recovery: RecoverySpec {
                trials,
                ..RecoverySpec::default()
            },
        }
    }

    /// The bytes of `drive.json` and `drive.csv` of each drive.
    fn bytes(drives: &[RouteDrive]) -> Vec<(Vec<u8>, Vec<u8>)> {
        let dir = tempfile::tempdir().unwrap();
        drives
            .iter()
            .map(|(r, s)| {
                write_drive(dir.path(), r, s).unwrap();
                let read = |f| std::fs::read(dir.path().join(f)).unwrap();
                (read(files::DRIVE_JSON), read(files::DRIVE_CSV))
            })
            .collect()
    }

    /// Route `seed` driven alone and as car `at` of `routes` (each `km`, `trials` recovery
    /// trials): the same bytes.
    fn alone_and_among_others(arch: Arch, routes: &[u64], at: usize, km: f64, trials: usize) {
        tch::manual_seed(11);
        let model = ModelConfig::new(arch).init(tch::Device::Cpu).unwrap();
        let pre = PreprocessConfig::default();
        let run = |specs: &[DriveSpec]| {
            let d = drive_fleet(
                &model,
                "m",
                &pre,
                specs,
                tch::Device::Cpu,
                None,
                &mut |_, _| Ok(()),
            )
            .unwrap();
            bytes(&d)
        };
        let alone = run(&[spec(routes[at], km, trials)]);
        let specs: Vec<DriveSpec> = routes.iter().map(|&r| spec(r, km, trials)).collect();
        let all = run(&specs);
        assert_eq!(all.len(), routes.len());
        for (name, a, b) in [
            ("drive.csv", &alone[0].1, &all[at].1),
            ("drive.json", &alone[0].0, &all[at].0),
        ] {
            let (a, b) = (String::from_utf8_lossy(a), String::from_utf8_lossy(b));
            let first = a.lines().zip(b.lines()).position(|(x, y)| x != y);
            assert!(
                a == b,
                "{name} of route {} differs alone and among {}: first at line {first:?}: {:?}",
                routes[at],
                routes.len(),
                first.map(|i| (a.lines().nth(i), b.lines().nth(i)))
            );
        }
        assert!(all[0] != all[1], "two routes, one drive");
    }

    #[test]
    fn a_route_drives_the_same_bytes_alone_and_with_31_others() {
        let routes: Vec<u64> = (1001..1033).collect();
        alone_and_among_others(Arch::PilotNet, &routes, 17, 0.02, 0);
    }

    #[test]
    fn recovery_trials_give_the_same_bytes_alone_and_with_other_routes() {
        alone_and_among_others(Arch::PilotNet, &[1005, 1002, 1009], 1, 0.03, 3);
    }

    #[test]
    fn a_fleet_of_routes_of_different_lengths_drops_cars_as_they_finish() {
        tch::manual_seed(2);
        let model = ModelConfig::new(Arch::PilotNet)
            .init(tch::Device::Cpu)
            .unwrap();
        let pre = PreprocessConfig::default();
        let specs = [spec(1001, 0.01, 0), spec(1002, 0.04, 0)];
        let mut seen = [0usize; 2];
        let d = drive_fleet(
            &model,
            "m",
            &pre,
            &specs,
            tch::Device::Cpu,
            None,
            &mut |i, _| {
                seen[i] += 1;
                Ok(())
            },
        )
        .unwrap();
        assert_eq!([d[0].1.len(), d[1].1.len()], seen);
        assert!(seen[1] > 3 * seen[0], "{seen:?}");
        assert!(d[0].0.metrics.km >= 0.0099 && d[1].0.metrics.km >= 0.0399);
        assert!(d.iter().all(|(r, _)| !r.partial && r.recovery.is_none()));
    }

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
