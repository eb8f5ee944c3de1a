//! The driver and the traffic: a kinematic bicycle model steered by pure pursuit with human-like
//! noise and lag, simulated at a fixed physics rate and sampled at the frame rate.
//!
//! * Vehicle: kinematic bicycle (rear-axle reference), wheelbase 2.8 m:
//!   ẋ = v cos ψ, ẏ = v sin ψ, ψ̇ = v tan δ / L.
//! * Controller: pure pursuit on the ego lane centre (plus a slowly wandering lateral bias of a
//!   few decimetres), look-ahead `L_d = 6 m + 0.7 s · v`:
//!   δ_cmd = atan(2 L sin α / L_d).
//! * Human noise: an Ornstein–Uhlenbeck process added to δ_cmd (τ = 0.6 s); lag: the road-wheel
//!   angle follows the command through a first-order lag (τ = 0.18 s).
//! * Speed: an OU target in 25–33 m/s (τ = 25 s) followed with a 4 s time constant.
//! * Logged steering: the steering-wheel angle = 15 · δ, in degrees, positive = turning left
//!   (ISO 8855).
//!
//! Physics runs at `physics_hz` (default 100 Hz) whatever the frame rate; a frame's state is
//! the linear interpolation between the two physics steps around its timestamp, so the
//! trajectory does not depend on `fps`. Traffic is updated every 0.1 s of simulated time.
//!
//! ## Reference
//! R. Rajamani, *Vehicle Dynamics and Control*, 2nd ed., Springer 2012, §2.2 (kinematic
//! bicycle model); R. C. Coulter, "Implementation of the Pure Pursuit Path Tracking
//! Algorithm", CMU-RI-TR-92-01, 1992.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use crate::road::Road;

/// Wheelbase, m.
pub(crate) const WHEELBASE_M: f64 = 2.8;
/// Steering-wheel to road-wheel ratio.
pub(crate) const STEERING_RATIO: f64 = 15.0;
/// Camera (driver eye) position ahead of the rear axle, m.
pub(crate) const CAMERA_AHEAD_M: f64 = 1.3;

/// A vehicle of the traffic at one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct VehicleSnap {
    /// Arc length of the vehicle's rear (same direction) or front (oncoming) face, m.
    pub s: f64,
    /// Lateral `d` of its centre, m.
    pub d: f64,
    /// Whether it drives on the oncoming carriageway (we see its front).
    pub oncoming: bool,
    /// Appearance id (colour, car or truck).
    pub look: u32,
}

/// The state of the ego car at one frame.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct FrameState {
    /// Timestamp, s.
    pub t: f64,
    /// Camera position (x, y) and heading ψ, world frame.
    pub cam: [f64; 3],
    /// Arc length of the camera on the reference line.
    pub s_cam: f64,
    /// Lateral position of the rear axle relative to the ego lane centre, m (left positive).
    pub lane_offset_m: f64,
    /// Speed, m/s.
    pub speed_mps: f64,
    /// Steering-wheel angle, degrees, positive = left.
    pub steering_deg: f64,
    /// Range into [`Trajectory::vehicles`].
    pub vehicles: std::ops::Range<usize>,
}

/// All frames of a run.
#[derive(Debug, Clone)]
pub(crate) struct Trajectory {
    /// One state per frame.
    pub frames: Vec<FrameState>,
    /// Visible traffic of all frames, flat.
    pub vehicles: Vec<VehicleSnap>,
}

#[derive(Debug, Clone, Copy)]
struct Car {
    x: f64,
    y: f64,
    psi: f64,
    v: f64,
    delta: f64,
    s: f64,
    d: f64,
}

#[derive(Debug, Clone, Copy)]
struct Other {
    s: f64,
    lane: u8,
    v: f64,
    v_want: f64,
    oncoming: bool,
    look: u32,
}

/// Parameters of the simulation of one run.
pub(crate) struct DriveParams {
    /// Number of frames.
    pub frames: usize,
    /// Frames per second.
    pub fps: f64,
    /// Physics rate, Hz.
    pub physics_hz: f64,
}

/// Standard normal sample (Box–Muller).
pub(crate) fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-12);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Simulates the ego car and traffic over the run.
pub(crate) fn simulate(
    road: &Road,
    p: &DriveParams,
    driver_rng: &mut ChaCha8Rng,
    traffic_rng: &mut ChaCha8Rng,
) -> Trajectory {
    let lay = &road.layout;
    let lane_d = lay.d_of_q(lay.lane_centre_q(lay.ego_lane));
    let dt = 1.0 / p.physics_hz;
    // Initial state: on the lane centre, aligned with the road, cornering.
    let s0 = 30.0;
    let [x0, y0] = road.point(s0, lane_d);
    let psi0 = road.pose(s0)[2];
    let v0 = driver_rng.random_range(26.0..32.0);
    let mut car = Car {
        x: x0,
        y: y0,
        psi: psi0,
        v: v0,
        delta: (WHEELBASE_M * road.curvature(s0)).atan(),
        s: s0,
        d: lane_d,
    };
    let mut v_target = v0;
    let mut noise = 0.0_f64;
    let mut bias = 0.0_f64;
    const TAU_NOISE: f64 = 0.6;
    const SIGMA_NOISE: f64 = 0.0006; // rad road-wheel ≈ 0.5° at the steering wheel
    const TAU_LAG: f64 = 0.18;
    const TAU_BIAS: f64 = 8.0;
    const SIGMA_BIAS: f64 = 0.15;
    const TAU_V: f64 = 25.0;
    const SIGMA_V: f64 = 2.0;

    let mut others: Vec<Other> = Vec::new();
    let mut traj = Trajectory {
        frames: Vec::with_capacity(p.frames),
        vehicles: Vec::new(),
    };
    let traffic_every = ((0.1 * p.physics_hz).round() as u64).max(1);
    let mut next_frame = 0usize;
    let mut k: u64 = 0;
    let snap_cam = |c: &Car| -> [f64; 3] {
        [
            c.x + CAMERA_AHEAD_M * c.psi.cos(),
            c.y + CAMERA_AHEAD_M * c.psi.sin(),
            c.psi,
        ]
    };
    while next_frame < p.frames {
        let t0 = k as f64 * dt;
        // Traffic update (piecewise constant speeds between updates).
        if k % traffic_every == 0 {
            update_traffic(
                road,
                &mut others,
                &car,
                traffic_rng,
                traffic_every as f64 * dt,
            );
        }
        // Controller.
        let ld = 6.0 + 0.7 * car.v;
        let [tx, ty] = road.point(car.s + ld, lane_d + road.layout.side * bias);
        let (dx, dy) = (tx - car.x, ty - car.y);
        let fx = dx * car.psi.cos() + dy * car.psi.sin();
        let fy = -dx * car.psi.sin() + dy * car.psi.cos();
        let alpha = fy.atan2(fx);
        let dist = (fx * fx + fy * fy).sqrt().max(1.0);
        let cmd = (2.0 * WHEELBASE_M * alpha.sin() / dist).atan();
        // Noise processes (exact OU discretisation).
        let a = (-dt / TAU_NOISE).exp();
        noise = a * noise + SIGMA_NOISE * (1.0 - a * a).sqrt() * normal(driver_rng);
        let ab = (-dt / TAU_BIAS).exp();
        bias = ab * bias + SIGMA_BIAS * (1.0 - ab * ab).sqrt() * normal(driver_rng);
        let av = (-dt / TAU_V).exp();
        v_target =
            29.0 + av * (v_target - 29.0) + SIGMA_V * (1.0 - av * av).sqrt() * normal(driver_rng);
        v_target = v_target.clamp(25.0, 33.0);
        // Integrate.
        let mut next = car;
        next.delta += (cmd + noise - car.delta) * (1.0 - (-dt / TAU_LAG).exp());
        next.v += (v_target - car.v) * (dt / 4.0);
        next.v = next.v.clamp(24.0, 34.0);
        let mid_psi = car.psi + 0.5 * car.v * car.delta.tan() / WHEELBASE_M * dt;
        next.x += car.v * mid_psi.cos() * dt;
        next.y += car.v * mid_psi.sin() * dt;
        next.psi += car.v * car.delta.tan() / WHEELBASE_M * dt;
        let (s, d) = road.project(next.x, next.y, car.s + car.v * dt);
        next.s = s;
        next.d = d;
        let t1 = (k + 1) as f64 * dt;
        // Frames with timestamps in [t0, t1).
        while next_frame < p.frames {
            let tf = next_frame as f64 / p.fps;
            if tf >= t1 {
                break;
            }
            let f = ((tf - t0) / dt).clamp(0.0, 1.0);
            let lerp = |a: f64, b: f64| a + f * (b - a);
            let c = Car {
                x: lerp(car.x, next.x),
                y: lerp(car.y, next.y),
                psi: lerp(car.psi, next.psi),
                v: lerp(car.v, next.v),
                delta: lerp(car.delta, next.delta),
                s: lerp(car.s, next.s),
                d: lerp(car.d, next.d),
            };
            let cam = snap_cam(&c);
            let (s_cam, _) = road.project(cam[0], cam[1], c.s + CAMERA_AHEAD_M);
            let start = traj.vehicles.len();
            let since = tf - (k - k % traffic_every) as f64 * dt;
            for o in &others {
                let s = if o.oncoming {
                    o.s - o.v * since
                } else {
                    o.s + o.v * since
                };
                let d = if o.oncoming {
                    lay.d_of_oncoming_q(lay.lane_centre_q(o.lane))
                } else {
                    lay.d_of_q(lay.lane_centre_q(o.lane))
                };
                traj.vehicles.push(VehicleSnap {
                    s,
                    d,
                    oncoming: o.oncoming,
                    look: o.look,
                });
            }
            traj.frames.push(FrameState {
                t: tf,
                cam,
                s_cam,
                lane_offset_m: c.d - lane_d,
                speed_mps: c.v,
                steering_deg: (c.delta * STEERING_RATIO).to_degrees(),
                vehicles: start..traj.vehicles.len(),
            });
            next_frame += 1;
        }
        car = next;
        k += 1;
    }
    traj
}

/// Spawns, moves and removes other vehicles around the ego car; `dt` s since the last update.
fn update_traffic(road: &Road, others: &mut Vec<Other>, car: &Car, rng: &mut ChaCha8Rng, dt: f64) {
    let lay = &road.layout;
    // Move.
    for o in others.iter_mut() {
        if o.oncoming {
            o.s -= o.v * dt;
        } else {
            o.s += o.v * dt;
        }
    }
    // Same-direction car following: keep 25 m behind the vehicle ahead in the lane.
    let n = others.len();
    for i in 0..n {
        if others[i].oncoming {
            continue;
        }
        let mut v = others[i].v_want;
        for j in 0..n {
            if i != j
                && !others[j].oncoming
                && others[j].lane == others[i].lane
                && others[j].s > others[i].s
                && others[j].s - others[i].s < 30.0
            {
                v = v.min(others[j].v - 1.0);
            }
        }
        others[i].v = v.max(15.0);
    }
    others.retain(|o| {
        let rel = o.s - car.s;
        if o.oncoming {
            rel > -10.0 && rel < 420.0
        } else {
            rel > -40.0 && rel < 420.0
        }
    });
    // Spawn: about one same-direction vehicle per 8 s per adjacent lane, one oncoming per 4 s
    // per lane, never overlapping another within 30 m.
    for lane in 0..lay.lanes {
        for oncoming in [false, true] {
            if !oncoming && lane == lay.ego_lane {
                continue;
            }
            let rate = if oncoming { 0.25 } else { 0.12 };
            if !rng.random_bool((rate * dt).min(1.0)) {
                continue;
            }
            let v_want: f64 = if oncoming {
                rng.random_range(24.0..33.0)
            } else {
                rng.random_range(22.0..35.0)
            };
            // Faster vehicles come from behind, slower ones appear far ahead.
            let s = if oncoming || v_want < car.v {
                car.s + 400.0
            } else {
                car.s - 35.0
            };
            if others
                .iter()
                .any(|o| o.oncoming == oncoming && o.lane == lane && (o.s - s).abs() < 30.0)
            {
                continue;
            }
            others.push(Other {
                s,
                lane,
                v: v_want,
                v_want,
                oncoming,
                look: rng.random(),
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Stream, stream_rng};
    use crate::road::Layout;

    fn layout() -> Layout {
        crate::road::tests::test_layout(-1.0)
    }

    fn run(road: &Road, frames: usize, fps: f64) -> Trajectory {
        let p = DriveParams {
            frames,
            fps,
            physics_hz: 100.0,
        };
        simulate(
            road,
            &p,
            &mut stream_rng(1, 0, Stream::Driver),
            &mut stream_rng(1, 0, Stream::Traffic),
        )
    }

    #[test]
    fn left_curve_gives_positive_steering() {
        // Straight, then a 600 m-radius left arc.
        let k = 1.0 / 600.0;
        let road = Road::with_knots(
            vec![(0.0, 0.0), (200.0, 0.0), (300.0, k), (3000.0, k)],
            4000.0,
            layout(),
        );
        let tr = run(&road, 300, 10.0);
        let late: Vec<f64> = tr.frames[150..].iter().map(|f| f.steering_deg).collect();
        let mean = late.iter().sum::<f64>() / late.len() as f64;
        // Expected wheel angle ≈ 15 · atan(L κ) in degrees ≈ 4.0°.
        let want = (STEERING_RATIO * (WHEELBASE_M * k).atan()).to_degrees();
        assert!(
            mean > 0.0 && (mean - want).abs() < 1.0,
            "mean {mean} want {want}"
        );
    }

    #[test]
    fn trajectory_does_not_depend_on_fps() {
        let mut rng = stream_rng(9, 0, Stream::Road);
        let road = Road::generate(&mut rng, crate::Domain::RightHand, 5000.0, None);
        let a = run(&road, 101, 10.0);
        let b = run(&road, 201, 20.0);
        for i in 0..101 {
            let (fa, fb) = (&a.frames[i], &b.frames[2 * i]);
            assert!((fa.t - fb.t).abs() < 1e-9);
            assert!((fa.steering_deg - fb.steering_deg).abs() < 1e-9);
            assert!((fa.cam[0] - fb.cam[0]).abs() < 1e-9);
        }
    }
}
