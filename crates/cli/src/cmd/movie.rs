//! `steerlab movie`: a saliency movie of a run on a dataset split (like Donkeycar's
//! `makemovie --salient`): every frame the model saw, upscaled, with its saliency map as a
//! heat map, the predicted and the recorded steering wheel, a caption and the time, encoded
//! as H.264 by ffmpeg (steerlab_report::movie).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum, ValueHint};
use steerlab_data::{Split, SteerDataset};
use steerlab_nn::Arch;
use steerlab_nn::model::{INPUT_HEIGHT, INPUT_WIDTH};
use steerlab_nn::saliency::{FRAMES_PER_CHUNK, Method, SaliencyConfig};
use steerlab_report::movie::{self, MovieFrame, VideoWriter};

use super::device::parse_device;
use super::export::CheckpointArg;
use crate::progress::Ui;

/// Frame rate of the movie when the dataset's timestamps do not give one.
const FALLBACK_FPS: f64 = 10.0;

/// Frames explained before the movie starts, to fix the heat map's colour scale.
const SCALE_SAMPLE: usize = FRAMES_PER_CHUNK;

/// Percentile of the sample's saliency values drawn at full colour.
const SCALE_PERCENTILE: f64 = 0.99;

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
    /// The run folder.
    #[arg(long, value_hint = ValueHint::DirPath)]
    model: PathBuf,
    /// Checkpoint to show.
    #[arg(long, value_enum, default_value = "best")]
    checkpoint: CheckpointArg,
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
    #[arg(long, default_value_t = movie::DEFAULT_SCALE,
          value_parser = clap::value_parser!(u32).range(1..=i64::from(movie::MAX_SCALE)))]
    scale: u32,
    /// cpu, cuda or cuda:N.
    #[arg(long, env = "STEERLAB_DEVICE")]
    device: Option<String>,
    /// The movie (.mp4, .m4v, .mov or .mkv); needs ffmpeg on PATH.
    #[arg(long, value_hint = ValueHint::FilePath)]
    out: PathBuf,
}

/// Runs `steerlab movie`.
pub fn run(a: MovieArgs, ui: &Ui) -> Result<()> {
    if let Some(f) = a.fps {
        if !f.is_finite() || f <= 0.0 || f > 1000.0 {
            bail!("--fps {f}: the frame rate must be a number in (0, 1000]");
        }
    }
    let ds =
        SteerDataset::open(&a.data).with_context(|| format!("reading {}", a.data.display()))?;
    check_size(&a.model, &ds)?;
    super::eval::check_preprocessing(&a.model, &ds)?;
    let device = parse_device(a.device.as_deref())?;
    let ckpt = a.checkpoint.path(&a.model);
    let (model, _) = steerlab_nn::load_model(&ckpt, device)
        .with_context(|| format!("loading {}", ckpt.display()))?;
    let arch = model.arch();
    let method = a.method.unwrap_or(match arch {
        Arch::PilotNet => Method::VisualBackProp,
        _ => Method::Gradient,
    });
    if method == Method::VisualBackProp && arch != Arch::PilotNet {
        bail!(
            "--method visualbackprop works on PilotNet only, and {} is a {arch}: use --method gradient or ig",
            a.model.display()
        );
    }
    let cfg = SaliencyConfig {
        method,
        ..SaliencyConfig::default()
    };
    cfg.validate()?;

    let mut frames: Vec<usize> = match a.split.split() {
        Some(s) => ds.indices(s),
        None => (0..ds.len()).collect(),
    };
    if frames.is_empty() {
        bail!(
            "{}: the {} split has no frames",
            a.data.display(),
            a.split.name()
        );
    }
    if let Some(n) = a.max_frames {
        frames.truncate(usize::try_from(n).unwrap_or(usize::MAX));
    }
    let fps = a.fps.unwrap_or_else(|| {
        frame_rate(&ds, &frames)
            .or_else(|| frame_rate(&ds, &(0..ds.len()).collect::<Vec<_>>()))
            .unwrap_or(FALLBACK_FPS)
    });
    let caption = caption(&a.model, arch, method);
    let (w, h) = (ds.meta().width, ds.meta().height);
    let (mw, mh) = movie::movie_size(w, h, a.scale);
    // Opened before the saliency work, so a missing ffmpeg or an unwritable folder fails
    // at once.
    let mut writer = VideoWriter::create(&a.out, mw, mh, fps)?;

    // One colour scale for the whole movie: a percentile of a sample's values.
    let sample = spread(&frames, SCALE_SAMPLE);
    let mut cache = explain(&model, &ds, &sample, &cfg)?;
    let saliency_max = percentile_scale(cache.values().map(|(m, _)| m.as_slice()));
    tracing::info!(saliency_max, frames = frames.len(), fps, %method, "movie");

    let pb = ui.bar(frames.len() as u64, "movie");
    let truth = ds.steering_deg();
    let times = ds.timestamps_s();
    for chunk in frames.chunks(FRAMES_PER_CHUNK) {
        let missing: Vec<usize> = chunk
            .iter()
            .copied()
            .filter(|i| !cache.contains_key(i))
            .collect();
        if !missing.is_empty() {
            cache.extend(explain(&model, &ds, &missing, &cfg)?);
        }
        for &i in chunk {
            let (map, predicted) = cache.remove(&i).expect("explained above");
            let rgb = steerlab_data::color::yuv_planar_to_rgb_interleaved(ds.image(i));
            let img = movie::compose(
                &MovieFrame {
                    saliency: Some(&map),
                    saliency_max: Some(saliency_max),
                    predicted_deg: predicted,
                    truth_deg: Some(f64::from(truth[i])),
                    truth_label: "true",
                    caption: &caption,
                    time_s: times[i],
                    ..MovieFrame::new(&rgb, w, h)
                },
                a.scale,
            )
            .with_context(|| format!("drawing frame {i} of {}", a.data.display()))?;
            writer.push(&img)?;
            pb.inc(1);
        }
    }
    pb.finish_and_clear();
    let n = writer.finish()?;
    println!(
        "wrote {} ({n} frames of the {} split, {mw}×{mh}, {} fps, {method} saliency)",
        a.out.display(),
        a.split.name(),
        fmt_fps(fps)
    );
    Ok(())
}

/// The dataset's frames must be the size the model takes and the run was trained on.
fn check_size(run: &Path, ds: &SteerDataset) -> Result<()> {
    let pre = super::predict::run_preprocessing(run)?;
    let m = ds.meta();
    let (w, h) = (m.width, m.height);
    let model = (INPUT_WIDTH as u32, INPUT_HEIGHT as u32);
    if (w, h) != (pre.width, pre.height) || (w, h) != model {
        let trained_on = steerlab_nn::train::RunConfig::read(run)
            .map(|c| format!(" (its training data {})", c.data.path.display()))
            .unwrap_or_default();
        bail!(
            "{} has {w}×{h} frames, but the model {} takes {}×{} frames{trained_on}; \
             prepare the data with the run's preprocessing (steerlab prepare)",
            ds.path().display(),
            run.display(),
            pre.width,
            pre.height,
        );
    }
    Ok(())
}

/// Saliency maps and predictions (degrees) of dataset frames, by frame index.
fn explain(
    model: &steerlab_nn::SteeringModel,
    ds: &SteerDataset,
    frames: &[usize],
    cfg: &SaliencyConfig,
) -> Result<HashMap<usize, (Vec<f32>, f64)>> {
    let e = steerlab_nn::saliency::explain_frames(model, ds, frames, cfg)
        .with_context(|| format!("saliency of {}", ds.path().display()))?;
    let mut out = HashMap::with_capacity(frames.len());
    for (k, &i) in e.frames.iter().enumerate() {
        out.insert(i, (e.map(k)?, e.f_x[k]));
    }
    Ok(out)
}

/// At most `n` of `frames`, evenly spread (first and last included).
fn spread(frames: &[usize], n: usize) -> Vec<usize> {
    if frames.len() <= n {
        return frames.to_vec();
    }
    let mut v: Vec<usize> = (0..n)
        .map(|k| frames[k * (frames.len() - 1) / (n - 1).max(1)])
        .collect();
    v.dedup();
    v
}

/// The [`SCALE_PERCENTILE`] of all values of `maps` (their maximum when that is 0; 0 when
/// every value is).
fn percentile_scale<'a>(maps: impl Iterator<Item = &'a [f32]>) -> f32 {
    let mut v: Vec<f32> = maps.flatten().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f32::total_cmp);
    let k = ((v.len() - 1) as f64 * SCALE_PERCENTILE).round() as usize;
    let p = v[k];
    if p > 0.0 { p } else { v[v.len() - 1].max(0.0) }
}

/// The frame rate of `frames` from their timestamps: 1 / the median interval between
/// consecutive frames of one sequence; `None` without such a pair or outside 0.1–1000 FPS.
fn frame_rate(ds: &SteerDataset, frames: &[usize]) -> Option<f64> {
    let (t, s) = (ds.timestamps_s(), ds.sequence_ids());
    let mut dt: Vec<f64> = frames
        .windows(2)
        .filter(|p| s[p[0]] == s[p[1]])
        .map(|p| t[p[1]] - t[p[0]])
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    if dt.is_empty() {
        return None;
    }
    dt.sort_by(f64::total_cmp);
    let fps = 1.0 / dt[dt.len() / 2];
    let fps = (fps * 1000.0).round() / 1000.0;
    (0.1..=1000.0).contains(&fps).then_some(fps)
}

fn fmt_fps(fps: f64) -> String {
    let s = format!("{fps:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// `arch · strategy · seed N · method`: the strategy from an experiment's run folder
/// (`runs/<arch>-<strategy>/seed-<s>`), else the run folder's name; the seed from the run's
/// config.
fn caption(run: &Path, arch: Arch, method: Method) -> String {
    let name = super::saliency::run_name(run);
    let parent = run
        .parent()
        .and_then(Path::file_name)
        .map(|n| n.to_string_lossy().into_owned());
    let strategy = parent
        .filter(|_| name.starts_with("seed-"))
        .and_then(|p| {
            p.strip_prefix(&format!("{arch}-"))
                .and_then(|s| s.parse::<steerlab_study::Strategy>().ok())
                .map(|s| s.to_string())
        })
        .unwrap_or(name);
    let mut parts = vec![arch.to_string(), strategy];
    if let Ok(cfg) = steerlab_nn::train::RunConfig::read(run) {
        parts.push(format!("seed {}", cfg.train.seed));
    }
    parts.push(method.to_string());
    parts.join(" · ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_spread_and_percentile() {
        let f: Vec<usize> = (10..110).collect();
        let s = spread(&f, 5);
        assert_eq!(s, vec![10, 34, 59, 84, 109]);
        assert_eq!(spread(&f[..3], 5), vec![10, 11, 12]);
        let vals: Vec<f32> = (0..=100).map(|i| i as f32).collect();
        assert_eq!(percentile_scale([vals.as_slice()].into_iter()), 99.0);
        let mostly_zero = [0.0f32, 0.0, 0.0, 2.0];
        assert_eq!(percentile_scale([&mostly_zero[..]].into_iter()), 2.0);
        assert_eq!(percentile_scale([&[0.0f32][..]].into_iter()), 0.0);
    }

    #[test]
    fn test_caption_reads_the_experiment_layout() {
        let d = std::env::temp_dir().join(format!("steerlab-movie-caption-{}", std::process::id()));
        let run = d
            .join("runs")
            .join("pilotnet-finetuned-flipped")
            .join("seed-1");
        assert_eq!(
            caption(&run, Arch::PilotNet, Method::VisualBackProp),
            "pilotnet · finetuned-flipped · visualbackprop"
        );
        assert_eq!(
            caption(&d.join("my-run"), Arch::ResNet18, Method::Gradient),
            "resnet18 · my-run · gradient"
        );
        assert_eq!(fmt_fps(10.0), "10");
        assert_eq!(fmt_fps(29.97), "29.97");
    }
}
