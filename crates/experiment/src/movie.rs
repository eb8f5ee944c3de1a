//! Saliency movies (Donkeycar's `makemovie --salient`, for steerlab's models): the frames a
//! model saw, upscaled, with its saliency map as a heat map, its steering wheel beside the
//! recorded (or reference) one, a caption and the time, encoded as H.264 by ffmpeg
//! ([`steerlab_report::movie`]). [`dataset_movie`] shows a dataset split (`steerlab movie`);
//! [`DriveMovie`] records a closed-loop drive frame by frame ([`crate::drive::drive`]'s
//! `on_frame`) and writes it afterwards (`steerlab drive --video`).
//!
//! One colour scale per movie: the [`SCALE_PERCENTILE`] of the saliency values of a sample of
//! its frames is drawn at full colour, so the heat map means the same in every frame.

use std::collections::HashMap;
use std::path::Path;

use crate::error::{Result, ResultExt, bail};
use steerlab_data::SteerDataset;
use steerlab_nn::saliency::{FRAMES_PER_CHUNK, Method, SaliencyConfig};
use steerlab_nn::{Arch, SteeringModel};
use steerlab_report::movie::{self, MovieFrame, VideoWriter};

use crate::drive::{DriveFrame, DriveReport};
pub use crate::movie_frames::{FALLBACK_FPS, check_fps, fps_text, movie_fps, split_frames};

/// Frames explained before a dataset movie starts, to fix its colour scale.
const SCALE_SAMPLE: usize = FRAMES_PER_CHUNK;

/// Percentile of the sample's saliency values drawn at full colour.
pub const SCALE_PERCENTILE: f64 = 0.99;

/// Upscaling of a drive's movie (200×66 becomes 800×264).
pub const DRIVE_SCALE: u32 = 4;

/// The default saliency method of a movie: VisualBackProp for PilotNet, the gradient for
/// ResNet-18 (Integrated Gradients on a ResNet-18 runs at about 1.5 maps/s on a CPU).
pub fn default_method(arch: Arch) -> Method {
    match arch {
        Arch::PilotNet => Method::VisualBackProp,
        _ => Method::Gradient,
    }
}

/// Refuses a method the architecture cannot explain with (VisualBackProp needs PilotNet's
/// feature maps), naming the run.
pub fn check_method(method: Method, arch: Arch, run: &Path) -> Result<()> {
    if method == Method::VisualBackProp && arch != Arch::PilotNet {
        bail!(
            "--method visualbackprop works on PilotNet only, and {} is a {arch}: use --method gradient or ig",
            run.display()
        );
    }
    Ok(())
}

/// How a dataset movie looks.
#[derive(Debug, Clone)]
pub struct DatasetMovie<'a> {
    /// The saliency method and its settings.
    pub saliency: &'a SaliencyConfig,
    /// The caption of every frame ([`run_caption`]).
    pub caption: &'a str,
    /// Upscaling of the frames.
    pub scale: u32,
}

/// Writes the movie of `frames` (distinct dataset indices, in the order shown) of `ds` as `model`
/// sees them into `writer` (sized [`movie::movie_size`] of the dataset's frames at
/// `opts.scale`); `progress` is called once per frame written. Returns the frames written.
pub fn dataset_movie(
    model: &SteeringModel,
    ds: &SteerDataset,
    frames: &[usize],
    opts: &DatasetMovie<'_>,
    writer: &mut VideoWriter,
    progress: &mut dyn FnMut(),
) -> Result<u64> {
    let sample = spread(frames, SCALE_SAMPLE);
    let mut cache = explain(model, ds, &sample, opts.saliency)?;
    let saliency_max = percentile_scale(cache.values().map(|(m, _)| m.as_slice()));
    tracing::info!(saliency_max, frames = frames.len(), method = %opts.saliency.method, "movie");
    let (w, h) = (ds.meta().width, ds.meta().height);
    let truth = ds.steering_deg();
    let times = ds.timestamps_s();
    let mut written = 0;
    for chunk in frames.chunks(FRAMES_PER_CHUNK) {
        let missing: Vec<usize> = chunk
            .iter()
            .copied()
            .filter(|i| !cache.contains_key(i))
            .collect();
        if !missing.is_empty() {
            cache.extend(explain(model, ds, &missing, opts.saliency)?);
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
                    caption: opts.caption,
                    time_s: times[i],
                    ..MovieFrame::new(&rgb, w, h)
                },
                opts.scale,
            )
            .with_context(|| format!("drawing frame {i} of {}", ds.path().display()))?;
            writer.push(&img)?;
            written += 1;
            progress();
        }
    }
    Ok(written)
}

/// Saliency maps and predictions (degrees) of dataset frames, by frame index.
fn explain(
    model: &SteeringModel,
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

/// The [`SCALE_PERCENTILE`] of all finite values of `maps` (their maximum when that is 0; 0
/// when every value is).
pub fn percentile_scale<'a>(maps: impl Iterator<Item = &'a [f32]>) -> f32 {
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
/// consecutive frames of one sequence, to 3 decimals; `None` without such a pair or outside
/// 0.1–1000 FPS.
pub fn frame_rate(ds: &SteerDataset, frames: &[usize]) -> Option<f64> {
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

/// `arch · strategy · seed N · method`: the strategy from an experiment's run folder
/// (`runs/<arch>-<strategy>/seed-<s>`), else the run folder's name; the seed from the run's
/// config when it has one.
pub fn run_caption(run: &Path, arch: Arch, method: Method) -> String {
    let name = crate::attention::run_name(run);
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

/// One frame of a drive, kept for its movie.
struct Kept {
    rgb: Vec<u8>,
    width: u32,
    height: u32,
    map: Vec<f32>,
    model_deg: f64,
    reference_deg: f64,
    offset_m: f64,
    interventions: usize,
    now: bool,
    t_s: f64,
}

/// The movie of a closed-loop drive: [`DriveMovie::record`] every frame the model drove on,
/// then [`DriveMovie::write`]. Each frame shows the camera with the model's saliency
/// ([`default_method`]), the model's and the reference driver's wheels, the lateral offset and
/// the interventions (the frame of each one marked).
pub struct DriveMovie {
    saliency: SaliencyConfig,
    kept: Vec<Kept>,
    last_interventions: usize,
}

impl DriveMovie {
    /// A movie of `arch`'s drive, explained with [`default_method`].
    pub fn new(arch: Arch) -> DriveMovie {
        DriveMovie {
            saliency: SaliencyConfig::new(default_method(arch)),
            kept: Vec::new(),
            last_interventions: 0,
        }
    }

    /// The saliency method of the movie.
    pub fn method(&self) -> Method {
        self.saliency.method
    }

    /// Explains `f` with `model` and keeps it.
    pub fn record(&mut self, model: &SteeringModel, f: &DriveFrame<'_>) -> Result<()> {
        let x = tch::Tensor::from_slice(&f.frame.yuv).view([
            1,
            3,
            f.frame.height as i64,
            f.frame.width as i64,
        ]);
        let e = steerlab_nn::saliency::explain(model, &x, &self.saliency)?;
        self.kept.push(Kept {
            rgb: f.frame.rgb.clone(),
            width: f.frame.width,
            height: f.frame.height,
            map: e.map(0)?,
            model_deg: f.model_deg,
            reference_deg: f.step.reference_deg,
            offset_m: f.step.lateral_offset_m,
            interventions: f.interventions,
            now: f.interventions > self.last_interventions,
            t_s: f.step.t_s,
        });
        self.last_interventions = f.interventions;
        Ok(())
    }

    /// Writes the recorded frames to `path` at `fps`, captioned from `report`; returns the
    /// frames written.
    pub fn write(&self, path: &Path, report: &DriveReport, fps: f64) -> Result<usize> {
        let Some(first) = self.kept.first() else {
            bail!("no frames to write to {}", path.display());
        };
        let (w, h) = (first.width, first.height);
        let (mw, mh) = movie::movie_size(w, h, DRIVE_SCALE);
        // Every 7th value: the percentile of a drive's millions of values, at a seventh of
        // the sorting.
        let sample: Vec<f32> = self
            .kept
            .iter()
            .flat_map(|k| k.map.iter().copied())
            .step_by(7)
            .collect();
        let max = percentile_scale(std::iter::once(sample.as_slice()));
        let caption = format!(
            "{} · {} · {} route {} · {}",
            report.model,
            report.arch,
            report.domain,
            report.route_seed,
            self.method()
        );
        let mut writer = VideoWriter::create(path, mw, mh, fps)?;
        for k in &self.kept {
            let img = movie::compose(
                &MovieFrame {
                    saliency: Some(&k.map),
                    saliency_max: Some(max),
                    predicted_deg: k.model_deg,
                    truth_deg: Some(k.reference_deg),
                    truth_label: "reference",
                    lateral_offset_m: Some(k.offset_m),
                    interventions: Some(k.interventions as u32),
                    intervention_now: k.now,
                    caption: &caption,
                    time_s: k.t_s,
                    ..MovieFrame::new(&k.rgb, k.width, k.height)
                },
                DRIVE_SCALE,
            )?;
            writer.push(&img)?;
        }
        Ok(writer.finish()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_keeps_the_ends_and_the_percentile_ignores_zeros_and_nans() {
        let f: Vec<usize> = (10..110).collect();
        assert_eq!(spread(&f, 5), vec![10, 34, 59, 84, 109]);
        assert_eq!(spread(&f[..3], 5), vec![10, 11, 12]);
        let vals: Vec<f32> = (0..=100).map(|i| i as f32).collect();
        assert_eq!(percentile_scale([vals.as_slice()].into_iter()), 99.0);
        let mostly_zero = [0.0f32, 0.0, 0.0, 2.0];
        assert_eq!(percentile_scale([&mostly_zero[..]].into_iter()), 2.0);
        assert_eq!(percentile_scale([&[0.0f32][..]].into_iter()), 0.0);
        assert_eq!(percentile_scale([&[f32::NAN][..]].into_iter()), 0.0);
    }

    #[test]
    fn the_caption_reads_the_experiment_layout() {
        let d = std::env::temp_dir().join(format!("steerlab-movie-caption-{}", std::process::id()));
        let run = d
            .join("runs")
            .join("pilotnet-finetuned-flipped")
            .join("seed-1");
        assert_eq!(
            run_caption(&run, Arch::PilotNet, Method::VisualBackProp),
            "pilotnet · finetuned-flipped · visualbackprop"
        );
        assert_eq!(
            run_caption(&d.join("my-run"), Arch::ResNet18, Method::Gradient),
            "resnet18 · my-run · gradient"
        );
    }

    #[test]
    fn visualbackprop_is_refused_on_resnet_naming_the_run() {
        let e = check_method(Method::VisualBackProp, Arch::ResNet18, Path::new("runs/r"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("runs/r") && e.contains("resnet18"), "{e}");
        assert!(check_method(Method::Gradient, Arch::ResNet18, Path::new("r")).is_ok());
        assert_eq!(default_method(Arch::PilotNet), Method::VisualBackProp);
        assert_eq!(default_method(Arch::ResNet18), Method::Gradient);
    }
}
