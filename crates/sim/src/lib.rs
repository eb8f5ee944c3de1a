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
mod config;
mod domain;
pub mod drive_metrics;
mod driver;
mod error;
pub mod fleet;
mod font;
mod lane_map;
pub mod recovery;
mod render;
mod rng;
mod road;
mod scenery;
mod sim;
mod synth;
mod synth_options;

pub use crate::closed_loop::{
    ClosedLoop, DriveOptions, DriveStep, Intervention, InterventionReason, LineSide, Pilot,
    PreparedFrame,
};
pub use crate::conditions::{Conditions, InvalidCondition, PRESETS};
pub use crate::config::SimConfig;
pub use crate::domain::{Domain, Look};
pub use crate::error::SimError;
pub use crate::lane_map::{LaneCentre, lane_centre_line};
pub use crate::recovery::RecoveryViews;
pub use crate::sim::{SimFrameInfo, SynthSummary, drive_labels, render_frame_rgb, steering_deg};
pub use crate::synth::{
    synth_config_steer, synth_steer, synth_subset_to_steer, synth_to_folder, synth_to_steer,
};
pub use crate::synth_options::{SynthOptionError, SynthOptions};
// The sidecar files of the simulator's output live in the data crate with the other sidecars
// (`steerlab_data::sidecars`); re-exported where they were first.
pub use steerlab_data::sidecars::{
    CONDITIONS_CSV, RECOVERY_CSV_HEADER, conditions_sidecar, read_conditions_csv, recovery_sidecar,
};
