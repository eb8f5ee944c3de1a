//! `steerlab prepare`: a recording in, a packed `.steer` dataset out.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, ValueHint};

use steerlab_data::prepare::{PrepareOptions, prepare, prepare_auto_crop};
use steerlab_data::readers::donkeycar::DonkeyAngle;
use steerlab_data::readers::{Camera, Format, ReaderOptions};
use steerlab_data::select::SelectOptions;
use steerlab_data::{DataError, PreprocessConfig, SplitOptions};

use super::choice::{one_of, with_flag};
use crate::progress::Ui;
use steerlab_data::crop::CropTop;

/// Arguments of `steerlab prepare`.
#[derive(Args, Debug)]
pub struct PrepareArgs {
    /// Recording folder, label file or video file.
    #[arg(long, value_hint = ValueHint::AnyPath)]
    input: PathBuf,
    /// Input format (default: detected from what the input holds).
    #[arg(long, value_parser = one_of::<Format>(Format::CHOICES))]
    format: Option<Format>,
    /// Rows cropped from the top of a 1200-row frame (scaled for other heights), or `auto`:
    /// the crop that puts the camera's horizon, found from the vanishing point of the road's
    /// lines in 48 of the frames, where the paper's camera has it (printed and recorded in
    /// the .steer header's crop_auto).
    #[arg(long, default_value = "400")]
    crop_top: CropTop,
    /// Resample the recording to this frame rate. With --unlabelled and a folder of image
    /// frames (and no --source-fps), also the rate the frames were taken at: frame i (in
    /// file-name order) is at i / FPS seconds.
    #[arg(long)]
    fps: Option<f64>,
    /// Keep only these stretches: CSV with header `start_s,end_s[,label]`.
    #[arg(long, value_hint = ValueHint::FilePath)]
    time_ranges: Option<PathBuf>,
    /// Select this many frames by steering variation.
    #[arg(long)]
    select: Option<usize>,
    /// Smallest time between two selected frames of a sequence, seconds.
    #[arg(long, default_value_t = 0.1)]
    min_gap_s: f64,
    /// Train/val/test shares, by contiguous time blocks.
    #[arg(long, default_value = "0.7,0.15,0.15")]
    split: String,
    /// Split block length in seconds.
    #[arg(long, default_value_t = 30.0)]
    block_s: f64,
    /// Skip bad rows and images (reported) instead of failing.
    #[arg(long)]
    skip_bad: bool,
    /// Angle that a normalised steering value of 1.0 stands for, degrees (steering_norm,
    /// Udacity: default 25; DonkeyCar: required, the road-wheel angle at full lock).
    #[arg(long)]
    norm_range_deg: Option<f64>,
    /// Steering-wheel : road-wheel ratio for formats that log road-wheel angles (Udacity:
    /// default 15; DonkeyCar: required, 1 keeps road-wheel degrees).
    #[arg(long)]
    steering_ratio: Option<f64>,
    /// DonkeyCar: read the human's steering (user/angle of the records driven in user mode)
    /// or the autopilot's (pilot/angle of the records it steered).
    #[arg(long, value_parser = one_of::<DonkeyAngle>(DonkeyAngle::CHOICES), default_value = "user")]
    donkeycar_angle: DonkeyAngle,
    /// Udacity camera(s).
    #[arg(long, value_parser = one_of::<Camera>(Camera::CHOICES), default_value = "center")]
    camera: Camera,
    /// Udacity side-camera steering correction, normalised units.
    #[arg(long, default_value_t = 0.2)]
    side_correction: f64,
    /// Frame rate of recordings without timestamps.
    #[arg(long)]
    source_fps: Option<f64>,
    /// Video: the steering log CSV (timestamp_s,steering_deg).
    #[arg(long, value_hint = ValueHint::FilePath)]
    steering_log: Option<PathBuf>,
    /// Video: drop frames farther than this from a log sample, seconds.
    #[arg(long, default_value_t = 0.1)]
    max_gap_s: f64,
    /// Label files without sequence ids: a new recording session (sequence) starts where the
    /// time goes back or jumps forward by more than this, seconds.
    #[arg(long, default_value_t = steerlab_data::readers::SESSION_GAP_S)]
    session_gap_s: f64,
    /// The recording has no steering labels: a video without a steering log, or a folder of
    /// image frames without a label file (then --fps is required). Steering is stored as 0
    /// and the file is marked unlabelled; --select (which needs labels) is refused.
    #[arg(long)]
    unlabelled: bool,
    /// Output .steer file.
    #[arg(long, value_hint = ValueHint::FilePath)]
    out: PathBuf,
}

/// `e` with the flag its value came from ([`DataError::prepare_flag`]).
fn flagged(e: DataError, a: &PrepareArgs) -> anyhow::Error {
    let flag = e.prepare_flag(a.min_gap_s, &a.split);
    with_flag(e, flag)
}

/// The library's options of these flags.
fn options(a: &PrepareArgs) -> Result<PrepareOptions> {
    Ok(PrepareOptions {
        format: a.format,
        reader: ReaderOptions {
            norm_range_deg: a.norm_range_deg,
            steering_ratio: a.steering_ratio,
            donkeycar_angle: a.donkeycar_angle,
            camera: a.camera,
            side_correction: a.side_correction,
            source_fps: a.source_fps,
            steering_log: a.steering_log.clone(),
            max_gap_s: a.max_gap_s,
            skip_bad: a.skip_bad,
            session_gap_s: a.session_gap_s,
        },
        preprocess: PreprocessConfig {
            crop_top_px: a.crop_top.rows_or_default(),
            ..PreprocessConfig::default()
        },
        time_ranges: a.time_ranges.clone(),
        fps: a.fps,
        select: a.select.map(|count| SelectOptions {
            count,
            min_gap_s: a.min_gap_s,
            ..SelectOptions::default()
        }),
        split: SplitOptions {
            fractions: SplitOptions::parse_fractions(&a.split).map_err(|e| flagged(e, a))?,
            block_s: a.block_s,
        },
        unlabelled: a.unlabelled,
    })
}

/// Runs `steerlab prepare`.
pub fn run(a: PrepareArgs, ui: &Ui) -> Result<()> {
    let opts = options(&a)?;
    let bar = ui.bar(0, "prepare");
    let t0 = Instant::now();
    let progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let report = match a.crop_top {
        CropTop::Rows(_) => prepare(&a.input, &a.out, &opts, &progress),
        CropTop::Auto => {
            let chooser = steerlab_lanes::horizon::HorizonCrop;
            prepare_auto_crop(&a.input, &a.out, &opts, &chooser, &progress)
        }
    }
    .map_err(|e| flagged(e, &a))
    .with_context(|| format!("preparing {}", a.input.display()))?;
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    if !ui.verbose() {
        // What --crop-top auto chose is said even when quiet.
        if let Some(auto) = &report.crop_auto {
            println!("{auto}");
        }
        return Ok(());
    }
    print!("{}", report.summary(&opts));
    println!(
        "wrote {} in {:.1} s ({:.0} frames/s)",
        a.out.display(),
        secs,
        report.header.count as f64 / secs.max(1e-9)
    );
    Ok(())
}
