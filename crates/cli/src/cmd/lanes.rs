//! `steerlab lanes`: Canny lane lines, ROI and Left / Center / Right regions for a dataset or
//! for camera images, with overlays, edge maps and (with ground truth) detection accuracy.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueHint};
use steerlab_data::{PreprocessConfig, Split};
use steerlab_lanes::run::LanesEvent;
use steerlab_lanes::{DatasetSampling, LanesOptions};

use super::lanes_opts::{LaneArgs, TrustArgs};
use crate::progress::{Display, Ui};
use steerlab_data::crop::CropTop;

/// Arguments of `steerlab lanes`.
#[derive(Args, Debug)]
pub struct LanesArgs {
    /// Prepared .steer datasets (lines over a split, overlays for a seeded sample; with
    /// several, or simulator data recording conditions, a per-condition table).
    #[arg(long, num_args = 1.., value_hint = ValueHint::FilePath, conflicts_with = "image", required_unless_present = "image")]
    data: Vec<PathBuf>,
    #[command(flatten)]
    trust: TrustArgs,
    /// Split of the dataset (train, val, test).
    #[arg(long, default_value = "test")]
    split: Split,
    /// Frames drawn as overlays from the split (seeded).
    #[arg(long, default_value_t = 8)]
    samples: usize,
    /// Seed of the sample.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Camera images (raw frames, cropped and resized like `prepare` does).
    #[arg(long, num_args = 1.., value_hint = ValueHint::FilePath)]
    image: Vec<PathBuf>,
    /// Images are already prepared 200×66 RGB frames (no crop or resize).
    #[arg(long, requires = "image")]
    prepared: bool,
    /// Rows cropped from the top of a 1200-row frame (scaled for other heights), as in
    /// `prepare`: the default 400 is the paper's camera; another camera needs the crop that
    /// puts its horizon near the top of the prepared frame (e.g. 720 for a dashcam whose
    /// horizon is 60 % down the image), or `auto`: found from the vanishing point of the road's
    /// lines in the images given.
    #[arg(
        long,
        default_value = "400",
        requires = "image",
        conflicts_with = "prepared"
    )]
    crop_top: CropTop,
    #[command(flatten)]
    lanes: LaneArgs,
    /// Output folder.
    #[arg(long, value_hint = ValueHint::DirPath)]
    out: PathBuf,
}

/// Runs `steerlab lanes`.
pub fn run(a: LanesArgs, ui: &Ui) -> Result<()> {
    steerlab_lanes::check_crop_top(a.crop_top.rows_or_default())?;
    let mut preprocess = PreprocessConfig {
        crop_top_px: a.crop_top.rows_or_default(),
        ..PreprocessConfig::default()
    };
    if a.crop_top == CropTop::Auto {
        let auto = steerlab_lanes::horizon::choose_crop_of_images(&a.image, &preprocess)
            .map_err(anyhow::Error::msg)?;
        println!("{auto}");
        preprocess = auto.preprocess(&preprocess);
    }
    let mode = match a.lanes.mode {
        Some(m) => m,
        None => {
            let (mode, why) = steerlab_lanes::default_mode(&a.data);
            println!("lane mode {mode}: {why} (--lane-mode sets it)");
            mode
        }
    };
    let opts = LanesOptions {
        detector: a.lanes.config(mode)?,
        policy: a.trust.policy()?,
        out: a.out,
        preprocess,
    };
    let mut display = Display::new(ui);
    let mut on_event = |e: LanesEvent<'_>| display.event(&e);
    if a.data.is_empty() {
        steerlab_lanes::lanes_of_images(&a.image, a.prepared, &opts, &mut on_event)?;
        return Ok(());
    }
    let sampling = DatasetSampling {
        split: a.split,
        samples: a.samples,
        seed: a.seed,
    };
    let done = steerlab_lanes::lanes_of_datasets(&a.data, &sampling, &opts, &mut on_event)?;
    if let Some(t) = done.conditions {
        let (md, json) = (t.markdown_path.display(), t.json_path.display());
        println!("wrote {md} and {json}");
    }
    Ok(())
}
