//! `steerlab drive`: a trained model drives a simulated route in closed loop.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::{Args, ValueHint};
use steerlab_experiment::drive::{self, DriveSpec, RecoverySpec};
use steerlab_experiment::movie::DriveMovie;
use steerlab_experiment::route_seeds::RouteSeeds;
use steerlab_sim::{DriveOptions, SimConfig};

use super::model_args::{DeviceArg, RunArgs};
use super::train::install_stop;
use super::world_opts::WorldArgs;
use crate::progress::Ui;

/// Arguments of `steerlab drive`.
#[derive(Args, Debug)]
pub struct DriveArgs {
    #[command(flatten)]
    run: RunArgs,
    #[command(flatten)]
    world: WorldArgs,
    /// Road seed of the route (its road, scenery, traffic and speed profile). The study's
    /// held-out left-hand routes are 1001, 1002, …
    #[arg(long, default_value_t = 1001)]
    route_seed: u64,
    /// Several routes at once, in lockstep: `1001..=1020` or `1001,1005`; the output is
    /// `OUT/route-<seed>/drive.json` and `drive.csv` each.
    #[arg(long, conflicts_with_all = ["route_seed", "video"])]
    route_seeds: Option<RouteSeeds>,
    /// Length of the drive, km.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    km: f64,
    /// Start this far from the lane centre, m (positive = left).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    start_offset_m: f64,
    /// Start at this heading relative to the lane, degrees (positive = left).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    start_yaw_deg: f64,
    /// Camera frame rate, Hz (the study's left-hand data: 26).
    #[arg(long, default_value_t = 26.0)]
    fps: f64,
    /// Steering actuator lag, s (0: none; the labels already include the driver's lag).
    #[arg(long, default_value_t = 0.0)]
    actuator_lag_s: f64,
    /// An intervention when the car's centre is farther than this from the lane centre, m.
    #[arg(long, default_value_t = 1.0)]
    intervention_threshold_m: f64,
    /// Seconds charged per intervention in the autonomy figure.
    #[arg(long, default_value_t = drive::DEFAULT_PENALTY_S)]
    penalty_s: f64,
    /// Recovery trials from ±0.5 m, ±3° starts (0: none).
    #[arg(long, default_value_t = 20)]
    recovery_trials: usize,
    /// Also write an H.264 movie of the drive (needs ffmpeg): camera, saliency
    /// (VisualBackProp for PilotNet, gradient for ResNet-18), model and reference wheels,
    /// lateral offset, interventions.
    #[arg(long, value_hint = ValueHint::FilePath)]
    video: Option<PathBuf>,
    #[command(flatten)]
    device: DeviceArg,
    /// Output folder: drive.json and drive.csv.
    #[arg(long, value_hint = ValueHint::DirPath)]
    out: PathBuf,
}

/// The drive these flags ask for.
fn spec(a: &DriveArgs) -> DriveSpec {
    DriveSpec {
        sim: a.world.apply(SimConfig {
            seed: a.route_seed,
            fps: a.fps,
            ..SimConfig::default()
        }),
        options: DriveOptions {
            km: a.km,
            start_offset_m: a.start_offset_m,
            start_yaw_deg: a.start_yaw_deg,
            actuator_lag_s: a.actuator_lag_s,
            intervention_threshold_m: a.intervention_threshold_m,
            ..DriveOptions::default()
        },
        penalty_s: a.penalty_s,
        recovery: RecoverySpec {
            trials: a.recovery_trials,
            ..RecoverySpec::default()
        },
    }
}

/// Runs `steerlab drive`.
pub fn run(a: DriveArgs, ui: &Ui) -> Result<()> {
    // Ctrl-C from here on ends the drive and writes what was driven (marked partial).
    install_stop();
    let device = a.device.get()?;
    drive::check_outputs(&a.out, a.video.as_deref())?;
    let (model, _) = a.run.load(device)?;
    let pre = steerlab_nn::eval::run_preprocessing(&a.run.model)?;
    let spec = spec(&a);
    spec.sim.validate()?;
    spec.options.validate()?;
    let name = a.run.model.display().to_string();
    let bar = ui.bar((a.km * 1000.0).round() as u64, "driving (m)");
    let mut video = a.video.as_ref().map(|_| DriveMovie::new(model.arch()));
    let seeds = a.route_seeds.as_ref().map(|s| s.0.clone());
    let specs: Vec<DriveSpec> = (seeds.unwrap_or(vec![a.route_seed]).iter())
        .map(|&s| spec.with_route(s))
        .collect();
    let t0 = std::time::Instant::now();
    let stop = Some(steerlab_data::stop::flag());
    let drives = drive::drive_fleet(&model, &name, &pre, &specs, device, stop, &mut |i, f| {
        if i == 0 {
            bar.set_position(f.step.distance_m.max(0.0) as u64);
        }
        if let Some(v) = video.as_mut() {
            v.record(&model, &f)?;
        }
        Ok(())
    })?;
    bar.finish_and_clear();
    let fps = drives.iter().map(|d| d.1.len()).sum::<usize>() as f64 / t0.elapsed().as_secs_f64();
    let text = drive::write_drives(&a.out, &drives, a.route_seeds.is_some(), fps)?;
    if let (Some(path), Some(v)) = (&a.video, &video) {
        let n = v.write(path, &drives[0].0, a.fps)?;
        eprintln!("wrote {} ({n} frames)", path.display());
    }
    println!("{text}");
    if steerlab_data::stop::requested() {
        bail!(
            "stopped: {} holds the drive so far (partial)",
            a.out.display()
        );
    }
    Ok(())
}
