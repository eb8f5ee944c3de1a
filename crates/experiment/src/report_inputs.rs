//! What the report takes from the simulator ([`steerlab_report::Simulator`]): the report reads
//! result files and does not link the simulator, so its callers (the report job and
//! `steerlab report`) hand it [`ReportSimulator`].

use image::RgbImage;
use steerlab_report::{RouteMap, SimError, Simulator};
use steerlab_sim::{Domain, DriveOptions};
use steerlab_study::{DataConfig, ExperimentConfig};

/// The simulator for [`steerlab_report::write_report_with`]: the closed loop's default
/// intervention threshold, a simulated left-hand target re-rendered or re-driven with the
/// experiment's settings, and the lane centre of a drive stage's route as the study drives it.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReportSimulator;

impl Simulator for ReportSimulator {
    fn intervention_threshold_m(&self) -> f64 {
        DriveOptions::default().intervention_threshold_m
    }

    fn render_target_frame(
        &self,
        target: &DataConfig,
        frame: usize,
    ) -> Option<Result<RgbImage, SimError>> {
        let sim = target.sim_config(Domain::LeftHand)?;
        Some(
            steerlab_sim::render_frame_rgb(&sim, frame)
                .map(|(rgb, _)| rgb)
                .map_err(Into::into),
        )
    }

    fn target_steering_deg(&self, target: &DataConfig) -> Option<Result<Vec<f32>, SimError>> {
        let sim = target.sim_config(Domain::LeftHand)?;
        Some(steerlab_sim::steering_deg(&sim).map_err(Into::into))
    }

    fn route_map(
        &self,
        config: &ExperimentConfig,
        route: u64,
    ) -> Option<Result<RouteMap, SimError>> {
        let spec = crate::drive::study_spec(config, route);
        Some(
            steerlab_sim::lane_centre_line(&spec.sim, &spec.options, 1.0)
                .map(|l| RouteMap {
                    step_m: l.step_m,
                    centre: l.points,
                    left: l.left,
                    lane_width_m: l.lane_width_m,
                })
                .map_err(Into::into),
        )
    }
}
