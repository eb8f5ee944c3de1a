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
        // As long as the longest drive of the route (the primary questions' models').
        let mut spec = crate::drive::study_spec(config, route);
        let p = &config.drive.primary;
        spec.options.km = [p.pilotnet_km_per_route, p.resnet18_km_per_route]
            .into_iter()
            .fold(config.drive.km_per_route, f64::max);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_route_map_is_the_drive_stages_lane_centre() {
        let cfg = ExperimentConfig::default();
        let route = cfg.drive.routes[0];
        let map = ReportSimulator.route_map(&cfg, route).unwrap().unwrap();
        // One point a metre over the drive's length, from its start.
        let longest = cfg.drive.primary.pilotnet_km_per_route;
        assert!(longest >= cfg.drive.primary.resnet18_km_per_route);
        assert!(longest >= cfg.drive.km_per_route);
        let n = (longest * 1000.0).ceil() as usize + 1;
        assert_eq!((map.step_m, map.centre.len(), map.left.len()), (1.0, n, n));
        assert!(
            (3.5..3.75).contains(&map.lane_width_m),
            "{}",
            map.lane_width_m
        );
        // The same route gives the same map; another route another one.
        let again = ReportSimulator.route_map(&cfg, route).unwrap().unwrap();
        assert_eq!(map, again);
        let other = ReportSimulator.route_map(&cfg, route + 1).unwrap().unwrap();
        assert_ne!(map.centre, other.centre);
    }
}
