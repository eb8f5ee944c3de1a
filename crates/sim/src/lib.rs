//! A seeded two-sided highway simulator: the built-in data source of steerlab.
//!
//! A run drives a car along a generated divided highway, in right-hand traffic (U.S.-like: ego
//! in a right lane, median and its yellow edge line on the driver's left, signs and exits on the
//! right) or left-hand traffic (Australia-like: ego in a left lane, median on the right, all
//! lines white, signs and exits on the left). It logs the steering-wheel angle of a human-like
//! driver model (`steering_deg`, degrees, positive = turning left, ISO 8855), the speed and
//! the ego lane's ground-truth lines per frame, and renders the camera view.
//!
//! Output goes either to a generic-CSV dataset folder ([`synth_to_folder`]: `frames/*.jpg`,
//! `labels.csv`, `lanes.csv`) or directly to a packed `.steer` file ([`synth_to_steer`]).
//!
//! # Full frames are shaded on every second row
//! Full-size frames ([`synth_to_folder`]'s JPEGs and [`render_frame_rgb`]) are 1920×1200
//! (the configured size) with no resampling, but the sky and the ground textures are shaded
//! on every second row only (plus the rows at the horizon and the last row); the rows in
//! between are linear interpolations of their neighbours, except in bands around the lane
//! markings, which are shaded exactly on every row (markings are full resolution). So the
//! fine asphalt grain, clouds and grass have half the vertical resolution; trees, signs,
//! overpasses and vehicles are drawn on every row. This halves the shading cost; the frames
//! prepare to within about half a level (mean) of the `.steer` path's images, which shade
//! every row.
//!
//! # The `.steer` path renders only what the model sees
//! [`synth_to_steer`] never renders the full frame: it renders the native-frame region below
//! the crop (rows `crop..height`, 1920×800 by default) directly at `steer_supersample` × the
//! prepared size (default 2×: 400×132 for a 200×66 output), box-averages each
//! `steer_supersample`² block into one prepared pixel, and converts to YUV with
//! [`steerlab_data::color::rgb_interleaved_to_yuv_planar`]. This samples the same scene and
//! the same crop as preparing a full frame would, with a 2×2 (instead of ~10×12) box
//! average per output pixel; the marking edges are anti-aliased analytically, so the result is
//! close to the area-resized full frame.
//!
//! # Determinism
//! Road, scenery, traffic and driver noise each have their own ChaCha8 stream seeded from
//! (`seed`, domain, concern); physics runs at a fixed rate independent of `fps`. The same
//! configuration gives byte-identical output whatever the number of threads.
//!
//! ## Reference
//! M. Bojarski et al., "End to End Learning for Self-Driving Cars", arXiv:1604.07316, 2016
//! (camera and driving set-up); R. C. Coulter, "Implementation of the Pure Pursuit Path
//! Tracking Algorithm", CMU-RI-TR-92-01, 1992 (the controller); R. Rajamani, *Vehicle
//! Dynamics and Control*, Springer 2012 (the kinematic bicycle model).
#![deny(missing_docs)]

pub mod closed_loop;
pub mod conditions;
pub mod drive_metrics;
mod driver;
mod font;
pub mod recovery;
mod render;
mod rng;
mod road;
mod scenery;

use std::fmt;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use steerlab_data::atomic::{AtomicFile, AtomicWriteError, write_atomic};
use steerlab_data::lanes::LanesCsvWriter;
use steerlab_data::{
    DataError, DatasetMeta, FrameLanes, FrameRecord, PreprocessConfig, SplitOptions, SteerWriter,
};

pub use crate::closed_loop::{
    ClosedLoop, DriveOptions, DriveStep, Intervention, LineSide, Pilot, PreparedFrame,
};
pub use crate::conditions::{Conditions, InvalidCondition, PRESETS};
use crate::driver::{DriveParams, FrameState, Trajectory, VehicleSnap};
pub use crate::recovery::RecoveryViews;
use crate::render::{Camera, Scene, View};
use crate::rng::{Stream, stream_rng};
use crate::road::Road;
use crate::scenery::Scenery;

/// Which side of the road traffic drives on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Domain {
    /// Traffic keeps right (U.S.-like): median on the driver's left.
    #[default]
    RightHand,
    /// Traffic keeps left (Australia-like): median on the driver's right.
    LeftHand,
}

impl Domain {
    fn index(self) -> u64 {
        match self {
            Domain::RightHand => 0,
            Domain::LeftHand => 1,
        }
    }
}

impl FromStr for Domain {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "right-hand" | "right" | "rht" => Ok(Domain::RightHand),
            "left-hand" | "left" | "lht" => Ok(Domain::LeftHand),
            _ => Err(SimError::InvalidConfig {
                field: "domain",
                value: s.to_string(),
                reason: "expected right-hand or left-hand".into(),
            }),
        }
    }
}

impl fmt::Display for Domain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Domain::RightHand => "right-hand",
            Domain::LeftHand => "left-hand",
        })
    }
}

impl Domain {
    /// The look a domain has unless [`SimConfig::look`] says otherwise: right-hand traffic
    /// looks U.S., left-hand traffic Australian (what `--domain` has always meant).
    pub fn default_look(self) -> Look {
        match self {
            Domain::RightHand => Look::Us,
            Domain::LeftHand => Look::Au,
        }
    }

    /// Both sides, right-hand first.
    pub const ALL: [Domain; 2] = [Domain::RightHand, Domain::LeftHand];
}

/// How the world looks, independent of the driving side: line colours, vegetation, verge
/// colours, asphalt tone and sign style.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Look {
    /// U.S. interstate: a yellow median line, green grass and conifers, dark asphalt or pale
    /// concrete, distances in miles.
    Us,
    /// Australian freeway: all-white lines, dry grass and eucalypts, warmer asphalt,
    /// distances in km.
    Au,
}

impl Look {
    /// Every look, in the order of `--look`'s list.
    pub const ALL: [Look; 2] = [Look::Us, Look::Au];
}

impl FromStr for Look {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "us" => Ok(Look::Us),
            "au" => Ok(Look::Au),
            _ => Err(SimError::InvalidConfig {
                field: "look",
                value: s.to_string(),
                reason: "expected us or au".into(),
            }),
        }
    }
}

impl fmt::Display for Look {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Look::Us => "us",
            Look::Au => "au",
        })
    }
}

/// Errors of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A configuration value that cannot work.
    #[error("invalid simulator setting `{field}` = {value}: {reason}")]
    InvalidConfig {
        /// The field name.
        field: &'static str,
        /// The value given.
        value: String,
        /// What is allowed.
        reason: String,
    },
    /// An I/O error on a named file or folder.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// JPEG encoding failed.
    #[error("{}: JPEG encoding failed: {message}", path.display())]
    Jpeg {
        /// The frame being written.
        path: PathBuf,
        /// The encoder's message.
        message: String,
    },
    /// An error from the data crate (packing `.steer`, preprocessing options).
    #[error(transparent)]
    Data(#[from] DataError),
    /// A file could not be written atomically.
    #[error(transparent)]
    Write(#[from] AtomicWriteError),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> SimError + '_ {
    move |source| SimError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Configuration of one simulator run; every field has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Driving side: the geometry and traffic rules (ego lane, median side, oncoming
    /// carriageway, exits, sign side).
    pub domain: Domain,
    /// How the world looks; `None` (the default, omitted from `sim_config.json`) is the
    /// domain's own look ([`Domain::default_look`]), so a domain alone renders as it always
    /// has. [`SimConfig::look`] resolves it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub look: Option<Look>,
    /// Draw the road, the traffic, the driver and the scenery from streams that do not depend
    /// on the side: the same seed then gives the same world on both sides, mirrored (the
    /// routes of the side × look ablation). Off by default (and omitted from
    /// `sim_config.json`): each side has its own worlds, as it always had.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub shared_world: bool,
    /// Number of frames to produce (≥ 1).
    pub frames: usize,
    /// Frames per second (0 < fps ≤ 1000).
    pub fps: f64,
    /// Seed of every random choice.
    pub seed: u64,
    /// Native frame width, px (64–8192).
    pub width: u32,
    /// Native frame height, px (64–8192).
    pub height: u32,
    /// Horizontal field of view, degrees (20–120).
    pub hfov_deg: f64,
    /// Camera (driver-eye) height above the road, m (0.5–3).
    pub camera_height_m: f64,
    /// Horizon row as a fraction of the height (0.05–0.9; default 0.3167 = row 380 of 1200).
    pub horizon_frac: f64,
    /// Lanes per direction (2 or 3); `None` draws it from the seed.
    pub lanes_per_direction: Option<u8>,
    /// Physics rate, Hz (20–1000).
    pub physics_hz: f64,
    /// Ground-truth lane lines reach this far ahead, m (10–150).
    pub lanes_max_dist_m: f64,
    /// JPEG quality of folder output (1–100).
    pub jpeg_quality: u8,
    /// `.steer` output: render at this multiple of the prepared size, then box-average (1–8).
    pub steer_supersample: u32,
    /// Harder road and light conditions (grain, cracks, worn paint, shadows, glare, wet, dusk);
    /// all off by default, which renders exactly the clean simulator. Omitted from
    /// `sim_config.json` when all off.
    #[serde(skip_serializing_if = "Conditions::is_clean")]
    pub conditions: Conditions,
    /// Recovery views ([`recovery`]): extra frames seen from shifted and rotated poses,
    /// labelled with the steering back to the lane centre; off by default (and then omitted
    /// from `sim_config.json`). Written to `.steer` output only.
    #[serde(skip_serializing_if = "RecoveryViews::is_off")]
    pub recovery: RecoveryViews,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            domain: Domain::RightHand,
            look: None,
            shared_world: false,
            frames: 2000,
            fps: 10.0,
            seed: 1,
            width: 1920,
            height: 1200,
            hfov_deg: 62.0,
            camera_height_m: 1.2,
            horizon_frac: 380.0 / 1200.0,
            lanes_per_direction: None,
            physics_hz: 100.0,
            lanes_max_dist_m: 75.0,
            jpeg_quality: 90,
            steer_supersample: 2,
            conditions: Conditions::default(),
            recovery: RecoveryViews::default(),
        }
    }
}

/// The [`SimError::InvalidConfig`] field name of a condition key (`conditions.grain`, …).
fn condition_field(key: &str) -> &'static str {
    const FIELDS: [&str; 8] = [
        "conditions.grain",
        "conditions.cracks",
        "conditions.patches",
        "conditions.faded",
        "conditions.shadows",
        "conditions.glare",
        "conditions.wet",
        "conditions.dusk",
    ];
    Conditions::KEYS
        .iter()
        .position(|k| *k == key)
        .map_or("conditions", |i| FIELDS[i])
}

/// The stream index of [`SimConfig::shared_world`] (the sides' own are 0 and 1).
const SHARED_WORLD: u64 = 2;

/// Longest simulated drive, s (one day).
const MAX_DURATION_S: f64 = 86_400.0;

impl SimConfig {
    /// The look rendered: [`SimConfig::look`] if given, else the domain's own.
    pub fn look(&self) -> Look {
        self.look.unwrap_or(self.domain.default_look())
    }

    /// Sets the look, kept as `None` when it is the domain's own (so `--side left-hand
    /// --look au` writes the same `sim_config.json` as `--domain left-hand`).
    pub fn with_look(mut self, look: Look) -> Self {
        self.look = (look != self.domain.default_look()).then_some(look);
        self
    }

    /// The world in words: the side, and the look when it is not the side's own
    /// (`left-hand`, `left-hand, us look`).
    pub fn world_label(&self) -> String {
        match self.look {
            Some(l) => format!("{}, {l} look", self.domain),
            None => self.domain.to_string(),
        }
    }

    /// The random stream `stream` of this run: per seed and side, or per seed alone with
    /// [`SimConfig::shared_world`].
    fn rng(&self, stream: Stream) -> rand_chacha::ChaCha8Rng {
        let world = if self.shared_world {
            SHARED_WORLD
        } else {
            self.domain.index()
        };
        stream_rng(self.seed, world, stream)
    }

    /// Checks every field; the error names the field and the value.
    pub fn validate(&self) -> Result<(), SimError> {
        fn bad(field: &'static str, value: impl fmt::Display, reason: &str) -> SimError {
            SimError::InvalidConfig {
                field,
                value: value.to_string(),
                reason: reason.into(),
            }
        }
        let in_range = |v: f64, lo: f64, hi: f64| v.is_finite() && v >= lo && v <= hi;
        if self.frames == 0 {
            return Err(bad("frames", self.frames, "must be at least 1"));
        }
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= 1000.0) {
            return Err(bad("fps", self.fps, "must be a number in (0, 1000]"));
        }
        let dur = self.frames as f64 / self.fps;
        if dur > MAX_DURATION_S {
            return Err(bad(
                "frames",
                self.frames,
                &format!(
                    "{dur:.0} s of driving at {} fps; at most {MAX_DURATION_S} s",
                    self.fps
                ),
            ));
        }
        for (field, v) in [("width", self.width), ("height", self.height)] {
            if !(64..=8192).contains(&v) {
                return Err(bad(field, v, "must be 64–8192 pixels"));
            }
        }
        if !in_range(self.hfov_deg, 20.0, 120.0) {
            return Err(bad("hfov_deg", self.hfov_deg, "must be 20–120 degrees"));
        }
        if !in_range(self.camera_height_m, 0.5, 3.0) {
            return Err(bad(
                "camera_height_m",
                self.camera_height_m,
                "must be 0.5–3 m",
            ));
        }
        if !in_range(self.horizon_frac, 0.05, 0.9) {
            return Err(bad("horizon_frac", self.horizon_frac, "must be 0.05–0.9"));
        }
        if let Some(n) = self.lanes_per_direction.filter(|n| !(2..=3).contains(n)) {
            return Err(bad("lanes_per_direction", n, "must be 2 or 3"));
        }
        if !in_range(self.physics_hz, 20.0, 1000.0) {
            return Err(bad("physics_hz", self.physics_hz, "must be 20–1000 Hz"));
        }
        if !in_range(self.lanes_max_dist_m, 10.0, 150.0) {
            return Err(bad(
                "lanes_max_dist_m",
                self.lanes_max_dist_m,
                "must be 10–150 m",
            ));
        }
        if !(1..=100).contains(&self.jpeg_quality) {
            return Err(bad("jpeg_quality", self.jpeg_quality, "must be 1–100"));
        }
        if let Err(e) = self.conditions.validate() {
            return Err(bad(condition_field(e.key), e.value, e.reason));
        }
        if let Err((field, value, reason)) = self.recovery.check() {
            return Err(bad(field, value, reason));
        }
        if !(1..=8).contains(&self.steer_supersample) {
            return Err(bad(
                "steer_supersample",
                self.steer_supersample,
                "must be 1–8",
            ));
        }
        Ok(())
    }

    fn camera(&self) -> Camera {
        let w = self.width as f64;
        let h = self.height as f64;
        Camera {
            width: w,
            height: h,
            f: 0.5 * w / (0.5 * self.hfov_deg.to_radians()).tan(),
            cx: 0.5 * w,
            yh: (self.horizon_frac * h).round(),
            h: self.camera_height_m,
        }
    }
}

/// What a run produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynthSummary {
    /// Frames written.
    pub frames: usize,
    /// Length of the drive, s (`frames / fps`).
    pub duration_s: f64,
    /// Smallest steering-wheel angle, degrees (positive = left).
    pub steering_min_deg: f32,
    /// Largest steering-wheel angle, degrees.
    pub steering_max_deg: f32,
    /// Mean steering-wheel angle, degrees.
    pub steering_mean_deg: f32,
    /// Lanes per direction of this run's highway.
    pub lanes_per_direction: u8,
    /// Recovery views written besides the recorded frames (`.steer` output).
    #[serde(default)]
    pub recovery_views: usize,
}

/// Labels and ground truth of one rendered frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SimFrameInfo {
    /// Steering-wheel angle, degrees, positive = turning left.
    pub steering_deg: f32,
    /// Time of the frame, s (`index / fps`).
    pub timestamp_s: f64,
    /// Speed, m/s.
    pub speed_mps: f32,
    /// Ego lane lines and road ROI, native-frame pixels.
    pub lanes: FrameLanes,
    /// Lateral offset of the car (rear axle) from its lane centre, m, positive = left.
    pub lane_offset_m: f32,
    /// Road curvature at the camera, 1/m, positive = curving left.
    pub road_curvature: f64,
}

/// A fully simulated run, ready to render any frame.
struct Sim {
    cfg: SimConfig,
    road: Road,
    scenery: Scenery,
    traj: Trajectory,
    cam: Camera,
}

impl Sim {
    fn new(cfg: &SimConfig) -> Result<Sim, SimError> {
        cfg.validate()?;
        let duration = cfg.frames as f64 / cfg.fps;
        let length = 200.0 + duration * 35.0 + 1200.0;
        let (road, scenery) = road_and_scenery(cfg, length);
        let traj = driver::simulate(
            &road,
            &DriveParams {
                frames: cfg.frames,
                fps: cfg.fps,
                physics_hz: cfg.physics_hz,
            },
            &mut cfg.rng(Stream::Driver),
            &mut cfg.rng(Stream::Traffic),
        );
        tracing::debug!(
            domain = %cfg.domain,
            lanes = road.layout.lanes,
            ego_lane = road.layout.ego_lane,
            frames = cfg.frames,
            "simulated trajectory"
        );
        Ok(Sim {
            cfg: cfg.clone(),
            cam: cfg.camera(),
            road,
            scenery,
            traj,
        })
    }

    fn scene(&self) -> Scene<'_> {
        scene_of(&self.cfg, self.cam, &self.road, &self.scenery)
    }

    fn info(&self, index: usize) -> SimFrameInfo {
        let st = &self.traj.frames[index];
        SimFrameInfo {
            steering_deg: st.steering_deg as f32,
            timestamp_s: st.t,
            speed_mps: st.speed_mps as f32,
            lanes: render::frame_lanes(&self.scene(), st, self.cfg.lanes_max_dist_m),
            lane_offset_m: st.lane_offset_m as f32,
            road_curvature: self.road.curvature(st.s_cam),
        }
    }

    fn render(&self, index: usize, view: &View) -> Vec<u8> {
        let st = &self.traj.frames[index];
        render::render(
            &self.scene(),
            st,
            &self.traj.vehicles[st.vehicles.clone()],
            view,
        )
    }

    fn summary(&self) -> SynthSummary {
        let s: Vec<f64> = self.traj.frames.iter().map(|f| f.steering_deg).collect();
        let n = s.len().max(1) as f64;
        SynthSummary {
            frames: s.len(),
            duration_s: self.cfg.frames as f64 / self.cfg.fps,
            steering_min_deg: s.iter().copied().fold(f64::INFINITY, f64::min) as f32,
            steering_max_deg: s.iter().copied().fold(f64::NEG_INFINITY, f64::max) as f32,
            steering_mean_deg: (s.iter().sum::<f64>() / n) as f32,
            lanes_per_direction: self.road.layout.lanes,
            recovery_views: 0,
        }
    }
}

/// The road (at least `length_m` long) and scenery of the run `cfg`: the same for every
/// length up to the shorter one's end.
fn road_and_scenery(cfg: &SimConfig, length_m: f64) -> (Road, Scenery) {
    let road = Road::generate(
        &mut cfg.rng(Stream::Road),
        cfg.domain,
        length_m,
        cfg.lanes_per_direction,
        cfg.shared_world && cfg.domain == Domain::LeftHand,
    );
    let scenery = Scenery::generate(&mut cfg.rng(Stream::Scenery), cfg.look(), &road);
    (road, scenery)
}

/// The scene of a run's road and scenery, as `cfg`'s camera sees it.
fn scene_of<'a>(cfg: &SimConfig, cam: Camera, road: &'a Road, scenery: &'a Scenery) -> Scene<'a> {
    Scene {
        road,
        scenery,
        cam,
        median_line: scenery.palette.median_line,
        cond: (&cfg.conditions).into(),
    }
}

/// How the `.steer` path renders a frame: the native rows below the crop at
/// `steer_supersample` × the prepared size, box-averaged to the prepared size.
#[derive(Debug, Clone, Copy)]
struct PreparedView {
    view: View,
    ss: usize,
    w: usize,
    h: usize,
}

impl PreparedView {
    fn new(cfg: &SimConfig, cam: &Camera, preprocess: &PreprocessConfig) -> Self {
        let ss = cfg.steer_supersample as usize;
        let (w, h) = (preprocess.width as usize, preprocess.height as usize);
        let crop = preprocess.crop_for_height(cfg.height) as f64;
        Self {
            view: View::below(cam, crop, w * ss, h * ss),
            ss,
            w,
            h,
        }
    }

    /// The prepared frame as interleaved RGB and as planar YUV.
    fn render(
        &self,
        scene: &Scene,
        st: &FrameState,
        vehicles: &[VehicleSnap],
    ) -> (Vec<u8>, Vec<u8>) {
        let rgb = render::render(scene, st, vehicles, &self.view);
        let small = box_downsample(&rgb, self.w * self.ss, self.h * self.ss, self.ss);
        let mut yuv = vec![0u8; small.len()];
        steerlab_data::color::rgb_interleaved_to_yuv_planar(&small, &mut yuv);
        (small, yuv)
    }
}

/// Renders frame `index` of the run `cfg` at the native size, with its labels (for tests and
/// figures). The whole trajectory up to the end of the run is simulated first.
pub fn render_frame_rgb(
    cfg: &SimConfig,
    index: usize,
) -> Result<(image::RgbImage, SimFrameInfo), SimError> {
    cfg.validate()?;
    let mut c = cfg.clone();
    if index >= c.frames {
        return Err(SimError::InvalidConfig {
            field: "frames",
            value: c.frames.to_string(),
            reason: format!("frame index {index} is past the end of the run"),
        });
    }
    c.frames = index + 1;
    let sim = Sim::new(&c)?;
    let buf = sim.render(index, &View::full(&sim.cam));
    let img = image::RgbImage::from_raw(c.width, c.height, buf).expect("buffer matches the size");
    Ok((img, sim.info(index)))
}

/// The steering angle of every frame of the run `cfg`, degrees, positive = turning left:
/// the driver is simulated, nothing is rendered (a 7,800-frame run takes milliseconds).
/// The same values [`synth_to_folder`] and [`synth_to_steer`] label their frames with.
pub fn steering_deg(cfg: &SimConfig) -> Result<Vec<f32>, SimError> {
    let sim = Sim::new(cfg)?;
    Ok(sim
        .traj
        .frames
        .iter()
        .map(|f| f.steering_deg as f32)
        .collect())
}

/// Frames rendered per parallel chunk (keeps memory bounded and output ordered).
const CHUNK: usize = 32;

/// Writes a generic-CSV dataset folder: `frames/000000.jpg` …, `labels.csv`
/// (`frame,timestamp_s,steering_deg,speed_mps`), `lanes.csv` (native-frame pixels) and
/// `conditions.csv` (each frame's conditions, see [`CONDITIONS_CSV`]), plus `sim_config.json`
/// (the resolved configuration). `progress(frames_done)` is called after
/// each chunk.
///
/// Every file is written with [`steerlab_data::atomic`] (a temporary file beside it, synced,
/// renamed into place); `labels.csv` and `lanes.csv` are committed at the end (old ones are
/// removed first), so an interrupted run never leaves a `labels.csv` that lists missing frames.
pub fn synth_to_folder(
    cfg: &SimConfig,
    out_dir: &Path,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<SynthSummary, SimError> {
    if !cfg.recovery.is_off() {
        return Err(SimError::InvalidConfig {
            field: "recovery.share",
            value: cfg.recovery.share.to_string(),
            reason: "recovery views are written to .steer output only (give a .steer path)".into(),
        });
    }
    let sim = Sim::new(cfg)?;
    let frames_dir = out_dir.join("frames");
    fs::create_dir_all(&frames_dir).map_err(io_err(&frames_dir))?;
    let labels_path = out_dir.join("labels.csv");
    let lanes_path = out_dir.join("lanes.csv");
    for p in [&labels_path, &lanes_path] {
        match fs::remove_file(p) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(io_err(p)(e)),
        }
    }
    let mut labels = AtomicFile::create(&labels_path)?;
    writeln!(labels, "frame,timestamp_s,steering_deg,speed_mps").map_err(io_err(&labels_path))?;
    let mut lanes =
        LanesCsvWriter::new(AtomicFile::create(&lanes_path)?).map_err(io_err(&lanes_path))?;
    let cond_path = out_dir.join(CONDITIONS_CSV);
    let mut conds = ConditionsCsv::create(&cond_path)?;
    let view = View::full(&sim.cam);
    let digits = 6.max(cfg.frames.saturating_sub(1).to_string().len());
    let mut done = 0;
    while done < cfg.frames {
        let end = (done + CHUNK).min(cfg.frames);
        let infos: Vec<(String, SimFrameInfo)> = (done..end)
            .into_par_iter()
            .map(|i| {
                let name = format!("frames/{i:0digits$}.jpg");
                let path = out_dir.join(&name);
                let rgb = sim.render(i, &view);
                let mut jpg = Vec::with_capacity(rgb.len() / 8);
                let mut enc = jpeg_encoder::Encoder::new(&mut jpg, cfg.jpeg_quality);
                // 4:2:0 chroma subsampling, as dash-camera JPEGs and video frames have.
                enc.set_sampling_factor(jpeg_encoder::SamplingFactor::F_2_2);
                enc.encode(
                    &rgb,
                    cfg.width as u16,
                    cfg.height as u16,
                    jpeg_encoder::ColorType::Rgb,
                )
                .map_err(|e| SimError::Jpeg {
                    path: path.clone(),
                    message: e.to_string(),
                })?;
                // Written atomically: a killed run leaves whole frames or none (labels.csv,
                // which lists them, is committed last).
                write_atomic(&path, &jpg)?;
                Ok((name, sim.info(i)))
            })
            .collect::<Result<_, SimError>>()?;
        for (name, info) in &infos {
            writeln!(
                labels,
                "{name},{:.6},{:.4},{:.3}",
                info.timestamp_s, info.steering_deg, info.speed_mps
            )
            .map_err(io_err(&labels_path))?;
            lanes
                .write(name, &info.lanes)
                .map_err(io_err(&lanes_path))?;
            conds.row(name, &cfg.conditions)?;
        }
        done = end;
        progress(done);
    }
    let json = serde_json::to_vec_pretty(cfg).expect("config serialises");
    write_atomic(&out_dir.join("sim_config.json"), &json)?;
    conds.commit()?;
    lanes.finish().map_err(io_err(&lanes_path))?.commit()?;
    labels.commit()?;
    let summary = sim.summary();
    tracing::info!(frames = summary.frames, out = %out_dir.display(), "wrote simulator folder");
    Ok(summary)
}

/// [`synth_to_steer`] with the defaults: `frames` frames of `domain` from `seed` (every other
/// [`SimConfig`] field at its default), the default preprocessing (crop 400 of 1200 rows,
/// 200×66, YUV) and time-block splits, no progress callback. The quickest way to a simulated
/// dataset in a test, a benchmark or an example.
pub fn synth_steer(
    domain: Domain,
    seed: u64,
    frames: usize,
    out: &Path,
) -> Result<SynthSummary, SimError> {
    synth_config_steer(
        &SimConfig {
            domain,
            seed,
            frames,
            ..SimConfig::default()
        },
        out,
    )
}

/// [`synth_to_steer`] of `cfg` (e.g. with road conditions) with the default preprocessing and
/// time-block splits, no progress callback: [`synth_steer`] for any configuration.
pub fn synth_config_steer(cfg: &SimConfig, out: &Path) -> Result<SynthSummary, SimError> {
    synth_to_steer(
        cfg,
        out,
        &PreprocessConfig::default(),
        &SplitOptions::default(),
        &|_| {},
    )
}

/// The per-frame conditions of a folder dataset: `conditions.csv` beside `labels.csv`, with the
/// header `frame,conditions,grain,cracks,patches,faded,shadows,glare,wet,dusk` — the frame's
/// name (as in `labels.csv`) or, in a `.steer` file's sidecar ([`conditions_sidecar`]), its
/// index; the label ([`Conditions::label`], `clean` when all are off) and the eight intensities.
pub const CONDITIONS_CSV: &str = "conditions.csv";

/// Where [`synth_to_steer`] records each frame's conditions for `steer`: `NAME.steer` →
/// `NAME.conditions.csv` beside it (same columns as [`CONDITIONS_CSV`], `frame` = index).
pub fn conditions_sidecar(steer: &Path) -> PathBuf {
    steer.with_extension("conditions.csv")
}

/// Reads a conditions CSV ([`CONDITIONS_CSV`]): per row the frame key and its conditions.
pub fn read_conditions_csv(path: &Path) -> Result<Vec<(String, Conditions)>, SimError> {
    let text = fs::read_to_string(path).map_err(io_err(path))?;
    let bad = |line: usize, reason: String| SimError::InvalidConfig {
        field: "conditions.csv",
        value: format!("{}:{line}", path.display()),
        reason,
    };
    let mut lines = text.lines().enumerate();
    let header: Vec<&str> = match lines.next() {
        Some((_, h)) => h.trim_end_matches('\r').split(',').collect(),
        None => return Err(bad(1, "empty file".into())),
    };
    let expect: Vec<&str> = ["frame", "conditions"]
        .into_iter()
        .chain(Conditions::KEYS)
        .collect();
    if header != expect {
        return Err(bad(1, format!("header must be {}", expect.join(","))));
    }
    let mut out = Vec::new();
    for (k, line) in lines {
        let line = line.trim_end_matches('\r');
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != expect.len() {
            return Err(bad(
                k + 1,
                format!("{} fields, expected {}", f.len(), expect.len()),
            ));
        }
        let mut c = Conditions::default();
        for (key, v) in Conditions::KEYS.iter().zip(&f[2..]) {
            let x: f64 = v
                .parse()
                .map_err(|_| bad(k + 1, format!("{key} = {v:?} is not a number")))?;
            *c.get_mut(key).expect("a key") = x;
        }
        c.validate().map_err(|e| bad(k + 1, e.to_string()))?;
        out.push((f[0].to_string(), c));
    }
    Ok(out)
}

/// Writer of a conditions CSV.
struct ConditionsCsv {
    file: AtomicFile,
    path: PathBuf,
}

impl ConditionsCsv {
    fn create(path: &Path) -> Result<Self, SimError> {
        let mut file = AtomicFile::create(path)?;
        writeln!(file, "frame,conditions,{}", Conditions::KEYS.join(",")).map_err(io_err(path))?;
        Ok(Self {
            file,
            path: path.to_path_buf(),
        })
    }

    fn row(&mut self, frame: &str, c: &Conditions) -> Result<(), SimError> {
        let vals: Vec<String> = c.values().iter().map(|v| v.to_string()).collect();
        writeln!(self.file, "{frame},{},{}", c.label(), vals.join(",")).map_err(io_err(&self.path))
    }

    fn commit(self) -> Result<(), SimError> {
        Ok(self.file.commit()?)
    }
}

/// Writes a packed `.steer` file directly (no JPEGs): each frame is rendered only below the
/// crop at `steer_supersample` × the prepared size, box-averaged, converted to YUV and stored
/// with its labels and lanes mapped to the prepared grid ([`PreprocessConfig::map_point`]).
/// `split` assigns train / val / test by time blocks. `progress(frames_done)` is called after
/// each chunk. Each frame's conditions go to the sidecar [`conditions_sidecar`] (and, when any
/// is on, the run's label to the header's `source`).
pub fn synth_to_steer(
    cfg: &SimConfig,
    out: &Path,
    preprocess: &PreprocessConfig,
    split: &SplitOptions,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<SynthSummary, SimError> {
    preprocess.validate()?;
    split.validate()?;
    let sim = Sim::new(cfg)?;
    let mut desc = format!(
        "steerlab-sim {} seed {} frames {} fps {} {}x{}",
        cfg.domain, cfg.seed, cfg.frames, cfg.fps, cfg.width, cfg.height
    );
    // The look and a shared world only when asked for (a domain's description is as it was).
    if let Some(look) = cfg.look {
        desc.push_str(&format!(" look {look}"));
    }
    if cfg.shared_world {
        desc.push_str(" shared-world");
    }
    if !cfg.conditions.is_clean() {
        desc.push_str(&format!(" conditions {}", cfg.conditions.label()));
    }
    let mut meta = DatasetMeta::yuv(preprocess.clone(), desc);
    meta.source_frame_size = Some([cfg.width, cfg.height]);
    meta.has_lanes = true;
    meta.split = split.clone();
    let mut writer = SteerWriter::create(out, meta)?;
    let view = PreparedView::new(cfg, &sim.cam, preprocess);
    let views = recovery_draws(cfg);
    let mut recovery_rows = Vec::new();
    let mut written = 0usize;
    let mut done = 0;
    while done < cfg.frames {
        let end = (done + CHUNK * 2).min(cfg.frames);
        let items: Vec<Vec<(Vec<u8>, FrameRecord)>> = (done..end)
            .into_par_iter()
            .map(|i| {
                let st = &sim.traj.frames[i];
                let shifted = views[i]
                    .map(|(dd, dpsi)| recovery::view(&sim.road, st, dd, dpsi, &cfg.recovery));
                std::iter::once(st)
                    .chain(shifted.as_ref())
                    .map(|st| {
                        let vehicles = &sim.traj.vehicles[st.vehicles.clone()];
                        let (_, yuv) = view.render(&sim.scene(), st, vehicles);
                        let lanes = render::frame_lanes(&sim.scene(), st, cfg.lanes_max_dist_m)
                            .map(|[x, y]| {
                                let (px, py) = preprocess.map_point(cfg.width, cfg.height, x, y);
                                [px, py]
                            });
                        let rec = FrameRecord {
                            steering_deg: st.steering_deg as f32,
                            timestamp_s: st.t,
                            sequence_id: 0,
                            speed_mps: Some(st.speed_mps as f32),
                            lanes: Some(lanes),
                        };
                        (yuv, rec)
                    })
                    .collect()
            })
            .collect();
        for (k, frame) in items.iter().enumerate() {
            for (j, (img, rec)) in frame.iter().enumerate() {
                writer.push(img, rec)?;
                if j > 0 {
                    let (dd, dpsi) = views[done + k].expect("a drawn view");
                    recovery_rows.push((written, written - 1, dd, dpsi, rec.steering_deg));
                }
                written += 1;
            }
        }
        done = end;
        progress(done);
    }
    writer.finish()?;
    let mut conds = ConditionsCsv::create(&conditions_sidecar(out))?;
    for i in 0..written {
        conds.row(&i.to_string(), &cfg.conditions)?;
    }
    conds.commit()?;
    let side = recovery_sidecar(out);
    if cfg.recovery.is_off() {
        match fs::remove_file(&side) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(io_err(&side)(e)),
        }
    } else {
        let mut csv = String::from(RECOVERY_CSV_HEADER);
        csv.push('\n');
        for (frame, origin, dd, dpsi, label) in &recovery_rows {
            csv += &format!(
                "{frame},{origin},{dd:.4},{:.4},{label:.4}\n",
                dpsi.to_degrees()
            );
        }
        write_atomic(&side, csv.as_bytes())?;
    }
    let mut summary = sim.summary();
    summary.recovery_views = recovery_rows.len();
    tracing::info!(frames = summary.frames, recovery_views = summary.recovery_views, out = %out.display(), "wrote simulator .steer");
    Ok(summary)
}

/// Header of a `.steer` file's recovery sidecar ([`recovery_sidecar`]): the view's frame
/// index in the file, the index of the recorded frame it was rendered from, its shift (m,
/// left positive), rotation (degrees, left positive) and label.
pub const RECOVERY_CSV_HEADER: &str = "frame,origin,offset_m,yaw_deg,steering_deg";

/// Where [`synth_to_steer`] lists the recovery views of `steer` (when the run has any):
/// `NAME.steer` → `NAME.recovery.csv` ([`RECOVERY_CSV_HEADER`]).
pub fn recovery_sidecar(steer: &Path) -> PathBuf {
    steer.with_extension("recovery.csv")
}

/// Per recorded frame of `cfg`, its recovery view's (shift m, rotation rad), or `None`: drawn
/// in frame order from the run's recovery stream (no other stream is touched).
fn recovery_draws(cfg: &SimConfig) -> Vec<Option<(f64, f64)>> {
    use rand::RngExt;
    let r = &cfg.recovery;
    if r.is_off() {
        return vec![None; cfg.frames];
    }
    let mut rng = cfg.rng(Stream::Recovery);
    (0..cfg.frames)
        .map(|_| {
            let take = rng.random::<f64>() < r.share;
            let dd = (2.0 * rng.random::<f64>() - 1.0) * r.max_offset_m;
            let dpsi = ((2.0 * rng.random::<f64>() - 1.0) * r.max_yaw_deg).to_radians();
            take.then_some((dd, dpsi))
        })
        .collect()
}

/// Averages each `k × k` block of an interleaved RGB image `w × h` (multiples of `k`).
fn box_downsample(rgb: &[u8], w: usize, h: usize, k: usize) -> Vec<u8> {
    if k == 1 {
        return rgb.to_vec();
    }
    let (ow, oh) = (w / k, h / k);
    let mut out = vec![0u8; ow * oh * 3];
    let n = (k * k) as u32;
    for oy in 0..oh {
        for ox in 0..ow {
            let mut acc = [0u32; 3];
            for dy in 0..k {
                let row = (oy * k + dy) * w * 3;
                for dx in 0..k {
                    let p = row + (ox * k + dx) * 3;
                    acc[0] += rgb[p] as u32;
                    acc[1] += rgb[p + 1] as u32;
                    acc[2] += rgb[p + 2] as u32;
                }
            }
            let o = (oy * ow + ox) * 3;
            for c in 0..3 {
                out[o + c] = ((acc[c] + n / 2) / n) as u8;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steering_without_rendering_matches_the_labelled_frames() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("d.steer");
        synth_steer(Domain::LeftHand, 5, 40, &out).unwrap();
        let ds = steerlab_data::SteerDataset::open(&out).unwrap();
        let cfg = SimConfig {
            domain: Domain::LeftHand,
            seed: 5,
            frames: 40,
            ..SimConfig::default()
        };
        assert_eq!(steering_deg(&cfg).unwrap(), ds.steering_deg());
    }

    #[test]
    fn bad_configs_are_errors_naming_the_field() {
        let base = SimConfig::default();
        let cases: Vec<(SimConfig, &str)> = vec![
            (
                SimConfig {
                    frames: 0,
                    ..base.clone()
                },
                "frames",
            ),
            (
                SimConfig {
                    fps: 0.0,
                    ..base.clone()
                },
                "fps",
            ),
            (
                SimConfig {
                    fps: f64::NAN,
                    ..base.clone()
                },
                "fps",
            ),
            (
                SimConfig {
                    fps: -3.0,
                    ..base.clone()
                },
                "fps",
            ),
            (
                SimConfig {
                    width: 10,
                    ..base.clone()
                },
                "width",
            ),
            (
                SimConfig {
                    height: 0,
                    ..base.clone()
                },
                "height",
            ),
            (
                SimConfig {
                    lanes_per_direction: Some(5),
                    ..base.clone()
                },
                "lanes_per_direction",
            ),
            (
                SimConfig {
                    frames: usize::MAX,
                    ..base.clone()
                },
                "frames",
            ),
        ];
        for (c, field) in cases {
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
            assert!(render_frame_rgb(&c, 0).is_err());
        }
        assert!(base.validate().is_ok());
    }

    #[test]
    fn domain_parses_and_displays() {
        for d in [Domain::RightHand, Domain::LeftHand] {
            assert_eq!(d.to_string().parse::<Domain>().unwrap(), d);
        }
        assert!("middle".parse::<Domain>().is_err());
    }

    fn pearson(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len() as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
        let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
        let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
        let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
        cov / (va * vb).sqrt()
    }

    #[test]
    fn steering_follows_road_curvature_with_iso_sign() {
        for domain in [Domain::RightHand, Domain::LeftHand] {
            let sim = Sim::new(&SimConfig {
                domain,
                seed: 4,
                ..SimConfig::default()
            })
            .unwrap();
            let steer: Vec<f64> = sim.traj.frames.iter().map(|f| f.steering_deg).collect();
            let curv: Vec<f64> = sim
                .traj
                .frames
                .iter()
                .map(|f| sim.road.curvature(f.s_cam))
                .collect();
            let r = pearson(&steer, &curv);
            assert!(r > 0.5, "{domain}: corr(steering, curvature) = {r}");
        }
    }

    #[test]
    fn driver_stays_in_lane_over_2000_frames() {
        for seed in [1, 2] {
            let sim = Sim::new(&SimConfig {
                seed,
                ..SimConfig::default()
            })
            .unwrap();
            let off: Vec<f64> = sim.traj.frames.iter().map(|f| f.lane_offset_m).collect();
            let max = off.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
            let rms = (off.iter().map(|x| x * x).sum::<f64>() / off.len() as f64).sqrt();
            assert!(max < 0.8 && rms < 0.35, "seed {seed}: max {max} rms {rms}");
            let speeds = sim.traj.frames.iter().map(|f| f.speed_mps);
            assert!(speeds.clone().all(|v| (24.0..=34.0).contains(&v)));
        }
    }

    #[test]
    fn horizon_is_above_the_paper_crop() {
        let cam = SimConfig::default().camera();
        assert!(cam.yh <= 400.0 && cam.yh >= 300.0, "{}", cam.yh);
    }

    #[test]
    fn box_downsample_averages() {
        let rgb = [0u8, 0, 0, 10, 10, 10, 20, 20, 20, 30, 30, 30];
        assert_eq!(box_downsample(&rgb, 2, 2, 2), vec![15, 15, 15]);
    }
}
