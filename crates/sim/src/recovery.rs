//! Recovery views: NVIDIA's viewpoint augmentation (Bojarski et al., "End to End Learning for
//! Self-Driving Cars", 2016, Sec. 5.2), rendered exactly instead of warped. NVIDIA shifted and
//! rotated camera images with a flat-ground assumption and labelled them with the steering
//! that brings the car back to the desired pose within 2 s; the simulator knows the road, so
//! it renders the shifted and rotated pose itself.
//!
//! With [`RecoveryViews::share`] `p > 0`, each recorded frame gets, with probability `p`
//! (drawn from a stream of its own, so the recorded frames do not change), one extra frame
//! written right after it: the same moment (timestamp, traffic) seen from the car shifted
//! sideways by `Δd ~ U(−max_offset_m, max_offset_m)` and rotated by
//! `Δψ ~ U(−max_yaw_deg, max_yaw_deg)`, both uniform and independent. Its label is the
//! steering-wheel angle that returns the car to the lane centre and heading: a pure-pursuit
//! command towards the lane centre at the look-ahead distance `v · return_s / 4`
//! (at least 4 m). For small errors pure pursuit moves the lateral error like a second-order
//! system with natural frequency `√2 v / L` and damping `1/√2`, whose 2 % settling time is
//! `4 L / v` = `return_s`; the test drives it from the extremes of the distribution and
//! checks the car is back within 0.1 m and 1° of the lane centre and heading by `return_s`.
//! The label is the command itself (no driver lag): it is what the model should output at
//! that pose, as a model's output sets the road-wheel angle in closed loop.
//!
//! A view shares its origin's timestamp, so the two fall into the same time block and split.

use serde::{Deserialize, Serialize};

use crate::driver::{CAMERA_AHEAD_M, Car, FrameState};
use crate::road::Road;

/// The recovery-view option of a simulator run (off by default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecoveryViews {
    /// Probability that a recorded frame gets a recovery view, 0–1; 0 (the default) is off.
    pub share: f64,
    /// Largest sideways shift, m (0.05–1.5; default 0.6).
    pub max_offset_m: f64,
    /// Largest rotation, degrees (0–10; default 4).
    pub max_yaw_deg: f64,
    /// The label brings the car back within this many seconds (1–5; default 2, NVIDIA's).
    pub return_s: f64,
}

impl Default for RecoveryViews {
    fn default() -> Self {
        Self {
            share: 0.0,
            max_offset_m: 0.6,
            max_yaw_deg: 4.0,
            return_s: 2.0,
        }
    }
}

impl RecoveryViews {
    /// Whether no view is added (`share` = 0).
    pub fn is_off(&self) -> bool {
        self.share == 0.0
    }

    /// Checks every field: `(field, value, reason)` of the first bad one.
    pub fn check(&self) -> Result<(), (&'static str, f64, &'static str)> {
        let ok = |v: f64, lo: f64, hi: f64| v.is_finite() && (lo..=hi).contains(&v);
        if !ok(self.share, 0.0, 1.0) {
            return Err(("recovery.share", self.share, "must be 0–1"));
        }
        if !ok(self.max_offset_m, 0.05, 1.5) {
            return Err((
                "recovery.max_offset_m",
                self.max_offset_m,
                "must be 0.05–1.5 m",
            ));
        }
        if !ok(self.max_yaw_deg, 0.0, 10.0) {
            return Err(("recovery.max_yaw_deg", self.max_yaw_deg, "must be 0–10°"));
        }
        if !ok(self.return_s, 1.0, 5.0) {
            return Err(("recovery.return_s", self.return_s, "must be 1–5 s"));
        }
        Ok(())
    }

    /// The look-ahead distance of the recovery command at speed `v`, m.
    pub fn lookahead_m(&self, v: f64) -> f64 {
        (v * self.return_s / 4.0).max(4.0)
    }
}

/// The road-wheel angle (rad) of the recovery command of `car`, whose lane centre is at
/// lateral position `lane_d`.
pub(crate) fn command(road: &Road, car: &Car, lane_d: f64, r: &RecoveryViews) -> f64 {
    car.pursuit_at(road, lane_d, r.lookahead_m(car.v))
}

/// A recorded frame `st` seen from the car shifted by `dd` m (left positive) and rotated by
/// `dpsi` rad, labelled with the recovery command.
pub(crate) fn view(
    road: &Road,
    st: &FrameState,
    dd: f64,
    dpsi: f64,
    r: &RecoveryViews,
) -> FrameState {
    let [cx, cy, psi] = st.cam;
    let (rx, ry) = (
        cx - CAMERA_AHEAD_M * psi.cos(),
        cy - CAMERA_AHEAD_M * psi.sin(),
    );
    let (s, d) = road.project(rx, ry, st.s_cam - CAMERA_AHEAD_M);
    let lane_d = d - st.lane_offset_m;
    let [x, y] = road.point(s, d + dd);
    let car = Car {
        x,
        y,
        psi: psi + dpsi,
        v: st.speed_mps,
        delta: 0.0,
        s,
        d: d + dd,
    };
    let cam = car.camera();
    let (s_cam, _) = road.project(cam[0], cam[1], s + CAMERA_AHEAD_M);
    let delta = command(road, &car, lane_d, r);
    FrameState {
        t: st.t,
        cam,
        s_cam,
        lane_offset_m: st.lane_offset_m + dd,
        speed_mps: st.speed_mps,
        steering_deg: Car { delta, ..car }.steering_deg(),
        vehicles: st.vehicles.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Domain;
    use crate::driver::WHEELBASE_M;
    use crate::rng::{Stream, stream_rng};

    /// Heading error of `car` against the road at its arc length, rad.
    fn heading_error(road: &Road, car: &Car) -> f64 {
        let e = car.psi - road.pose(car.s)[2];
        (e + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
    }

    /// Road-wheel angle of steady cornering on curvature `k`, rad.
    fn cornering(k: f64) -> f64 {
        (WHEELBASE_M * k).atan()
    }

    fn road() -> Road {
        Road::generate(
            &mut stream_rng(7, 0, Stream::Road),
            Domain::RightHand,
            3000.0,
            None,
            false,
        )
    }

    /// From the extremes of the view distribution, on curves and straights, at highway and
    /// low speed, following the recovery command (recomputed every 10 ms physics step) brings
    /// the car within 0.1 m and 1° of the lane centre and heading by `return_s`.
    #[test]
    fn the_recovery_command_returns_the_car_within_return_s() {
        let road = road();
        let r = RecoveryViews {
            share: 1.0,
            ..RecoveryViews::default()
        };
        let lane_d = road
            .layout
            .d_of_q(road.layout.lane_centre_q(road.layout.ego_lane));
        let mut worst: (f64, f64) = (0.0, 0.0);
        for s0 in [200.0, 700.0, 1300.0, 2100.0] {
            for v in [12.0, 25.0, 33.0] {
                for (dd, dyaw) in [(0.6, 4.0), (-0.6, -4.0), (0.6, -4.0), (-0.6, 4.0)] {
                    let mut car = Car::on_road(&road, s0, lane_d + dd, v);
                    car.psi += f64::to_radians(dyaw);
                    car.delta = cornering(road.curvature(s0));
                    let dt = 0.01;
                    for _ in 0..(r.return_s / dt).round() as usize {
                        let delta = command(&road, &car, lane_d, &r);
                        car = car.advance(&road, delta, v, dt);
                    }
                    let off = (car.d - lane_d).abs();
                    let head = heading_error(&road, &car).to_degrees().abs();
                    worst = (worst.0.max(off), worst.1.max(head));
                }
            }
        }
        assert!(worst.0 < 0.1 && worst.1 < 1.0, "worst after 2 s: {worst:?}");
    }

    #[test]
    fn a_view_left_of_the_lane_centre_is_labelled_to_steer_right() {
        let road = road();
        let lane_d = road
            .layout
            .d_of_q(road.layout.lane_centre_q(road.layout.ego_lane));
        let car = Car::on_road(&road, 500.0, lane_d, 25.0);
        let st = FrameState {
            t: 10.0,
            cam: car.camera(),
            s_cam: 500.0 + CAMERA_AHEAD_M,
            lane_offset_m: 0.0,
            speed_mps: 25.0,
            steering_deg: car.steering_deg(),
            vehicles: 0..0,
        };
        let r = RecoveryViews::default();
        let straight = view(&road, &st, 0.0, 0.0, &r).steering_deg;
        let left = view(&road, &st, 0.5, 0.0, &r);
        let right = view(&road, &st, -0.5, 0.0, &r);
        assert!((left.lane_offset_m - 0.5).abs() < 1e-9);
        assert!(left.steering_deg < straight - 5.0, "{left:?} vs {straight}");
        assert!(
            right.steering_deg > straight + 5.0,
            "{right:?} vs {straight}"
        );
        // Rotated to the left: steer right; the more so, the further.
        let yaw = view(&road, &st, 0.0, 3f64.to_radians(), &r).steering_deg;
        let yaw2 = view(&road, &st, 0.0, 6f64.to_radians(), &r).steering_deg;
        assert!(yaw2 < yaw && yaw < straight, "{yaw2} {yaw} {straight}");
        assert_eq!(left.t, st.t);
    }

    #[test]
    fn bad_settings_name_the_field() {
        for (r, field) in [
            (
                RecoveryViews {
                    share: 1.5,
                    ..RecoveryViews::default()
                },
                "recovery.share",
            ),
            (
                RecoveryViews {
                    max_offset_m: f64::NAN,
                    ..RecoveryViews::default()
                },
                "recovery.max_offset_m",
            ),
            (
                RecoveryViews {
                    max_yaw_deg: -1.0,
                    ..RecoveryViews::default()
                },
                "recovery.max_yaw_deg",
            ),
            (
                RecoveryViews {
                    return_s: 0.5,
                    ..RecoveryViews::default()
                },
                "recovery.return_s",
            ),
        ] {
            assert_eq!(r.check().unwrap_err().0, field);
        }
        assert!(RecoveryViews::default().check().is_ok());
        assert!(RecoveryViews::default().is_off());
    }
}
