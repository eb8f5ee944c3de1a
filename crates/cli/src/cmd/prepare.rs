//! `steerlab prepare`: a recording in, a packed `.steer` dataset out.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum, ValueHint};

use steerlab_data::prepare::{PrepareOptions, prepare};
use steerlab_data::readers::{Camera, Format, ReaderOptions};
use steerlab_data::select::SelectOptions;
use steerlab_data::{DataError, PreprocessConfig, SplitOptions};

use crate::progress::Ui;

/// Input formats.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum FormatArg {
    /// Generic CSV folder (labels.csv).
    Csv,
    /// SullyChen data.txt.
    Sullychen,
    /// Udacity driving_log.csv.
    Udacity,
    /// Video file plus steering log.
    Video,
    /// Folder of image frames without labels (with --unlabelled).
    Frames,
}

/// Udacity cameras.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum CameraArg {
    Center,
    Left,
    Right,
    All,
}

/// Arguments of `steerlab prepare`.
#[derive(Args, Debug)]
pub struct PrepareArgs {
    /// Recording folder, label file or video file.
    #[arg(long, value_hint = ValueHint::AnyPath)]
    input: PathBuf,
    /// Input format (default: detected from what the input holds).
    #[arg(long, value_enum)]
    format: Option<FormatArg>,
    /// Rows cropped from the top of a 1200-row frame (scaled for other heights).
    #[arg(long, default_value_t = 400)]
    crop_top: u32,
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
    /// Udacity: default 25).
    #[arg(long)]
    norm_range_deg: Option<f64>,
    /// Steering-wheel : road-wheel ratio for formats that log road-wheel angles (Udacity).
    #[arg(long, default_value_t = 15.0)]
    steering_ratio: f64,
    /// Udacity camera(s).
    #[arg(long, value_enum, default_value = "center")]
    camera: CameraArg,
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

/// `e` with the flag its value came from: the library names options (`select.count`,
/// `split.block_s`), the user typed flags.
fn with_flag(e: DataError, a: &PrepareArgs) -> anyhow::Error {
    let flag = match &e {
        DataError::InvalidOption { key, value, .. } => match key.as_str() {
            "select.count" => Some(format!("--select {value} with --min-gap-s {}", a.min_gap_s)),
            "select" => Some(format!("--select {value} with --unlabelled")),
            "reader.source_fps" => Some(format!("--source-fps {value}")),
            "select.min_gap_s" => Some(format!("--min-gap-s {value}")),
            "split.fractions" => Some(format!("--split {:?}", a.split)),
            "split.block_s" => Some(format!("--block-s {value}")),
            "fps" => Some(format!("--fps {value}")),
            "preprocess.crop_top_px" => Some(format!("--crop-top {value}")),
            "reader.session_gap_s" => Some(format!("--session-gap-s {value}")),
            _ => None,
        },
        _ => None,
    };
    match flag {
        Some(f) => anyhow::Error::new(e).context(f),
        None => e.into(),
    }
}

/// Runs `steerlab prepare`.
pub fn run(a: PrepareArgs, ui: &Ui) -> Result<()> {
    let opts = PrepareOptions {
        format: a.format.map(|f| match f {
            FormatArg::Csv => Format::Csv,
            FormatArg::Sullychen => Format::SullyChen,
            FormatArg::Udacity => Format::Udacity,
            FormatArg::Video => Format::Video,
            FormatArg::Frames => Format::Frames,
        }),
        reader: ReaderOptions {
            norm_range_deg: a.norm_range_deg,
            steering_ratio: a.steering_ratio,
            camera: match a.camera {
                CameraArg::Center => Camera::Center,
                CameraArg::Left => Camera::Left,
                CameraArg::Right => Camera::Right,
                CameraArg::All => Camera::All,
            },
            side_correction: a.side_correction,
            source_fps: a.source_fps,
            steering_log: a.steering_log.clone(),
            max_gap_s: a.max_gap_s,
            skip_bad: a.skip_bad,
            session_gap_s: a.session_gap_s,
        },
        preprocess: PreprocessConfig {
            crop_top_px: a.crop_top,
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
            fractions: SplitOptions::parse_fractions(&a.split).map_err(|e| with_flag(e, &a))?,
            block_s: a.block_s,
        },
        unlabelled: a.unlabelled,
    };
    let bar = ui.bar(0, "prepare");
    let t0 = Instant::now();
    let report = prepare(&a.input, &a.out, &opts, &|done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })
    .map_err(|e| with_flag(e, &a))
    .with_context(|| format!("preparing {}", a.input.display()))?;
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    if !ui.verbose() {
        return Ok(());
    }
    let n = report.header.count;
    println!("source: {}", report.source);
    println!(
        "frames: {} read, {} after --time-ranges, {} after --fps, {} written ({}×{} → {}×{} YUV)",
        report.read,
        report.after_time_ranges,
        report.after_fps,
        n,
        report.frame_size.0,
        report.frame_size.1,
        report.header.meta.width,
        report.header.meta.height
    );
    if !report.header.meta.labelled {
        println!("labels: none (unlabelled recording: steering is not recorded, stored as 0)");
    }
    if report.sequences.len() > 1 {
        println!(
            "sequences: {} (by sequence_id, or where the time goes back or jumps more than --session-gap-s {} s):",
            report.sequences.len(),
            a.session_gap_s
        );
        for s in report.sequences.iter().take(20) {
            println!("  {s}");
        }
        if report.sequences.len() > 20 {
            println!("  … and {} more", report.sequences.len() - 20);
        }
    }
    let skipped: Vec<_> = report.skipped.iter().chain(&report.bad_images).collect();
    if !skipped.is_empty() {
        println!("skipped {} bad rows/frames:", skipped.len());
        for s in skipped.iter().take(20) {
            println!("  {}:{}: {}", s.path.display(), s.line, s.reason);
        }
        if skipped.len() > 20 {
            println!("  … and {} more", skipped.len() - 20);
        }
    }
    if let Some(sel) = &report.selection {
        println!(
            "selected {} of {} frames by steering variation (at most {} possible with --min-gap-s {}):",
            sel.indices.len(),
            sel.before.total(),
            sel.max_possible,
            a.min_gap_s
        );
        print!(
            "{}",
            steerlab_data::histogram::render_side_by_side(&sel.before, &sel.after, 24)?
        );
    }
    let [tr, va, te] = report.split_counts;
    println!(
        "splits ({} s blocks): train {tr}, val {va}, test {te}",
        a.block_s
    );
    for (name, c, f) in [
        ("train", tr, opts.split.fractions[0]),
        ("val", va, opts.split.fractions[1]),
        ("test", te, opts.split.fractions[2]),
    ] {
        if c == 0 && f > 0.0 {
            println!(
                "warning: the {name} split is empty: the recording spans too few {} s blocks; use a smaller --block-s",
                a.block_s
            );
        }
    }
    println!(
        "wrote {} in {:.1} s ({:.0} frames/s)",
        a.out.display(),
        secs,
        n as f64 / secs.max(1e-9)
    );
    Ok(())
}
