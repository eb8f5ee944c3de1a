//! `steerlab inspect`: what a `.steer` file holds, and a preview grid PNG.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, ValueHint};
use steerlab_data::{DatasetSummary, SteerDataset};

use crate::progress::Ui;

/// Arguments of `steerlab inspect`.
#[derive(Args, Debug)]
pub struct InspectArgs {
    /// The .steer dataset.
    #[arg(value_hint = ValueHint::FilePath)]
    data: PathBuf,
    /// Preview grid PNG (default: DATA.preview.png beside the dataset).
    #[arg(long, value_hint = ValueHint::FilePath)]
    preview: Option<PathBuf>,
    /// Frames in the preview grid (evenly spaced through the file).
    #[arg(long, default_value_t = 12)]
    preview_frames: usize,
    /// Preview the mirrored view (image flipped, steering negated).
    #[arg(long)]
    mirrored: bool,
    /// Do not draw ground-truth lanes and ROI on the preview.
    #[arg(long)]
    no_lanes: bool,
    /// Histogram bins.
    #[arg(long, default_value_t = 15)]
    bins: usize,
}

/// Runs `steerlab inspect`.
pub fn run(a: InspectArgs, _ui: &Ui) -> Result<()> {
    let ds =
        SteerDataset::open(&a.data).with_context(|| format!("reading {}", a.data.display()))?;
    let summary = DatasetSummary::new(&ds, a.mirrored);
    print!("{summary}");
    if ds.is_empty() {
        return Ok(());
    }
    if let Some(h) = summary.steering_histogram(a.bins)? {
        print!("{}", h.render_text(40));
    }
    let preview = a.preview.clone().unwrap_or_else(|| {
        let mut p = a.data.clone().into_os_string();
        p.push(".preview.png");
        PathBuf::from(p)
    });
    let grid =
        steerlab_report::dataset_preview(&ds, a.preview_frames.max(1), a.mirrored, !a.no_lanes);
    let mut png = std::io::Cursor::new(Vec::new());
    grid.write_to(&mut png, image::ImageFormat::Png)
        .with_context(|| format!("encoding {}", preview.display()))?;
    steerlab_data::atomic::write_atomic(&preview, png.get_ref())?;
    println!("preview: {}", preview.display());
    Ok(())
}
