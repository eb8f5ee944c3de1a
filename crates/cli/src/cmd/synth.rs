//! `steerlab synth`: a recording from the two-sided highway simulator.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, ValueHint};
use steerlab_data::{PreprocessConfig, SplitOptions};
use steerlab_sim::SynthOptions;

use super::world_opts::WorldArgs;

use crate::progress::Ui;

/// Arguments of `steerlab synth`.
#[derive(Args, Debug)]
pub struct SynthArgs {
    #[command(flatten)]
    world: WorldArgs,
    /// Number of frames.
    #[arg(long, default_value_t = 2000)]
    frames: usize,
    /// Frames per second of the recording.
    #[arg(long, default_value_t = 10.0)]
    fps: f64,
    /// Seed: the same seed and arguments give byte-identical output.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Native frame width in pixels.
    #[arg(long, default_value_t = 1920)]
    width: u32,
    /// Native frame height in pixels.
    #[arg(long, default_value_t = 1200)]
    height: u32,
    /// Rows cropped from the top of a 1200-row frame (only for a .steer output).
    #[arg(long, default_value_t = 400)]
    crop_top: u32,
    /// Train/val/test shares (only for a .steer output).
    #[arg(long, default_value = "0.7,0.15,0.15")]
    split: String,
    /// Split block length in seconds (only for a .steer output).
    #[arg(long, default_value_t = 30.0)]
    block_s: f64,
    /// Output: a folder (frames/*.jpg, labels.csv, lanes.csv) or a FILE.steer.
    #[arg(long, value_hint = ValueHint::AnyPath)]
    out: PathBuf,
    /// Harder conditions, as a preset (clean, grain, cracks, patches, faded, shadows, glare,
    /// wet, dusk, all); the options below override single intensities.
    #[arg(long, default_value = "clean")]
    conditions: String,
    /// Asphalt grain intensity, 0–1 (0 = off).
    #[arg(long)]
    grain: Option<f64>,
    /// Sealed cracks intensity, 0–1.
    #[arg(long)]
    cracks: Option<f64>,
    /// Repair patches intensity, 0–1.
    #[arg(long)]
    patches: Option<f64>,
    /// Faded markings with gaps, 0–1.
    #[arg(long)]
    faded: Option<f64>,
    /// Shadows of poles, trees and gantries across the road, 0–1.
    #[arg(long)]
    shadows: Option<f64>,
    /// Low sun ahead (glare, low contrast), 0–1.
    #[arg(long)]
    glare: Option<f64>,
    /// Wet road (darker asphalt, reflections, puddles), 0–1.
    #[arg(long)]
    wet: Option<f64>,
    /// Dusk (dim light, sensor noise), 0–1.
    #[arg(long)]
    dusk: Option<f64>,
    /// Recovery views (NVIDIA's viewpoint augmentation, rendered exactly; .steer output only):
    /// the probability, 0–1, that a recorded frame also gets a view from a shifted and rotated
    /// pose, labelled with the steering back to the lane centre (0 = off).
    #[arg(long, default_value_t = 0.0)]
    recovery_share: f64,
    /// Largest sideways shift of a recovery view, m (uniform in ±this).
    #[arg(long, default_value_t = 0.6)]
    recovery_offset_m: f64,
    /// Largest rotation of a recovery view, degrees (uniform in ±this).
    #[arg(long, default_value_t = 4.0)]
    recovery_yaw_deg: f64,
}

impl SynthArgs {
    /// The library's options of these flags.
    fn options(&self) -> SynthOptions {
        SynthOptions {
            frames: self.frames,
            fps: self.fps,
            seed: self.seed,
            width: self.width,
            height: self.height,
            conditions: self.conditions.clone(),
            intensities: vec![
                ("grain", self.grain),
                ("cracks", self.cracks),
                ("patches", self.patches),
                ("faded", self.faded),
                ("shadows", self.shadows),
                ("glare", self.glare),
                ("wet", self.wet),
                ("dusk", self.dusk),
            ],
            recovery: (
                self.recovery_share,
                self.recovery_offset_m,
                self.recovery_yaw_deg,
            ),
        }
    }
}

/// Runs `steerlab synth`.
pub fn run(a: SynthArgs, ui: &Ui) -> Result<()> {
    let cfg = a.options().sim_config(|c| a.world.apply(c))?;
    cfg.validate()?;
    let bar = ui.bar(a.frames as u64, "synth");
    let t0 = Instant::now();
    let progress = |n: usize| bar.set_position(n as u64);
    let to_steer = a.out.extension().is_some_and(|e| e == "steer");
    let summary = if to_steer {
        let pre = PreprocessConfig {
            crop_top_px: a.crop_top,
            ..PreprocessConfig::default()
        };
        let split = SplitOptions {
            fractions: SplitOptions::parse_fractions(&a.split)?,
            block_s: a.block_s,
        };
        steerlab_sim::synth_to_steer(&cfg, &a.out, &pre, &split, &progress)
    } else {
        steerlab_sim::synth_to_folder(&cfg, &a.out, &progress)
    }
    .with_context(|| format!("writing {}", a.out.display()))?;
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    if ui.verbose() {
        print!("{}", summary.report(&cfg, &a.out, secs));
    }
    Ok(())
}
