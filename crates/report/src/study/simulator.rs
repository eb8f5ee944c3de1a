//! What the report takes from the simulator. The report reads result files and does not link
//! the simulator: its callers, which do (the experiment's report job and `steerlab report`),
//! hand [`crate::write_report_with`] a [`Simulator`].

use image::RgbImage;
use steerlab_study::{DataConfig, ExperimentConfig};

/// An error of the simulator, as the caller's [`Simulator`] passes it on.
pub type SimError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// A route's lane centre in the world frame as the study's drives follow it, for the
/// bird's-eye map: point `k` is `k · step_m` metres along the road from where the drive
/// starts (a drive's `distance_m` 0).
#[derive(Debug, Clone, PartialEq)]
pub struct RouteMap {
    /// Spacing of the points along the road, m.
    pub step_m: f64,
    /// The lane centre's points (x, y), m.
    pub centre: Vec<[f64; 2]>,
    /// The unit normal at each point, pointing left of the direction of travel (a positive
    /// lateral offset).
    pub left: Vec<[f64; 2]>,
    /// The lane's width, m.
    pub lane_width_m: f64,
}

/// The simulator as the report uses it: the closed loop's intervention threshold (the dashed
/// lines of the lateral-offset figures), and, for a simulated target recording, one of its
/// frames re-rendered (Fig. 2) and its steering before selection (the steering histograms).
pub trait Simulator {
    /// The lateral offset (m) beyond which the closed loop intervenes.
    fn intervention_threshold_m(&self) -> f64;

    /// Frame `frame` of the left-hand target recording `target` describes, rendered at the
    /// camera's native size (before preprocessing); `None` when `target` is not simulated (a
    /// `.steer` file) or there is no simulator.
    fn render_target_frame(
        &self,
        target: &DataConfig,
        frame: usize,
    ) -> Option<Result<RgbImage, SimError>>;

    /// The steering (degrees, positive = left) of every frame of the left-hand target
    /// recording `target` describes, before selection; `None` as for
    /// [`Simulator::render_target_frame`].
    fn target_steering_deg(&self, target: &DataConfig) -> Option<Result<Vec<f32>, SimError>>;

    /// The lane centre of the drive stage's route `route` in the study `config`, every metre
    /// over the drive's length, for the bird's-eye map; `None` (the default) when the
    /// simulator cannot give it (then the map is not drawn).
    fn route_map(
        &self,
        _config: &ExperimentConfig,
        _route: u64,
    ) -> Option<Result<RouteMap, SimError>> {
        None
    }
}

/// No simulator, for [`crate::write_report`]: Fig. 2 shows a prepared test frame and the
/// steering histograms leave out the target's frames before selection, as for a `.steer`
/// target; the intervention threshold is the closed loop's default, 1 m.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoSimulator;

impl Simulator for NoSimulator {
    fn intervention_threshold_m(&self) -> f64 {
        1.0
    }

    fn render_target_frame(&self, _: &DataConfig, _: usize) -> Option<Result<RgbImage, SimError>> {
        None
    }

    fn target_steering_deg(&self, _: &DataConfig) -> Option<Result<Vec<f32>, SimError>> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_threshold_without_a_simulator_is_the_closed_loops_default() {
        assert_eq!(
            NoSimulator.intervention_threshold_m(),
            steerlab_sim::DriveOptions::default().intervention_threshold_m
        );
    }
}
