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

/// The ego car's physical state at one physics step (rear-axle reference).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Car {
    /// World position of the rear axle, m.
    pub x: f64,
    /// World position of the rear axle, m.
    pub y: f64,
    /// Heading, rad.
    pub psi: f64,
    /// Speed, m/s.
    pub v: f64,
    /// Road-wheel angle, rad, positive = left.
    pub delta: f64,
    /// Arc length of the rear axle on the reference line, m.
    pub s: f64,
    /// Lateral position of the rear axle, m (left positive).
    pub d: f64,
}

impl Car {
    /// The car at arc length `s` on the lateral line `d`, aligned with the road, steering for
    /// the road's curvature, at speed `v`.
    pub fn on_road(road: &Road, s: f64, d: f64, v: f64) -> Car {
        let [x, y] = road.point(s, d);
        Car {
            x,
            y,
            psi: road.pose(s)[2],
            v,
            delta: (WHEELBASE_M * road.curvature(s)).atan(),
            s,
            d,
        }
    }

    /// The pure-pursuit road-wheel command towards the lateral line `d_target`, rad.
    pub fn pursuit(&self, road: &Road, d_target: f64) -> f64 {
        self.pursuit_at(road, d_target, 6.0 + 0.7 * self.v)
    }

    /// [`Car::pursuit`] at the look-ahead distance `ld` m.
    pub fn pursuit_at(&self, road: &Road, d_target: f64, ld: f64) -> f64 {
        let [tx, ty] = road.point(self.s + ld, d_target);
        let (dx, dy) = (tx - self.x, ty - self.y);
        let fx = dx * self.psi.cos() + dy * self.psi.sin();
        let fy = -dx * self.psi.sin() + dy * self.psi.cos();
        let alpha = fy.atan2(fx);
        let dist = (fx * fx + fy * fy).sqrt().max(1.0);
        (2.0 * WHEELBASE_M * alpha.sin() / dist).atan()
    }

    /// One physics step of `dt` s: the position and heading move with the current speed and
    /// road-wheel angle (midpoint heading), which then become `delta` and `v`.
    pub fn advance(&self, road: &Road, delta: f64, v: f64, dt: f64) -> Car {
        let mut next = *self;
        next.delta = delta;
        next.v = v;
        let mid_psi = self.psi + 0.5 * self.v * self.delta.tan() / WHEELBASE_M * dt;
        next.x += self.v * mid_psi.cos() * dt;
        next.y += self.v * mid_psi.sin() * dt;
        next.psi += self.v * self.delta.tan() / WHEELBASE_M * dt;
        let (s, d) = road.project(next.x, next.y, self.s + self.v * dt);
        next.s = s;
        next.d = d;
        next
    }

    /// The state a fraction `f` of the way to `next`.
    pub fn lerp(&self, next: &Car, f: f64) -> Car {
        let lerp = |a: f64, b: f64| a + f * (b - a);
        Car {
            x: lerp(self.x, next.x),
            y: lerp(self.y, next.y),
            psi: lerp(self.psi, next.psi),
            v: lerp(self.v, next.v),
            delta: lerp(self.delta, next.delta),
            s: lerp(self.s, next.s),
            d: lerp(self.d, next.d),
        }
    }

    /// Camera position (x, y) and heading.
    pub fn camera(&self) -> [f64; 3] {
        [
            self.x + CAMERA_AHEAD_M * self.psi.cos(),
            self.y + CAMERA_AHEAD_M * self.psi.sin(),
            self.psi,
        ]
    }

    /// Steering-wheel angle, degrees, positive = left.
    pub fn steering_deg(&self) -> f64 {
        (self.delta * STEERING_RATIO).to_degrees()
    }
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

/// The other vehicles, updated every 0.1 s of simulated time around the ego car.
#[derive(Debug, Clone)]
pub(crate) struct Traffic {
    others: Vec<Other>,
    /// Physics steps between updates.
    every: u64,
    dt: f64,
    /// Physics step of the last update.
    last: u64,
}

impl Traffic {
    /// No traffic yet, for physics at `physics_hz`.
    pub fn new(physics_hz: f64) -> Self {
        Self {
            others: Vec::new(),
            every: ((0.1 * physics_hz).round() as u64).max(1),
            dt: 1.0 / physics_hz,
            last: 0,
        }
    }

    /// Called before physics step `k`: updates the traffic when `k` is an update step.
    pub fn tick(&mut self, road: &Road, k: u64, car: &Car, rng: &mut ChaCha8Rng) {
        if k % self.every == 0 {
            update_traffic(
                road,
                &mut self.others,
                car,
                rng,
                self.every as f64 * self.dt,
            );
            self.last = k;
        }
    }

    /// Appends every vehicle's position at time `t` s (at or after the last update) to `out`.
    pub fn snapshot(&self, road: &Road, t: f64, out: &mut Vec<VehicleSnap>) {
        let lay = &road.layout;
        let since = t - self.last as f64 * self.dt;
        for o in &self.others {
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
            out.push(VehicleSnap {
                s,
                d,
                oncoming: o.oncoming,
                look: o.look,
            });
        }
    }
}

/// The frame at time `t` of the car in state `c` (the lane centre at `lane_d`), with the
/// traffic appended to `vehicles`.
pub(crate) fn frame_state(
    road: &Road,
    lane_d: f64,
    c: &Car,
    t: f64,
    traffic: &Traffic,
    vehicles: &mut Vec<VehicleSnap>,
) -> FrameState {
    let cam = c.camera();
    let (s_cam, _) = road.project(cam[0], cam[1], c.s + CAMERA_AHEAD_M);
    let start = vehicles.len();
    traffic.snapshot(road, t, vehicles);
    FrameState {
        t,
        cam,
        s_cam,
        lane_offset_m: c.d - lane_d,
        speed_mps: c.v,
        steering_deg: c.steering_deg(),
        vehicles: start..vehicles.len(),
    }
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

/// Road-wheel lag of the human driver, s.
pub(crate) const TAU_LAG_S: f64 = 0.18;

/// The human-like driver: pure pursuit plus noise, a wandering lateral bias and a speed
/// target, each an Ornstein–Uhlenbeck process drawn from the driver stream.
#[derive(Debug, Clone)]
pub(crate) struct Driver {
    noise: f64,
    bias: f64,
    v_target: f64,
    /// Whether the lateral bias is applied (off for recovery trials).
    pub with_bias: bool,
}

impl Driver {
    const TAU_NOISE: f64 = 0.6;
    const SIGMA_NOISE: f64 = 0.0006; // rad road-wheel ≈ 0.5° at the steering wheel
    const TAU_BIAS: f64 = 8.0;
    const SIGMA_BIAS: f64 = 0.15;
    const TAU_V: f64 = 25.0;
    const SIGMA_V: f64 = 2.0;

    /// A driver at speed target `v0`.
    pub fn new(v0: f64) -> Self {
        Self {
            noise: 0.0,
            bias: 0.0,
            v_target: v0,
            with_bias: true,
        }
    }

    /// Puts the lateral bias back on the lane centre (after an intervention's reset).
    pub fn reset_bias(&mut self) {
        self.bias = 0.0;
    }

    /// The first speed of a drive, drawn from the driver stream.
    pub fn initial_speed(rng: &mut ChaCha8Rng) -> f64 {
        rng.random_range(26.0..32.0)
    }

    /// One physics step of `dt`: draws the noise processes and returns the next road-wheel
    /// angle (the lagged command) and the next speed of `car` steering for the lane at `lane_d`.
    pub fn step(
        &mut self,
        road: &Road,
        car: &Car,
        lane_d: f64,
        rng: &mut ChaCha8Rng,
        dt: f64,
    ) -> (f64, f64) {
        let bias = if self.with_bias { self.bias } else { 0.0 };
        let cmd = car.pursuit(road, lane_d + road.layout.side * bias);
        // Noise processes (exact OU discretisation).
        let a = (-dt / Self::TAU_NOISE).exp();
        self.noise = a * self.noise + Self::SIGMA_NOISE * (1.0 - a * a).sqrt() * normal(rng);
        let ab = (-dt / Self::TAU_BIAS).exp();
        self.bias = ab * self.bias + Self::SIGMA_BIAS * (1.0 - ab * ab).sqrt() * normal(rng);
        let av = (-dt / Self::TAU_V).exp();
        self.v_target = 29.0
            + av * (self.v_target - 29.0)
            + Self::SIGMA_V * (1.0 - av * av).sqrt() * normal(rng);
        self.v_target = self.v_target.clamp(25.0, 33.0);
        // A mirrored road mirrors the driver's hands too.
        let noise = if road.mirrored {
            -self.noise
        } else {
            self.noise
        };
        let delta = car.delta + (cmd + noise - car.delta) * (1.0 - (-dt / TAU_LAG_S).exp());
        let v = (car.v + (self.v_target - car.v) * (dt / 4.0)).clamp(24.0, 34.0);
        (delta, v)
    }
}

/// The arc length where every drive starts, m.
pub(crate) const START_S: f64 = 30.0;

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
    let v0 = Driver::initial_speed(driver_rng);
    let mut car = Car::on_road(road, START_S, lane_d, v0);
    let mut driver = Driver::new(v0);
    let mut traffic = Traffic::new(p.physics_hz);
    let mut traj = Trajectory {
        frames: Vec::with_capacity(p.frames),
        vehicles: Vec::new(),
    };
    let mut next_frame = 0usize;
    let mut k: u64 = 0;
    while next_frame < p.frames {
        let t0 = k as f64 * dt;
        traffic.tick(road, k, &car, traffic_rng);
        let (delta, v) = driver.step(road, &car, lane_d, driver_rng, dt);
        let next = car.advance(road, delta, v, dt);
        let t1 = (k + 1) as f64 * dt;
        // Frames with timestamps in [t0, t1).
        while next_frame < p.frames {
            let tf = next_frame as f64 / p.fps;
            if tf >= t1 {
                break;
            }
            let f = ((tf - t0) / dt).clamp(0.0, 1.0);
            let c = car.lerp(&next, f);
            let st = frame_state(road, lane_d, &c, tf, &traffic, &mut traj.vehicles);
            traj.frames.push(st);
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
        let road = Road::generate(&mut rng, crate::Domain::RightHand, 5000.0, None, false);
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
