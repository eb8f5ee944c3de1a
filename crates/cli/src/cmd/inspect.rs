//! `steerlab inspect`: what a `.steer` file holds, and a preview grid PNG.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, ValueHint};
use image::{Rgb, RgbImage};
use steerlab_data::histogram::Histogram;
use steerlab_data::preprocess::yuv_planar_to_image;
use steerlab_data::{FrameLanes, Split, SteerDataset};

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
    println!(
        "  lanes      {}",
        if m.has_lanes {
            "ground truth stored"
        } else {
            "none"
        }
    );
    println!("steering histogram (steering_deg):");
    print!("{}", Histogram::symmetric_for(&st, a.bins)?.render_text(40));
    let preview = a.preview.clone().unwrap_or_else(|| {
        let mut p = a.data.clone().into_os_string();
        p.push(".preview.png");
        PathBuf::from(p)
    });
    let grid = preview_grid(&ds, a.preview_frames.max(1), a.mirrored, !a.no_lanes);
    let mut png = std::io::Cursor::new(Vec::new());
    grid.write_to(&mut png, image::ImageFormat::Png)
        .with_context(|| format!("encoding {}", preview.display()))?;
    crate::experiment::write_atomic_bytes(&preview, png.get_ref())?;
    println!("preview: {}", preview.display());
    Ok(())
}

/// A grid of frames (RGB, 2× scale, 3 per row) with ground-truth lanes drawn when present.
fn preview_grid(ds: &SteerDataset, count: usize, mirrored: bool, lanes: bool) -> RgbImage {
    let m = ds.meta();
    let (w, h) = (m.width, m.height);
    let scale = 2;
    let cols = 3u32;
    let count = count.min(ds.len());
    let rows = (count as u32).div_ceil(cols);
    let pad = 4;
    let mut grid = RgbImage::from_pixel(
        cols * (w * scale + pad) + pad,
        rows * (h * scale + pad) + pad,
        Rgb([30, 30, 30]),
    );
    for k in 0..count {
        let i = if count == 1 {
            0
        } else {
            k * (ds.len() - 1) / (count - 1)
        };
        let f = ds.frame(i, mirrored);
        let img = yuv_planar_to_image(&f.image, w, h);
        let mut big = image::imageops::resize(
            &img,
            w * scale,
            h * scale,
            image::imageops::FilterType::Nearest,
        );
        if lanes {
            if let Some(l) = &f.lanes {
                draw_lanes(&mut big, l, scale as f32);
            }
        }
        draw_steering_bar(&mut big, f.steering_deg);
        let (c, r) = (k as u32 % cols, k as u32 / cols);
        image::imageops::replace(
            &mut grid,
            &big,
            (pad + c * (w * scale + pad)) as i64,
            (pad + r * (h * scale + pad)) as i64,
        );
    }
    grid
}

fn draw_polyline(img: &mut RgbImage, pts: &[[f32; 2]], s: f32, color: Rgb<u8>, closed: bool) {
    let n = pts.len();
    let segs = if closed { n } else { n.saturating_sub(1) };
    for k in 0..segs {
        let a = pts[k];
        let b = pts[(k + 1) % n];
        imageproc::drawing::draw_line_segment_mut(
            img,
            (a[0] * s, a[1] * s),
            (b[0] * s, b[1] * s),
            color,
        );
    }
}

fn draw_lanes(img: &mut RgbImage, l: &FrameLanes, s: f32) {
    draw_polyline(img, &l.roi, s, Rgb([255, 60, 60]), true);
    draw_polyline(img, &l.left, s, Rgb([0, 255, 255]), false);
    draw_polyline(img, &l.right, s, Rgb([255, 0, 255]), false);
}

/// A bar at the top centre showing the steering angle (left of centre = left turn).
fn draw_steering_bar(img: &mut RgbImage, steering_deg: f32) {
    let w = img.width() as i32;
    let cx = w / 2;
    let len = ((steering_deg / 20.0).clamp(-1.0, 1.0) * (w as f32 / 2.0 - 4.0)) as i32;
    let (a, b) = if len >= 0 {
        (cx - len, cx)
    } else {
        (cx, cx - len)
    };
    for y in 2..6 {
        for x in a.max(0)..=b.min(w - 1) {
            img.put_pixel(x as u32, y, Rgb([255, 220, 0]));
        }
    }
    for y in 0..8 {
        img.put_pixel(cx as u32, y, Rgb([255, 255, 255]));
    }
}
