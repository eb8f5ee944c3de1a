//! `steerlab inspect`: what a `.steer` file holds, and a preview grid PNG.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, ValueHint};
use steerlab_data::histogram::Histogram;
use steerlab_data::{Split, SteerDataset};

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
    let m = ds.meta();
    let n = ds.len();
    println!("{}", a.data.display());
    println!("  frames     {n}");
    println!(
        "  frame      {}×{}×{} {}",
        m.channels, m.height, m.width, m.color_space
    );
    println!("  source     {}", m.source);
    if let Some([w, h]) = m.source_frame_size {
        println!(
            "  prepared   from {w}×{h}: crop top {} px, resize {:?} to {}×{}",
            m.preprocessing.crop_for_height(h),
            m.preprocessing.filter,
            m.width,
            m.height
        );
    }
    println!("  checksum   {}", ds.checksum());
    println!("  writer     {}", ds.header().writer);
    if n == 0 {
        println!("  (empty)");
        return Ok(());
    }
    let ts = ds.timestamps_s();
    let mut seqs: Vec<u32> = ds.sequence_ids().to_vec();
    seqs.sort_unstable();
    seqs.dedup();
    let duration: f64 = seqs
        .iter()
        .map(|&s| {
            let t: Vec<f64> = (0..n)
                .filter(|&i| ds.sequence_ids()[i] == s)
                .map(|i| ts[i])
                .collect();
            t.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
                - t.iter().cloned().fold(f64::INFINITY, f64::min)
        })
        .sum();
    println!("  duration   {duration:.1} s in {} sequence(s)", seqs.len());
    let counts: Vec<usize> = Split::ALL
        .iter()
        .map(|s| ds.splits().iter().filter(|x| *x == s).count())
        .collect();
    println!(
        "  splits     train {}, val {}, test {} ({} s blocks, target {:?})",
        counts[0], counts[1], counts[2], m.split.block_s, m.split.fractions
    );
    let lanes = if m.has_lanes {
        "ground truth stored"
    } else {
        "none"
    };
    if ds.is_labelled() {
        let st = ds.steering_deg();
        let sign = if a.mirrored { -1.0 } else { 1.0 };
        let st: Vec<f32> = st.iter().map(|v| v * sign).collect();
        let min = st.iter().cloned().fold(f32::INFINITY, f32::min);
        let max = st.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
        let mean = st.iter().map(|&v| v as f64).sum::<f64>() / n as f64;
        let sd = (st.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        println!(
            "  steering   min {min:.2}, mean {mean:.2}, sd {sd:.2}, max {max:.2} steering_deg (positive = left){}",
            if a.mirrored { ", mirrored" } else { "" }
        );
        println!("  lanes      {lanes}");
        println!("steering histogram (steering_deg):");
        print!("{}", Histogram::symmetric_for(&st, a.bins)?.render_text(40));
    } else {
        // The stored 0.0 angles mean nothing: no statistics, no histogram.
        println!("  labels     none (unlabelled recording: steering is not recorded)");
        println!("  lanes      {lanes}");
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
