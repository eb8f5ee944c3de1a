//! Lane lines of camera images or of `.steer` datasets, written to an output folder: what
//! `steerlab lanes` does.
//!
//! - [`lanes_of_images`]: per image an edge map (`STEM.edges.png`), an overlay with the ROI,
//!   the lines and their confidences (`STEM.overlay.png`) and the lines as JSON
//!   (`STEM.lanes.json`).
//! - [`lanes_of_datasets`]: per dataset the lines over one split with their fallbacks and trust
//!   counts, the accuracy against the ground-truth lanes when the file has them, a per-condition
//!   accuracy (condition labels from the simulator's `NAME.conditions.csv` sidecar, else the
//!   file's stem), overlays and edge maps of a seeded sample of frames, Figs. 3 and 4 of the
//!   first sampled frame with both lines, and `lanes.json`; over all datasets, with ground truth,
//!   the per-condition table (`conditions.md`, `conditions.json`). With several datasets each
//!   file name starts with the dataset's stem and `_`.
//!
//! Every file is written atomically ([`steerlab_data::atomic::write_atomic`]). Progress and the
//! numbers to show come as [`LanesEvent`]s through a callback; the functions never print.
//!
//! ```
//! use steerlab_lanes::run::{LanesEvent, LanesOptions, lanes_of_images};
//! let dir = tempfile::tempdir().unwrap();
//! let grey = dir.path().join("grey.png");
//! image::RgbImage::from_pixel(200, 66, image::Rgb([90, 90, 90])).save(&grey).unwrap();
//! let opts = LanesOptions::new(dir.path().join("out"));
//! let done = lanes_of_images(&[grey], true, &opts, &mut |_e: LanesEvent<'_>| {}).unwrap();
//! assert!(!done.images[0].trusted);
//! assert!(done.images[0].json.exists());
//! ```

use std::path::{Path, PathBuf};

use image::{GrayImage, RgbImage};
use serde::Serialize;
use steerlab_data::atomic::{AtomicWriteError, write_atomic};
use steerlab_data::preprocess::yuv_planar_to_image;
use steerlab_data::{DataError, FrameLanes, PreprocessConfig, Split, SteerDataset};

use crate::accuracy::{
    ConditionAccuracy, DEFAULT_TOLERANCE_PX, LaneAccuracy, condition_table, lane_accuracy,
    lane_accuracy_by_group,
};
use crate::confidence::{FrameConfidence, TrustCounts, TrustPolicy};
use crate::detect::{EgoLanes, LaneDetector, LaneDetectorConfig};
use crate::error::LanesError;
use crate::overlay::{
    render_fig3, render_fig4, render_overlay_confidence, save_edges_png, save_png,
};
use crate::sequence::{FallbackCounts, SequenceLanes};

/// Scale of the overlays and figures relative to the frame.
const OVERLAY_SCALE: u32 = 4;

/// Points per line in an image's JSON (`left_points`, `right_points`).
const POLYLINE_POINTS: usize = 12;

/// Settings shared by [`lanes_of_images`] and [`lanes_of_datasets`].
#[derive(Debug, Clone, PartialEq)]
pub struct LanesOptions {
    /// The lane detector (validated by [`LaneDetector::new`]).
    pub detector: LaneDetectorConfig,
    /// Which frames are trusted and used (`policy.min_confidence` must be in [0, 1]).
    pub policy: TrustPolicy,
    /// The output folder (created with its parents).
    pub out: PathBuf,
    /// How [`lanes_of_images`] prepares raw camera images (default: the paper's crop of the
    /// top 400 of 1,200 rows and 200×66). A camera whose horizon sits elsewhere needs its own
    /// crop: the detector assumes the horizon near the prepared frame's top row
    /// ([`crate::detect::PAPER_HORIZON_Y`]).
    pub preprocess: PreprocessConfig,
}

impl LanesOptions {
    /// The default detector and trust policy, writing to `out`.
    pub fn new(out: impl Into<PathBuf>) -> Self {
        Self {
            detector: LaneDetectorConfig::default(),
            policy: TrustPolicy::default(),
            out: out.into(),
            preprocess: PreprocessConfig::default(),
        }
    }
}

/// Which frames of a dataset [`lanes_of_datasets`] uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DatasetSampling {
    /// The split whose frames are detected and scored.
    pub split: Split,
    /// Frames of the split drawn for overlays (all of them when the split has fewer).
    pub samples: usize,
    /// Seed of that draw: the same seed and split give the same frames as the saliency
    /// analysis's sample (`steerlab_nn::saliency::sample_indices`).
    pub seed: u64,
}

impl Default for DatasetSampling {
    /// The test split, 8 overlays, seed 0.
    fn default() -> Self {
        Self {
            split: Split::Test,
            samples: 8,
            seed: 0,
        }
    }
}

/// What is being worked through, for a progress display.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// The images of [`lanes_of_images`], one [`LanesEvent::Image`] each.
    Images,
    /// A dataset's overlays, one [`LanesEvent::Overlay`] each.
    Overlays,
}

/// Progress and results as they come, for a display.
#[derive(Debug)]
pub enum LanesEvent<'a> {
    /// A stage of `total` items starts.
    Started {
        /// What is worked through.
        stage: Stage,
        /// Items to do.
        total: u64,
    },
    /// One image is done: its lines found and its files written.
    Image(&'a ImageLanes),
    /// A dataset's split is detected (and, with ground truth, scored); its overlays follow.
    Detected(&'a DatasetDetection),
    /// One overlay (and edge map) of a dataset's frame is written.
    Overlay {
        /// The dataset.
        data: &'a Path,
        /// The frame's index in the dataset.
        frame: usize,
    },
    /// The current stage is done.
    Finished,
    /// A dataset is done: its `lanes.json` written.
    Dataset(&'a DatasetLanes),
    /// The per-condition table over all datasets (Markdown), before its files are written.
    ConditionTable(&'a str),
}

/// A bar per stage (`lanes`, `overlays`); each image's line (unless quiet), each dataset's
/// detection, files and the condition table on stdout.
impl steerlab_data::progress::Progress for LanesEvent<'_> {
    fn show(&self) -> Vec<steerlab_data::progress::Show> {
        use steerlab_data::progress::Show;
        let bar = |stage: &Stage| match stage {
            Stage::Images => "lanes",
            Stage::Overlays => "overlays",
        };
        match self {
            LanesEvent::Started { stage, total } => vec![Show::Bar {
                id: bar(stage),
                label: bar(stage).into(),
                total: *total,
                position: 0,
                message: None,
            }],
            LanesEvent::Image(i) => vec![Show::Info(i.to_string()), Show::Step("lanes")],
            LanesEvent::Overlay { .. } => vec![Show::Step("overlays")],
            LanesEvent::Finished => vec![Show::Clear("lanes"), Show::Clear("overlays")],
            LanesEvent::Detected(d) => vec![Show::Out(d.to_string())],
            LanesEvent::Dataset(d) => vec![Show::Out(format!("wrote {}", d.json.display()))],
            LanesEvent::ConditionTable(table) => vec![Show::Out(table.to_string())],
        }
    }
}

/// One image's result from [`lanes_of_images`]; its `Display` is a one-line summary.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageLanes {
    /// The image file.
    pub path: PathBuf,
    /// The ego lane's lines (no fallback in a single image).
    pub lanes: EgoLanes,
    /// The lines' confidences.
    pub confidence: FrameConfidence,
    /// Whether the frame is trusted under the policy.
    pub trusted: bool,
    /// The edge map written.
    pub edges: PathBuf,
    /// The overlay written.
    pub overlay: PathBuf,
    /// The JSON written.
    pub json: PathBuf,
    /// A raw image whose road lines meet away from the detector's horizon
    /// ([`crate::horizon::horizon_mismatch`]): the warning.
    pub horizon_warning: Option<String>,
}

/// What [`lanes_of_images`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct ImagesSummary {
    /// Per image, in the order given.
    pub images: Vec<ImageLanes>,
    /// Detections and missing lines over all images.
    pub counts: FallbackCounts,
}

/// A dataset's split after detection: the numbers shown before its overlays are drawn (its
/// `Display`: detections, fallbacks, trust and, with ground truth, accuracy, one line each).
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetDetection {
    /// The `.steer` file.
    pub data: PathBuf,
    /// The split detected.
    pub split: Split,
    /// Detections and fallbacks over the split.
    pub counts: FallbackCounts,
    /// Trusted, low-confidence and undetected frames under the policy.
    pub trust: TrustCounts,
    /// The policy applied.
    pub policy: TrustPolicy,
    /// Accuracy against the ground-truth lanes, when the file has them.
    pub accuracy: Option<LaneAccuracy>,
    /// When the road's lines of the split's frames meet away from the detector's horizon
    /// ([`crate::horizon::dataset_mismatch`]): the warning.
    pub horizon_warning: Option<String>,
}

/// One dataset's result from [`lanes_of_datasets`].
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetLanes {
    /// Detection, trust and accuracy over the split.
    pub detection: DatasetDetection,
    /// Accuracy per condition label (empty without ground truth).
    pub conditions: Vec<ConditionAccuracy>,
    /// Dataset indices of the frames drawn as overlays, ascending.
    pub samples: Vec<usize>,
    /// The `lanes.json` written.
    pub json: PathBuf,
}

/// The per-condition table over all datasets and its files.
#[derive(Debug, Clone, PartialEq)]
pub struct ConditionsTable {
    /// The table as Markdown (as in `conditions.md`).
    pub markdown: String,
    /// `conditions.md`.
    pub markdown_path: PathBuf,
    /// `conditions.json`: the rows.
    pub json_path: PathBuf,
}

/// What [`lanes_of_datasets`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetsSummary {
    /// Per dataset, in the order given.
    pub datasets: Vec<DatasetLanes>,
    /// The per-condition table, when any dataset had ground truth.
    pub conditions: Option<ConditionsTable>,
}

impl std::fmt::Display for ImageLanes {
    /// One line: each side's source and confidence score, and whether the frame is trusted.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let score = |c: Option<crate::confidence::LineConfidence>| c.map_or(0.0, |c| c.score);
        write!(
            f,
            "{}: left {:?} ({:.2}), right {:?} ({:.2}), trusted {}",
            self.path.display(),
            self.lanes.left.source,
            score(self.confidence.left),
            self.lanes.right.source,
            score(self.confidence.right),
            self.trusted,
        )?;
        if let Some(w) = &self.horizon_warning {
            write!(f, "; warning: {w}")?;
        }
        Ok(())
    }
}

impl std::fmt::Display for DatasetDetection {
    /// Three lines (four with ground truth): detections, fallbacks, trust and accuracy.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (c, t, p) = (self.counts, self.trust, self.policy);
        writeln!(
            f,
            "{}: {} {} frames, both lines detected in {} ({:.1} %)",
            self.data.display(),
            c.frames,
            self.split.name(),
            c.both_detected,
            100.0 * c.both_detected as f64 / c.frames.max(1) as f64
        )?;
        writeln!(
            f,
            "  fallbacks  left: previous frame {}, median {}, missing {}; right: previous frame {}, median {}, missing {}",
            c.left.previous_frame,
            c.left.dataset_median,
            c.left.missing,
            c.right.previous_frame,
            c.right.dataset_median,
            c.right.missing
        )?;
        let fallbacks = if p.use_fallbacks { "used" } else { "not used" };
        write!(
            f,
            "  trust      {} trusted, {} low confidence, {} not detected; {} used, {} excluded (min confidence {}, fallbacks {fallbacks}){}",
            t.trusted,
            t.low_confidence,
            t.not_detected,
            t.used,
            t.excluded(),
            p.min_confidence,
            if t.is_enough(&p) {
                String::new()
            } else {
                format!(
                    "; fewer than {} used frames: too few to draw region-share findings from",
                    p.min_frames
                )
            },
        )?;
        if let Some(w) = &self.horizon_warning {
            write!(f, "\n  warning    {w}")?;
        }
        if let Some(acc) = &self.accuracy {
            write!(
                f,
                "\n  accuracy   {:.1} % of {} frames within {} px at the bottom row; bottom error mean {:.2} px, p95 {:.2} px; mid-ROI mean {:.2} px, p95 {:.2} px",
                100.0 * acc.within_tolerance_rate,
                acc.frames,
                acc.tolerance_px,
                acc.bottom.mean_px,
                acc.bottom.p95_px,
                acc.mid_roi.mean_px,
                acc.mid_roi.p95_px
            )?;
        }
        Ok(())
    }
}

/// Errors of [`lanes_of_images`] and [`lanes_of_datasets`]: the file or option at fault, with
/// the underlying error as the source.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// An option out of range, named as `struct.field` of [`LanesOptions`].
    #[error("invalid lanes option `{option}` = {value}: {reason}")]
    InvalidOption {
        /// The option (e.g. `policy.min_confidence`).
        option: &'static str,
        /// The value given.
        value: String,
        /// What is allowed.
        reason: &'static str,
    },
    /// A detector setting, a frame size or a figure that cannot be drawn.
    #[error(transparent)]
    Lanes(#[from] LanesError),
    /// The output folder could not be created.
    #[error("creating {}", path.display())]
    CreateDir {
        /// The folder.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// An image could not be read, or is not of the prepared size.
    #[error(transparent)]
    Frame(#[from] steerlab_data::preprocess::LoadFrameError),
    /// Lane detection failed on an image or a dataset.
    #[error("detecting lanes in {}", path.display())]
    Detect {
        /// The image or dataset.
        path: PathBuf,
        /// The cause.
        #[source]
        source: LanesError,
    },
    /// Lane detection failed on one frame of a dataset.
    #[error("{}: frame {frame}", data.display())]
    DetectFrame {
        /// The dataset.
        data: PathBuf,
        /// The frame's index.
        frame: usize,
        /// The cause.
        #[source]
        source: LanesError,
    },
    /// A PNG could not be written.
    #[error("writing {}", path.display())]
    WritePng {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: LanesError,
    },
    /// A `.steer` file could not be opened.
    #[error("reading {}", path.display())]
    OpenDataset {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: DataError,
    },
    /// The split has no frames.
    #[error("{}: the {} split is empty", data.display(), split.name())]
    EmptySplit {
        /// The dataset.
        data: PathBuf,
        /// The split.
        split: Split,
    },
    /// The simulator's conditions sidecar could not be read.
    #[error(transparent)]
    Conditions(#[from] steerlab_data::sidecars::SidecarError),
    /// The conditions sidecar has no row for a frame of the split.
    #[error("{}: no row for frame {frame}", sidecar.display())]
    NoConditionsRow {
        /// The sidecar.
        sidecar: PathBuf,
        /// The frame's index.
        frame: usize,
    },
    /// A JSON or Markdown file could not be written.
    #[error(transparent)]
    Write(#[from] AtomicWriteError),
    /// A JSON value could not be serialised.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
}

/// Result with [`RunError`].
pub type RunResult<T> = std::result::Result<T, RunError>;

/// The detector of `opts`, after checking the policy and creating the output folder.
fn start(opts: &LanesOptions) -> RunResult<LaneDetector> {
    let det = LaneDetector::new(opts.detector.clone())?;
    let m = opts.policy.min_confidence;
    if !(0.0..=1.0).contains(&m) {
        return Err(RunError::InvalidOption {
            option: "policy.min_confidence",
            value: m.to_string(),
            reason: "must be in [0, 1]",
        });
    }
    std::fs::create_dir_all(&opts.out).map_err(|source| RunError::CreateDir {
        path: opts.out.clone(),
        source,
    })?;
    Ok(det)
}

/// Refuses a crop that leaves no rows of the frame.
fn check_crop(pre: &PreprocessConfig) -> RunResult<()> {
    pre.validate().map_err(|_| RunError::InvalidOption {
        option: "preprocess.crop_top_px",
        value: pre.crop_top_px.to_string(),
        reason: "must be below the reference height (1,200 rows by default)",
    })
}

/// [`crate::horizon::horizon_mismatch`] of the raw image `path` (read again at its native
/// size), logged as a warning too.
fn image_horizon_warning(
    path: &Path,
    det: &LaneDetector,
    pre: &PreprocessConfig,
) -> Option<String> {
    let hy = det.config().horizon_y?;
    let img = image::open(path).ok()?.to_rgb8();
    let w = crate::horizon::horizon_mismatch(&img, pre, hy)?;
    tracing::warn!("{}: {w}", path.display());
    Some(w)
}

/// Detects the lane lines of camera images and writes, per image `STEM`, `STEM.edges.png`,
/// `STEM.overlay.png` and `STEM.lanes.json` into `opts.out`.
///
/// Images are cropped and resized like `prepare` does (`opts.preprocess`) unless
/// `prepared`, when each must already be a 200×66 RGB frame. Every image is read before any
/// file is written. Emits [`LanesEvent::Started`] ([`Stage::Images`]), one
/// [`LanesEvent::Image`] per image, then [`LanesEvent::Finished`].
pub fn lanes_of_images(
    images: &[PathBuf],
    prepared: bool,
    opts: &LanesOptions,
    on_event: &mut dyn FnMut(LanesEvent<'_>),
) -> RunResult<ImagesSummary> {
    let det = start(opts)?;
    let pre = &opts.preprocess;
    if !prepared {
        check_crop(pre)?;
    }
    let frames = steerlab_data::preprocess::load_frames(images, prepared, pre)?;
    let mut counts = FallbackCounts::default();
    let mut done = Vec::with_capacity(images.len());
    on_event(LanesEvent::Started {
        stage: Stage::Images,
        total: images.len() as u64,
    });
    for (path, yuv) in images.iter().zip(&frames) {
        let rgb = yuv_planar_to_image(yuv, pre.width, pre.height);
        let (d, lanes) = det
            .detect_image_yuv(yuv, pre.width, pre.height)
            .map_err(|source| RunError::Detect {
                path: path.clone(),
                source,
            })?;
        counts.add(&lanes);
        let trusted = opts.policy.is_trusted(&lanes, &d.confidence);
        let stem = stem_or(path, "image");
        let (edges, overlay) = write_frame(
            &det,
            &opts.policy,
            &opts.out,
            &stem,
            &rgb,
            &d.edges,
            &lanes,
            &d.confidence,
        )?;
        let json = opts.out.join(format!("{stem}.lanes.json"));
        let horizon_warning = (!prepared).then(|| image_horizon_warning(path, &det, pre));
        let horizon_warning = horizon_warning.flatten();
        let h = pre.height as f32;
        let value = serde_json::json!({
            "image": path.display().to_string(),
            "prepared": prepared,
            "width": pre.width,
            "height": pre.height,
            "lanes": lanes,
            "left_points": lanes.left.line.map(|l| l.polyline(h, 0.0, POLYLINE_POINTS)),
            "right_points": lanes.right.line.map(|l| l.polyline(h, 0.0, POLYLINE_POINTS)),
            "left_inliers": d.left_inliers,
            "right_inliers": d.right_inliers,
            "confidence": d.confidence,
            "trusted": trusted,
            "horizon_warning": horizon_warning,
            "adaptive": d.adaptive,
            "config": det.config(),
        });
        write_json(&json, &value)?;
        done.push(ImageLanes {
            path: path.clone(),
            lanes,
            confidence: d.confidence,
            trusted,
            edges,
            overlay,
            json,
            horizon_warning,
        });
        on_event(LanesEvent::Image(done.last().expect("just pushed")));
    }
    on_event(LanesEvent::Finished);
    Ok(ImagesSummary {
        images: done,
        counts,
    })
}

/// Detects the lane lines over `sampling.split` of each `.steer` file in `data` and writes,
/// per dataset, `lanes.json`, the overlays and edge maps of `sampling.samples` seeded frames
/// (`frameNNNNNN.overlay.png`, `frameNNNNNN.edges.png`) and Figs. 3 and 4 of the first sampled
/// frame with both lines (`fig3_regions.png`, `fig4_roi_regions.png`); with several datasets
/// every name starts with the dataset's stem and `_`. When any dataset has ground-truth lanes,
/// the per-condition accuracy over all of them goes to `conditions.md` and `conditions.json`.
///
/// Emits per dataset [`LanesEvent::Detected`], [`LanesEvent::Started`] ([`Stage::Overlays`]),
/// one [`LanesEvent::Overlay`] per sampled frame, [`LanesEvent::Finished`] and
/// [`LanesEvent::Dataset`]; at the end [`LanesEvent::ConditionTable`] when there is a table.
pub fn lanes_of_datasets(
    data: &[PathBuf],
    sampling: &DatasetSampling,
    opts: &LanesOptions,
    on_event: &mut dyn FnMut(LanesEvent<'_>),
) -> RunResult<DatasetsSummary> {
    let det = start(opts)?;
    let prefix = data.len() > 1;
    let mut datasets = Vec::with_capacity(data.len());
    let mut rows = Vec::new();
    for path in data {
        let done = dataset(path, sampling, opts, &det, prefix, on_event)?;
        rows.extend(done.conditions.iter().cloned());
        on_event(LanesEvent::Dataset(&done));
        datasets.push(done);
    }
    let mut conditions = None;
    if !rows.is_empty() {
        let markdown = condition_table(&rows);
        on_event(LanesEvent::ConditionTable(&markdown));
        let markdown_path = opts.out.join("conditions.md");
        write_atomic(&markdown_path, markdown.as_bytes())?;
        let json_path = opts.out.join("conditions.json");
        write_json(&json_path, &rows)?;
        conditions = Some(ConditionsTable {
            markdown,
            markdown_path,
            json_path,
        });
    }
    Ok(DatasetsSummary {
        datasets,
        conditions,
    })
}

/// One dataset of [`lanes_of_datasets`]; `prefix`: file names start with the stem and `_`.
fn dataset(
    data: &Path,
    sampling: &DatasetSampling,
    opts: &LanesOptions,
    det: &LaneDetector,
    prefix: bool,
    on_event: &mut dyn FnMut(LanesEvent<'_>),
) -> RunResult<DatasetLanes> {
    let prefix = if prefix {
        format!("{}_", stem_or(data, "data"))
    } else {
        String::new()
    };
    let ds = SteerDataset::open(data).map_err(|source| RunError::OpenDataset {
        path: data.to_path_buf(),
        source,
    })?;
    let split = sampling.split;
    let idx = ds.indices(split);
    if idx.is_empty() {
        return Err(RunError::EmptySplit {
            data: data.to_path_buf(),
            split,
        });
    }
    let run = DatasetRun {
        data,
        ds,
        idx,
        det,
        opts,
        prefix,
    };
    let seq = det
        .detect_dataset(&run.ds, &run.idx)
        .map_err(|source| RunError::Detect {
            path: data.to_path_buf(),
            source,
        })?;
    let (detection, truth) = run.detection(&seq, split);
    on_event(LanesEvent::Detected(&detection));
    let conditions = match &truth {
        Some(t) => run.conditions(&seq, t)?,
        None => Vec::new(),
    };
    let positions: Vec<usize> = (0..run.idx.len()).collect();
    let picks = sample_indices(&positions, sampling.samples, sampling.seed);
    run.write_samples(&seq, &picks, on_event)?;
    let samples: Vec<usize> = picks.iter().map(|&k| run.idx[k]).collect();
    let json = run.write_json(&seq, &detection, &conditions, &samples, sampling)?;
    Ok(DatasetLanes {
        detection,
        conditions,
        samples,
        json,
    })
}

/// One dataset of [`lanes_of_datasets`] being worked on: the frames `idx` of its split.
struct DatasetRun<'a> {
    data: &'a Path,
    ds: SteerDataset,
    idx: Vec<usize>,
    det: &'a LaneDetector,
    opts: &'a LanesOptions,
    /// What every file name starts with.
    prefix: String,
}

impl DatasetRun<'_> {
    /// Detection, trust and accuracy over the split, with the ground-truth lanes when the
    /// file stores them.
    fn detection(
        &self,
        seq: &SequenceLanes,
        split: Split,
    ) -> (DatasetDetection, Option<Vec<Option<FrameLanes>>>) {
        let policy = &self.opts.policy;
        let roi = &self.det.config().roi;
        let h = self.ds.meta().height;
        let truth: Option<Vec<_>> = self
            .ds
            .meta()
            .has_lanes
            .then(|| self.idx.iter().map(|&i| self.ds.lanes(i)).collect());
        let detection = DatasetDetection {
            data: self.data.to_path_buf(),
            split,
            counts: seq.counts,
            trust: seq.trust_counts(policy),
            policy: *policy,
            accuracy: truth
                .as_ref()
                .map(|t| lane_accuracy(&seq.lanes, t, h, roi, DEFAULT_TOLERANCE_PX)),
            horizon_warning: self.horizon_warning(),
        };
        (detection, truth)
    }

    /// [`crate::horizon::dataset_mismatch`] over frames spread evenly over the split.
    fn horizon_warning(&self) -> Option<String> {
        let hy = self.det.config().horizon_y?;
        let m = self.ds.meta();
        let n = crate::horizon::DATASET_FRAMES.min(self.idx.len());
        let frames: Vec<RgbImage> = (0..n)
            .map(|k| self.idx[k * self.idx.len() / n])
            .map(|i| yuv_planar_to_image(self.ds.image(i), m.width, m.height))
            .collect();
        crate::horizon::dataset_mismatch(&frames, hy)
    }

    /// The accuracy per condition label against the ground truth `truth`.
    fn conditions(
        &self,
        seq: &SequenceLanes,
        truth: &[Option<FrameLanes>],
    ) -> RunResult<Vec<ConditionAccuracy>> {
        Ok(lane_accuracy_by_group(
            &seq.lanes,
            &seq.confidence,
            truth,
            &frame_groups(self.data, &self.idx)?,
            self.ds.meta().height,
            &self.det.config().roi,
            &self.opts.policy,
        ))
    }

    /// Writes the overlays and edge maps of the sampled frames `idx[k]` for `k` in `picks`,
    /// and Figs. 3 and 4 of the first with both lines.
    fn write_samples(
        &self,
        seq: &SequenceLanes,
        picks: &[usize],
        on_event: &mut dyn FnMut(LanesEvent<'_>),
    ) -> RunResult<()> {
        let (data, det, opts, prefix) = (self.data, self.det, self.opts, &self.prefix);
        let (w, h) = (self.ds.meta().width, self.ds.meta().height);
        let roi = &det.config().roi;
        on_event(LanesEvent::Started {
            stage: Stage::Overlays,
            total: picks.len() as u64,
        });
        let mut figs_done = false;
        for &k in picks {
            let i = self.idx[k];
            let yuv = self.ds.image(i);
            let d = det
                .detect_yuv(yuv, w, h)
                .map_err(|source| RunError::DetectFrame {
                    data: data.to_path_buf(),
                    frame: i,
                    source,
                })?;
            let rgb = yuv_planar_to_image(yuv, w, h);
            let lanes = seq.lanes[k];
            write_frame(
                det,
                &opts.policy,
                &opts.out,
                &format!("{prefix}frame{i:06}"),
                &rgb,
                &d.edges,
                &lanes,
                &seq.confidence_at(k),
            )?;
            if !figs_done && lanes.lines().is_some() {
                let f3 = opts.out.join(format!("{prefix}fig3_regions.png"));
                write_png(&f3, &render_fig3(&rgb, &lanes, OVERLAY_SCALE)?)?;
                let f4 = opts.out.join(format!("{prefix}fig4_roi_regions.png"));
                let fig4 = render_fig4(&rgb, &d.edges, &lanes, roi, OVERLAY_SCALE)?;
                write_png(&f4, &fig4)?;
                figs_done = true;
            }
            on_event(LanesEvent::Overlay { data, frame: i });
        }
        on_event(LanesEvent::Finished);
        Ok(())
    }

    /// Writes the dataset's `lanes.json`; returns its path.
    fn write_json(
        &self,
        seq: &SequenceLanes,
        detection: &DatasetDetection,
        conditions: &[ConditionAccuracy],
        samples: &[usize],
        sampling: &DatasetSampling,
    ) -> RunResult<PathBuf> {
        let policy = &self.opts.policy;
        let json = self.opts.out.join(format!("{}lanes.json", self.prefix));
        let c = detection.counts;
        let value = serde_json::json!({
            "data": self.data.display().to_string(),
            "split": sampling.split.name(),
            "frames": c.frames,
            "counts": c,
            "median_left": seq.median_left,
            "median_right": seq.median_right,
            "accuracy": detection.accuracy,
            "trust": detection.trust,
            "excluded": detection.trust.excluded(),
            "enough_frames": detection.trust.is_enough(policy),
            "policy": policy,
            "conditions": conditions,
            "samples": samples,
            "seed": sampling.seed,
            "config": self.det.config(),
        });
        write_json(&json, &value)?;
        Ok(json)
    }
}

/// The condition label of each dataset frame `idx[k]`: from the simulator's sidecar
/// (`NAME.conditions.csv`) when it exists, else the file's stem.
fn frame_groups(data: &Path, idx: &[usize]) -> RunResult<Vec<String>> {
    let side = steerlab_data::sidecars::conditions_sidecar(data);
    if side.exists() {
        let rows = steerlab_data::sidecars::read_conditions_csv(&side)?;
        return idx
            .iter()
            .map(|&i| {
                rows.get(i)
                    .map(|(_, c)| c.label())
                    .ok_or_else(|| RunError::NoConditionsRow {
                        sidecar: side.clone(),
                        frame: i,
                    })
            })
            .collect();
    }
    Ok(vec![stem_or(data, "data"); idx.len()])
}

/// Writes the edge PNG and the overlay of one frame (`STEM.edges.png`, `STEM.overlay.png`);
/// returns their paths.
#[allow(clippy::too_many_arguments)]
fn write_frame(
    det: &LaneDetector,
    policy: &TrustPolicy,
    out: &Path,
    stem: &str,
    rgb: &RgbImage,
    edges: &GrayImage,
    lanes: &EgoLanes,
    conf: &FrameConfidence,
) -> RunResult<(PathBuf, PathBuf)> {
    let e = out.join(format!("{stem}.edges.png"));
    save_edges_png(edges, &e).map_err(|source| RunError::WritePng {
        path: e.clone(),
        source,
    })?;
    let o = out.join(format!("{stem}.overlay.png"));
    let roi = &det.config().roi;
    let img = render_overlay_confidence(rgb, edges, lanes, conf, roi, policy, OVERLAY_SCALE);
    write_png(&o, &img)?;
    Ok((e, o))
}

/// Saves an RGB PNG atomically.
fn write_png(path: &Path, img: &RgbImage) -> RunResult<()> {
    save_png(img, path).map_err(|source| RunError::WritePng {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes `value` as pretty JSON with a final newline, atomically.
fn write_json(path: &Path, value: &impl Serialize) -> RunResult<()> {
    let text = serde_json::to_string_pretty(value)? + "\n";
    write_atomic(path, text.as_bytes())?;
    Ok(())
}

/// The file stem of `path`, or `fallback` when it has none.
fn stem_or(path: &Path, fallback: &str) -> String {
    path.file_stem().map_or_else(
        || fallback.to_string(),
        |s| s.to_string_lossy().into_owned(),
    )
}

/// A seeded random subset of `samples` of `indices`, ascending (all of them when `samples`
/// is not smaller): a partial Fisher–Yates shuffle driven by ChaCha8 keyed by `seed`.
///
/// The seeded sample of `steerlab_data::split::sample_indices` (the draw of `steerlab
/// saliency` too, so one seed shows the same frames), without the clamped flag.
fn sample_indices(indices: &[usize], samples: usize, seed: u64) -> Vec<usize> {
    steerlab_data::split::sample_indices(indices, samples, seed).0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_indices_is_seeded_sorted_and_clamped() {
        let split: Vec<usize> = (100..200).collect();
        let a = sample_indices(&split, 10, 42);
        assert_eq!(a.len(), 10);
        assert!(a.windows(2).all(|w| w[0] < w[1]), "{a:?}");
        assert!(a.iter().all(|i| split.contains(i)));
        assert_eq!(sample_indices(&split, 10, 42), a);
        assert_ne!(sample_indices(&split, 10, 43), a);
        assert_eq!(sample_indices(&[5, 3, 9], 10, 0), vec![3, 5, 9]);
        assert_eq!(sample_indices(&split, 0, 0), Vec::<usize>::new());
        // What `steerlab_nn::saliency::sample_indices(&(0..20).collect(), 3, 0)` draws (the
        // sample `steerlab lanes --samples 3` showed before it moved here).
        let twenty: Vec<usize> = (0..20).collect();
        assert_eq!(sample_indices(&twenty, 3, 0), vec![7, 10, 15]);
    }

    /// A simulated left-hand drive: 60 frames at 10 FPS in 1 s split blocks.
    fn simulated(dir: &Path) -> PathBuf {
        let data = dir.join("au.steer");
        let cfg = steerlab_sim::SimConfig {
            domain: steerlab_sim::Domain::LeftHand,
            frames: 60,
            fps: 10.0,
            ..steerlab_sim::SimConfig::default()
        };
        let split = steerlab_data::SplitOptions {
            block_s: 1.0,
            ..steerlab_data::SplitOptions::default()
        };
        steerlab_sim::synth_to_steer(&cfg, &data, &PreprocessConfig::default(), &split, &|_| {})
            .unwrap();
        data
    }

    #[test]
    fn a_dataset_gives_its_files_events_and_condition_table() {
        let dir = tempfile::tempdir().unwrap();
        let data = simulated(dir.path());
        let opts = LanesOptions::new(dir.path().join("out"));
        let sampling = DatasetSampling {
            samples: 2,
            ..DatasetSampling::default()
        };
        let mut seen = Vec::new();
        let done = lanes_of_datasets(std::slice::from_ref(&data), &sampling, &opts, &mut |e| {
            seen.push(match e {
                LanesEvent::Detected(d) => {
                    assert!(d.to_string().contains("both lines detected in"), "{d}");
                    "detected"
                }
                LanesEvent::Started { stage, total } => {
                    assert_eq!((stage, total), (Stage::Overlays, 2));
                    "started"
                }
                LanesEvent::Overlay { .. } => "overlay",
                LanesEvent::Finished => "finished",
                LanesEvent::Dataset(_) => "dataset",
                LanesEvent::ConditionTable(_) => "table",
                LanesEvent::Image(_) => "image",
            })
        })
        .unwrap();
        let expect = [
            "detected", "started", "overlay", "overlay", "finished", "dataset", "table",
        ];
        assert_eq!(seen, expect);
        let d = &done.datasets[0];
        assert_eq!(d.samples.len(), 2);
        assert!(d.detection.accuracy.is_some() && !d.conditions.is_empty());
        let j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&d.json).unwrap()).unwrap();
        assert_eq!(j["samples"].as_array().unwrap().len(), 2);
        assert_eq!(j["split"], "test");
        let t = &d.detection.trust;
        assert_eq!(j["excluded"], t.frames - t.used);
        assert_eq!(j["enough_frames"], t.used >= opts.policy.min_frames);
        let out = &opts.out;
        for &i in &d.samples {
            assert!(out.join(format!("frame{i:06}.overlay.png")).exists());
            assert!(out.join(format!("frame{i:06}.edges.png")).exists());
        }
        let t = done.conditions.unwrap();
        assert_eq!(
            std::fs::read_to_string(&t.markdown_path).unwrap(),
            t.markdown
        );
        assert!(t.json_path.exists());
        // With several datasets every file name starts with the stem.
        let copy = dir.path().join("copy.steer");
        std::fs::copy(&data, &copy).unwrap();
        let both = lanes_of_datasets(&[data, copy], &sampling, &opts, &mut |_| {}).unwrap();
        assert_eq!(both.datasets[1].json, out.join("copy_lanes.json"));
        assert!(out.join("au_fig3_regions.png").exists());
    }

    /// A camera whose horizon is 60 % down the frame: the simulator's prepared frames
    /// (horizon at the top row), upscaled into the lower 40 % of 960×540 images under a plain
    /// sky. The paper's crop (the top third) leaves the horizon 26 rows down the prepared
    /// frame, where the detector does not expect it; `--crop-top 720` (60 % of 1,200 rows)
    /// restores the frames and their lines (measured: 7 of 10 frames within 4 px, against 0
    /// of 10 with the paper's crop).
    #[test]
    fn raw_images_need_the_crop_of_their_camera() {
        let dir = tempfile::tempdir().unwrap();
        let data = simulated(dir.path());
        let ds = SteerDataset::open(&data).unwrap();
        let frames: Vec<usize> = (0..ds.len()).step_by(6).collect();
        let mut paths = Vec::new();
        for &i in &frames {
            let m = ds.meta();
            let small = yuv_planar_to_image(ds.image(i), m.width, m.height);
            let road =
                image::imageops::resize(&small, 960, 216, image::imageops::FilterType::Triangle);
            let mut raw = RgbImage::from_pixel(960, 540, image::Rgb([150, 180, 215]));
            image::imageops::replace(&mut raw, &road, 0, 324);
            let p = dir.path().join(format!("raw{i:03}.png"));
            raw.save(&p).unwrap();
            paths.push(p);
        }
        let truth: Vec<_> = frames.iter().map(|&i| ds.lanes(i)).collect();
        let accuracy = |crop_top_px: u32| {
            let mut opts = LanesOptions::new(dir.path().join(format!("out{crop_top_px}")));
            opts.preprocess.crop_top_px = crop_top_px;
            let done = lanes_of_images(&paths, false, &opts, &mut |_| {}).unwrap();
            let lanes: Vec<EgoLanes> = done.images.iter().map(|d| d.lanes).collect();
            let roi = opts.detector.roi.clone();
            crate::lane_accuracy(&lanes, &truth, 66, &roi, 4.0).within_tolerance_rate
        };
        let (paper, matched) = (accuracy(400), accuracy(720));
        // Single images have no tracking, so not every frame's lines are found (7 of 10 here);
        // with the paper's crop none is.
        assert!(matched >= 0.6, "crop 720: {matched}");
        assert!(paper <= 0.1, "crop 400: {paper}");
        // A crop of the whole frame is refused, naming the option.
        let mut opts = LanesOptions::new(dir.path().join("bad"));
        opts.preprocess.crop_top_px = 1200;
        let e = lanes_of_images(&paths[..1], false, &opts, &mut |_| {}).unwrap_err();
        assert!(
            e.to_string().contains("`preprocess.crop_top_px` = 1200"),
            "{e}"
        );
    }

    #[test]
    fn errors_name_the_option_or_file() {
        let dir = tempfile::tempdir().unwrap();
        let data = simulated(dir.path());
        let mut opts = LanesOptions::new(dir.path().join("out"));
        opts.policy.min_confidence = 1.5;
        let s = DatasetSampling::default();
        let e = lanes_of_datasets(&[data], &s, &opts, &mut |_| {}).unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid lanes option `policy.min_confidence` = 1.5: must be in [0, 1]"
        );
        opts.policy = TrustPolicy::default();
        let missing = dir.path().join("missing.steer");
        let e = lanes_of_datasets(&[missing], &s, &opts, &mut |_| {}).unwrap_err();
        assert!(matches!(e, RunError::OpenDataset { .. }), "{e}");
        let big = dir.path().join("big.png");
        RgbImage::new(400, 132).save(&big).unwrap();
        let e = lanes_of_images(&[big], true, &opts, &mut |_| {}).unwrap_err();
        assert!(
            e.to_string()
                .ends_with("must be 200×66, this one is 400×132"),
            "{e}"
        );
    }
}
