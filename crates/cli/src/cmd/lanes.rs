//! `steerlab lanes`: Canny lane lines, ROI and Left / Center / Right regions for a dataset or
//! for camera images, with overlays, edge maps and (with ground truth) detection accuracy.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueHint};
use indicatif::ProgressBar;
use steerlab_data::Split;
use steerlab_lanes::run::{LanesEvent, Stage};
use steerlab_lanes::{DatasetSampling, LanesOptions, RunError, TrustPolicy};

use super::lanes_opts::LaneArgs;
use crate::progress::Ui;

/// Arguments of `steerlab lanes`.
#[derive(Args, Debug)]
pub struct LanesArgs {
    /// Prepared .steer datasets (lines over a split, overlays for a seeded sample; with
    /// several, or simulator data recording conditions, a per-condition table).
    #[arg(long, num_args = 1.., value_hint = ValueHint::FilePath, conflicts_with = "image", required_unless_present = "image")]
    data: Vec<PathBuf>,
    /// Use every frame with two lines, fallbacks included, instead of only the trusted ones
    /// (affects the `used` count).
    #[arg(long)]
    use_fallbacks: bool,
    /// Smallest confidence of each line of a trusted frame (0–1).
    #[arg(long, default_value_t = steerlab_lanes::confidence::DEFAULT_MIN_CONFIDENCE)]
    min_confidence: f32,
    /// The fewest used frames a region-share finding is drawn from (fewer are reported).
    #[arg(long, default_value_t = steerlab_lanes::confidence::DEFAULT_MIN_FRAMES)]
    min_frames: usize,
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
    #[command(flatten)]
    lanes: LaneArgs,
    /// Output folder.
    #[arg(long, value_hint = ValueHint::DirPath)]
    out: PathBuf,
}

/// Runs `steerlab lanes`.
pub fn run(a: LanesArgs, ui: &Ui) -> Result<()> {
    let opts = LanesOptions {
        detector: a.lanes.config()?,
        policy: TrustPolicy {
            min_confidence: a.min_confidence,
            use_fallbacks: a.use_fallbacks,
            min_frames: a.min_frames,
        },
        out: a.out,
    };
    let mut bar: Option<ProgressBar> = None;
    let mut on_event = |e: LanesEvent<'_>| show(e, ui, &mut bar);
    if a.data.is_empty() {
        steerlab_lanes::lanes_of_images(&a.image, a.prepared, &opts, &mut on_event)
            .map_err(with_flag)?;
        return Ok(());
    }
    let sampling = DatasetSampling {
        split: a.split,
        samples: a.samples,
        seed: a.seed,
    };
    let done = steerlab_lanes::lanes_of_datasets(&a.data, &sampling, &opts, &mut on_event)
        .map_err(with_flag)?;
    if let Some(t) = done.conditions {
        let (md, json) = (t.markdown_path.display(), t.json_path.display());
        println!("wrote {md} and {json}");
    }
    Ok(())
}

/// `e` naming the flag its value came from (the library names the option).
fn with_flag(e: RunError) -> anyhow::Error {
    match e {
        RunError::InvalidOption {
            option: "policy.min_confidence",
            value,
            reason,
        } => anyhow::anyhow!("--min-confidence {value}: {reason}"),
        e => e.into(),
    }
}

/// Shows one event: a progress bar per stage, the numbers of each dataset and image.
fn show(e: LanesEvent<'_>, ui: &Ui, bar: &mut Option<ProgressBar>) {
    match e {
        LanesEvent::Started { stage, total } => {
            let what = match stage {
                Stage::Images => "lanes",
                Stage::Overlays => "overlays",
            };
            *bar = Some(ui.bar(total, what));
        }
        LanesEvent::Image(i) => {
            if ui.verbose() {
                println!("{i}");
            }
            bar.iter().for_each(|b| b.inc(1));
        }
        LanesEvent::Overlay { .. } => bar.iter().for_each(|b| b.inc(1)),
        LanesEvent::Finished => bar.take().iter().for_each(ProgressBar::finish_and_clear),
        LanesEvent::Detected(d) => println!("{d}"),
        LanesEvent::Dataset(d) => println!("wrote {}", d.json.display()),
        LanesEvent::ConditionTable(table) => println!("{table}"),
    }
}
