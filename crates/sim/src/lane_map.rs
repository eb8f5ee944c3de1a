//! The lane centre of a closed-loop drive's route in the world frame, for a bird's-eye map of
//! the drives (the report's route map): the same road [`crate::ClosedLoop::new`] builds, the
//! ego lane's centre sampled along it.

use crate::closed_loop::DriveOptions;
use crate::rng::Stream;
use crate::road::Road;
use crate::{Domain, SimConfig, SimError};

/// A route's lane centre: point `k` lies `k · step_m` metres along the road from the drive's
/// start (a [`crate::DriveStep`]'s `distance_m` 0).
#[derive(Debug, Clone, PartialEq)]
pub struct LaneCentre {
    /// Spacing of the points along the road, m.
    pub step_m: f64,
    /// The lane centre's points (x, y), m.
    pub points: Vec<[f64; 2]>,
    /// The unit normal at each point, pointing left of the direction of travel (where a
    /// positive lateral offset lies).
    pub left: Vec<[f64; 2]>,
    /// The lane's width, m.
    pub lane_width_m: f64,
}

/// The lane centre of the closed-loop drive of `cfg` with `opts` (its start and length),
/// every `step_m` metres. Errors name the field: a configuration or options
/// [`crate::ClosedLoop::new`] refuses, or a step that is not positive.
pub fn lane_centre_line(
    cfg: &SimConfig,
    opts: &DriveOptions,
    step_m: f64,
) -> Result<LaneCentre, SimError> {
    cfg.validate()?;
    opts.validate()?;
    if !(step_m.is_finite() && step_m > 0.0) {
        return Err(SimError::InvalidConfig {
            field: "step_m",
            value: step_m.to_string(),
            reason: "must be a positive number of metres".into(),
        });
    }
    let end_s = opts.start_s_m + opts.km * 1000.0;
    // The length rule of `ClosedLoop::new`, so the road is the drive's.
    let length = ((200.0 + end_s + 1200.0) * 1e6).round() / 1e6;
    let road = Road::generate(
        &mut cfg.rng(Stream::Road),
        cfg.domain,
        length,
        cfg.lanes_per_direction,
        cfg.shared_world && cfg.domain == Domain::LeftHand,
    );
    let lay = &road.layout;
    let lane_d = lay.d_of_q(lay.lane_centre_q(lay.ego_lane));
    let n = (opts.km * 1000.0 / step_m).ceil() as usize + 1;
    let (mut points, mut left) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for k in 0..n {
        let s = opts.start_s_m + k as f64 * step_m;
        let [_, _, t] = road.pose(s);
        points.push(road.point(s, lane_d));
        left.push([-t.sin(), t.cos()]);
    }
    Ok(LaneCentre {
        step_m,
        points,
        left,
        lane_width_m: lay.lane_w,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ClosedLoop, Pilot};

    #[test]
    fn the_lane_centre_is_where_a_centred_car_drives() {
        let cfg = SimConfig {
            domain: Domain::LeftHand,
            seed: 1001,
            ..SimConfig::default()
        };
        let opts = DriveOptions {
            km: 0.2,
            ..DriveOptions::default()
        };
        let line = lane_centre_line(&cfg, &opts, 1.0).unwrap();
        assert_eq!(line.points.len(), 201);
        // Consecutive points are a step apart along a gently curving road, normals unit.
        for w in line.points.windows(2) {
            let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
            assert!((d - 1.0).abs() < 0.02, "{d}");
        }
        assert!(
            line.left
                .iter()
                .all(|n| (n[0].hypot(n[1]) - 1.0).abs() < 1e-12)
        );
        // The lane width is the closed loop's.
        let cl = ClosedLoop::new(
            &cfg,
            &steerlab_data::PreprocessConfig::default(),
            &opts,
            Pilot::Driver,
        )
        .unwrap();
        assert_eq!(line.lane_width_m, cl.lane_width_m());
        assert!(lane_centre_line(&cfg, &opts, 0.0).is_err());
    }
}
