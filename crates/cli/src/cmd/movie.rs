//! `steerlab movie`: a saliency movie of a run on a dataset split (like Donkeycar's
//! `makemovie --salient`): every frame the model saw, upscaled, with its saliency map as a
//! heat map, the predicted and the recorded steering wheel, a caption and the time, encoded
//! as H.264 by ffmpeg ([`steerlab_experiment::movie::dataset_movie`]).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum, ValueHint};
use steerlab_data::{Split, SteerDataset};
use steerlab_experiment::movie;
use steerlab_nn::saliency::{Method, SaliencyConfig};
use steerlab_report::movie::{self as report_movie, VideoWriter};

use super::model_args::{DeviceArg, RunArgs};
use crate::progress::Ui;

/// Which frames of the dataset go into the movie.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum SplitArg {
    /// The training frames.
    Train,
    /// The validation frames.
    Val,
    /// The held-out test frames.
    Test,
    /// Every frame, in file order.
    All,
}

impl SplitArg {
    fn split(self) -> Option<Split> {
        match self {
            SplitArg::Train => Some(Split::Train),
            SplitArg::Val => Some(Split::Val),
            SplitArg::Test => Some(Split::Test),
            SplitArg::All => None,
        }
    }

    fn name(self) -> &'static str {
        self.split().map_or("all", Split::name)
    }
}

/// Arguments of `steerlab movie`.
#[derive(Args, Debug)]
pub struct MovieArgs {
    #[command(flatten)]
    run: RunArgs,
    /// The dataset (.steer), prepared like the run's training data.
    #[arg(long, value_hint = ValueHint::FilePath)]
    data: PathBuf,
    /// Frames of --data to show, in file order: train, val, test or all.
    #[arg(long, value_enum, default_value = "test")]
    split: SplitArg,
    /// Saliency method: visualbackprop (PilotNet only), gradient, ig or smoothgrad. Default:
    /// visualbackprop for PilotNet, gradient for ResNet-18 (fast: IG on a ResNet-18 runs at
    /// about 1.5 maps/s on a CPU, 20 minutes for a 2,000-frame movie).
    #[arg(long)]
    method: Option<Method>,
    /// Show at most this many frames (the first ones of the split).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    max_frames: Option<u64>,
    /// Frames per second of the movie (default: the dataset's frame rate from its
    /// timestamps, else 10).
    #[arg(long)]
    fps: Option<f64>,
    /// Upscaling of the frames (4: 200×66 becomes 800×264).
    #[arg(long, default_value_t = report_movie::DEFAULT_SCALE,
          value_parser = clap::value_parser!(u32).range(1..=i64::from(report_movie::MAX_SCALE)))]
    scale: u32,
    #[command(flatten)]
    device: DeviceArg,
    /// The movie (.mp4, .m4v, .mov or .mkv); needs ffmpeg on PATH.
    #[arg(long, value_hint = ValueHint::FilePath)]
    out: PathBuf,
}

/// Runs `steerlab movie`.
pub fn run(a: MovieArgs, ui: &Ui) -> Result<()> {
    movie::check_fps(a.fps)?;
    let ds =
        SteerDataset::open(&a.data).with_context(|| format!("reading {}", a.data.display()))?;
    steerlab_nn::eval::check_frame_size(&a.run.model, &ds)?;
    steerlab_nn::eval::check_preprocessing(&a.run.model, &ds)?;
    let device = a.device.get()?;
    let (model, _) = a.run.load(device)?;
    let arch = model.arch();
    let method = a.method.unwrap_or(movie::default_method(arch));
    movie::check_method(method, arch, &a.run.model)?;
    let cfg = SaliencyConfig {
        method,
        ..SaliencyConfig::default()
    };
    cfg.validate()?;
    let frames = movie::split_frames(&ds, &a.data, a.split.split(), a.max_frames)?;
    let fps = movie::movie_fps(&ds, &frames, a.fps);
    let caption = movie::run_caption(&a.run.model, arch, method);
    let (w, h) = (ds.meta().width, ds.meta().height);
    let (mw, mh) = report_movie::movie_size(w, h, a.scale);
    // Opened before the saliency work, so a missing ffmpeg or an unwritable folder fails
    // at once.
    let mut writer = VideoWriter::create(&a.out, mw, mh, fps)?;
    let pb = ui.bar(frames.len() as u64, "movie");
    let opts = movie::DatasetMovie {
        saliency: &cfg,
        caption: &caption,
        scale: a.scale,
    };
    movie::dataset_movie(&model, &ds, &frames, &opts, &mut writer, &mut || pb.inc(1))?;
    pb.finish_and_clear();
    let n = writer.finish()?;
    println!(
        "wrote {} ({n} frames of the {} split, {mw}×{mh}, {} fps, {method} saliency)",
        a.out.display(),
        a.split.name(),
        movie::fps_text(fps)
    );
    Ok(())
}
