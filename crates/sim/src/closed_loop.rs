//! Closed-loop driving: a pilot (a steering model, or the simulator's own driver) steers the
//! car, and the camera sees where the car actually is.
//!
//! * **Camera.** A frame is rendered from the car's actual pose exactly as
//!   [`synth_to_steer`](crate::synth_to_steer) renders training frames: the native rows below
//!   the crop at `steer_supersample` × the prepared size, box-averaged, YUV. Frames come at the
//!   configuration's `fps`; a frame's pose is interpolated between the two physics steps around
//!   its timestamp, as in `synth`.
//! * **Command.** The pilot's `steering_deg` (steering-wheel angle, positive = left) is held
//!   until the next frame (zero-order hold) and sets the road-wheel angle `δ = steering_deg /
//!   15` through the actuator: none by default (`actuator_lag_s = 0`: the wheel follows the
//!   command at the next physics step), or a first-order lag. The labels are the wheel angle
//!   *after* the human driver's 0.18 s lag, so adding that lag again would delay the model
//!   twice. A command given after frame *n* acts from the first physics step after the frame.
//! * **Speed** follows the route's speed profile: the speed of the simulator's own drive of
//!   the route at the same arc length. Traffic and scenery are those of `synth`.
//! * **Reference.** The simulator's driver: per frame, the road-wheel command its pure
//!   pursuit would give from the car's actual pose (no noise, bias or lag; × 15, in degrees);
//!   and, as [`Pilot::Driver`], its own drive of the route (noise, lag and bias on, the same
//!   random streams as `synth`, so it is the `synth` drive of the same seed).
//! * **Interventions** (NVIDIA's autonomy test): when the car's centre (midway between the
//!   axles) is more than `intervention_threshold_m` (default 1.0 m) from the lane centre, the
//!   car is reset to the reference drive's pose at the same arc length, with its steering and
//!   speed; the reference's wheel angle is held until the pilot's next command. No grace
//!   period.
//!
//! ## Reference
//! M. Bojarski et al., "End to End Learning for Self-Driving Cars", arXiv:1604.07316, 2016
//! (closed-loop simulation and the autonomy metric).

use std::fmt;

use serde::{Deserialize, Serialize};
use steerlab_data::PreprocessConfig;

use crate::driver::{
    Car, Driver, START_S, STEERING_RATIO, TAU_LAG_S, Traffic, VehicleSnap, WHEELBASE_M, frame_state,
};
use crate::render::Camera;
use crate::rng::Stream;
use crate::road::{Layout, Road};
use crate::scenery::Scenery;
use crate::sim::{road_and_scenery, scene_of};
use crate::synth::PreparedView;
use crate::{SimConfig, SimError};

/// Width of the ego car, m: it is over a lane line when its centre is more than
/// `lane width / 2 − CAR_WIDTH_M / 2` from the lane centre.
pub const CAR_WIDTH_M: f64 = 1.8;

/// Longest route, km.
const MAX_KM: f64 = 2000.0;

/// Who steers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Pilot {
    /// The caller: [`ClosedLoop::command`] after each frame.
    Model,
    /// The simulator's own driver (its `synth` drive of the route).
    Driver,
}

/// How a closed-loop drive runs; every field has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveOptions {
    /// Length of the drive, km (> 0).
    pub km: f64,
    /// Arc length of the start on the route, m (default: where `synth` starts).
    pub start_s_m: f64,
    /// Lateral offset of the start from the lane centre, m, positive = left.
    pub start_offset_m: f64,
    /// Heading of the start relative to the lane, degrees, positive = left.
    pub start_yaw_deg: f64,
    /// First-order lag of the steering actuator, s; 0 = none (the default).
    pub actuator_lag_s: f64,
    /// An intervention happens when the car's centre is farther than this from the lane
    /// centre, m (NVIDIA: 1.0).
    pub intervention_threshold_m: f64,
    /// Whether the driver's slowly wandering lateral bias is on ([`Pilot::Driver`] only; off
    /// for recovery trials).
    pub driver_bias: bool,
}

impl Default for DriveOptions {
    fn default() -> Self {
        Self {
            km: 1.0,
            start_s_m: START_S,
            start_offset_m: 0.0,
            start_yaw_deg: 0.0,
            actuator_lag_s: 0.0,
            intervention_threshold_m: 1.0,
            driver_bias: true,
        }
    }
}

/// Which side of the lane the car is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LineSide {
    /// Towards the median (the left in right-hand traffic, the right in left-hand traffic).
    Median,
    /// Towards the shoulder.
    Shoulder,
}

impl fmt::Display for LineSide {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            LineSide::Median => "median",
            LineSide::Shoulder => "shoulder",
        })
    }
}

/// Why the car was reset.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InterventionReason {
    /// Its centre was farther than `intervention_threshold_m` from the lane centre.
    #[default]
    LeftLane,
    /// Its centre left the paved carriageway (lanes and shoulders), or its pose stopped being
    /// a number: only reachable with a threshold wider than the paved road.
    OffRoad,
    /// The pilot's command was not a number (NaN or infinite).
    NanSteering,
}

impl fmt::Display for InterventionReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            InterventionReason::LeftLane => "left the lane",
            InterventionReason::OffRoad => "off the road",
            InterventionReason::NanSteering => "steering not a number",
        })
    }
}

/// One intervention: where the car left the lane (or the road, or got a command that is not
/// a number) and was reset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intervention {
    /// Time, s from the start of the drive.
    pub t_s: f64,
    /// Distance driven, m.
    pub distance_m: f64,
    /// The side of the lane centre the car was on.
    pub side: LineSide,
    /// Why (absent in drive.json files written before reasons: a lane departure).
    #[serde(default)]
    pub reason: InterventionReason,
}

/// The car at one camera frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DriveStep {
    /// Time, s from the start of the drive.
    pub t_s: f64,
    /// Distance driven along the road, m.
    pub distance_m: f64,
    /// Offset of the car's centre from the lane centre, m, positive = left.
    pub lateral_offset_m: f64,
    /// Heading relative to the lane, degrees, positive = left.
    pub heading_error_deg: f64,
    /// Speed, m/s.
    pub speed_mps: f64,
    /// The car's steering-wheel angle at the frame, degrees, positive = left (what a label
    /// of `synth` would be).
    pub steering_deg: f64,
    /// The reference driver's command from this pose, degrees.
    pub reference_deg: f64,
    /// Over a lane line (`|offset| > lane width / 2 − car width / 2`): on which side.
    pub over_line: Option<LineSide>,
    /// Interventions since the previous frame.
    pub interventions: u32,
}

/// A rendered camera frame at the prepared size.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedFrame {
    /// Interleaved RGB, `width × height × 3`.
    pub rgb: Vec<u8>,
    /// Planar YUV (the model's input), `3 × height × width`.
    pub yuv: Vec<u8>,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
}

/// A closed-loop drive of one route.
pub struct ClosedLoop {
    cfg: SimConfig,
    opts: DriveOptions,
    pilot: Pilot,
    road: Road,
    scenery: Scenery,
    cam: Camera,
    view: PreparedView,
    preprocess: PreprocessConfig,
    lane_d: f64,
    dt: f64,
    /// The reference drive at every physics step (for resets and the speed profile).
    reference: Vec<Car>,
    driver: Driver,
    driver_rng: rand_chacha::ChaCha8Rng,
    traffic: Traffic,
    traffic_rng: rand_chacha::ChaCha8Rng,
    /// State at physics step `k` and at `k + 1`.
    car: Car,
    next: Car,
    k: u64,
    frame: usize,
    /// Held road-wheel command, rad.
    cmd_delta: f64,
    end_s: f64,
    interventions: Vec<Intervention>,
    pending_interventions: u32,
    /// A reset the next physics step must make whatever the pose (a command that was not a
    /// number).
    forced_reset: Option<InterventionReason>,
    /// The current frame's state and its traffic.
    current: Option<(crate::driver::FrameState, Vec<VehicleSnap>)>,
    /// The car at the current frame, and the frame's time.
    frame_car: Option<FrameCar>,
}

#[derive(Debug, Clone, Copy)]
struct FrameCar {
    car: Car,
    t: f64,
}

impl fmt::Debug for ClosedLoop {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ClosedLoop")
            .field("domain", &self.cfg.domain)
            .field("seed", &self.cfg.seed)
            .field("pilot", &self.pilot)
            .field("opts", &self.opts)
            .field("frame", &self.frame)
            .finish_non_exhaustive()
    }
}

fn wrap_angle(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

impl DriveOptions {
    /// Checks the fields that do not depend on the road; the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |field: &'static str, value: f64, reason: &str| SimError::InvalidConfig {
            field,
            value: value.to_string(),
            reason: reason.into(),
        };
        if !(self.km.is_finite() && self.km > 0.0 && self.km <= MAX_KM) {
            return Err(bad("km", self.km, &format!("must be in (0, {MAX_KM}] km")));
        }
        if !(self.start_s_m.is_finite() && self.start_s_m >= 0.0) {
            return Err(bad("start_s_m", self.start_s_m, "must be ≥ 0 m"));
        }
        if !(self.start_yaw_deg.is_finite() && self.start_yaw_deg.abs() <= 30.0) {
            return Err(bad(
                "start_yaw_deg",
                self.start_yaw_deg,
                "must be within ±30 degrees of the lane",
            ));
        }
        if !(self.actuator_lag_s.is_finite() && (0.0..=2.0).contains(&self.actuator_lag_s)) {
            return Err(bad("actuator_lag_s", self.actuator_lag_s, "must be 0–2 s"));
        }
        if self.intervention_threshold_m.is_nan() || self.intervention_threshold_m <= 0.0 {
            return Err(bad(
                "intervention_threshold_m",
                self.intervention_threshold_m,
                "must be > 0 m (infinite: no interventions)",
            ));
        }
        if !self.start_offset_m.is_finite() {
            return Err(bad(
                "start_offset_m",
                self.start_offset_m,
                "must be a number",
            ));
        }
        Ok(())
    }
}

/// A closed-loop drive renders at most one camera frame per physics step.
fn check_frame_rate(cfg: &SimConfig) -> Result<(), SimError> {
    if cfg.fps > cfg.physics_hz {
        return Err(SimError::InvalidConfig {
            field: "fps",
            value: cfg.fps.to_string(),
            reason: format!(
                "a closed-loop drive needs at most one camera frame per physics step ({} Hz)",
                cfg.physics_hz
            ),
        });
    }
    Ok(())
}

/// The car's centre must start on the paved carriageway (lanes and shoulders) of `lay`.
fn check_start(lay: &Layout, opts: &DriveOptions) -> Result<(), SimError> {
    let q_centre = lay.lane_centre_q(lay.ego_lane);
    let q_start = q_centre + lay.side * opts.start_offset_m;
    let (q_lo, q_hi) = (-lay.inner_sh, lay.carriageway_w() + lay.outer_sh);
    if !(q_lo..=q_hi).contains(&q_start) {
        return Err(SimError::InvalidConfig {
            field: "start_offset_m",
            value: opts.start_offset_m.to_string(),
            reason: format!(
                "starts off the road: this route's lane centre is {:.2} m from the median-side \
                 paved edge and {:.2} m from the outer one",
                q_centre - q_lo,
                q_hi - q_centre
            ),
        });
    }
    Ok(())
}

/// The reference drive: the driver's own drive from the synth start at speed `v0` (bias as
/// `opts` asks), on the driver stream `rng`, at every physics step (`dt` s) up to 50 m past
/// `end_s`.
fn reference_drive(
    road: &Road,
    lane_d: f64,
    v0: f64,
    mut rng: rand_chacha::ChaCha8Rng,
    opts: &DriveOptions,
    end_s: f64,
    dt: f64,
) -> Vec<Car> {
    let mut d = Driver::new(v0);
    d.with_bias = opts.driver_bias;
    let mut car = Car::on_road(road, START_S, lane_d, v0);
    let mut cars = vec![car];
    while car.s < end_s + 50.0 {
        let (delta, v) = d.step(road, &car, lane_d, &mut rng, dt);
        car = car.advance(road, delta, v, dt);
        cars.push(car);
    }
    cars
}

impl ClosedLoop {
    /// A drive of `opts.km` on the route of `cfg` (its domain, seed, frame rate, physics rate,
    /// camera and conditions; `frames` is ignored), its frames prepared as `preprocess`.
    /// Errors name the field: a length of 0 or below, a start off the carriageway.
    pub fn new(
        cfg: &SimConfig,
        preprocess: &PreprocessConfig,
        opts: &DriveOptions,
        pilot: Pilot,
    ) -> Result<Self, SimError> {
        cfg.validate()?;
        preprocess.validate()?;
        opts.validate()?;
        check_frame_rate(cfg)?;
        let end_s = opts.start_s_m + opts.km * 1000.0;
        // The road and scenery of a `synth` run reaching `end_s` (its length rule: 200 m +
        // 35 m per second of driving + 1,200 m), so the route is the synth drive's road.
        // (Rounded to the micrometre: 0.32 km is 320.00000000000006 m.)
        let length = ((200.0 + end_s + 1200.0) * 1e6).round() / 1e6;
        let (road, scenery) = road_and_scenery(cfg, length);
        let lay = &road.layout;
        let lane_d = lay.d_of_q(lay.lane_centre_q(lay.ego_lane));
        check_start(lay, opts)?;
        let mut driver_rng = cfg.rng(Stream::Driver);
        let dt = 1.0 / cfg.physics_hz;
        // The reference drive: the driver's own drive from the synth start (bias as asked).
        let v0 = Driver::initial_speed(&mut driver_rng);
        let reference = reference_drive(&road, lane_d, v0, driver_rng.clone(), opts, end_s, dt);
        let start_v = if opts.start_s_m == START_S {
            v0
        } else {
            speed_at(&reference, opts.start_s_m)
        };
        let mut car = Car::on_road(&road, opts.start_s_m, lane_d + opts.start_offset_m, start_v);
        car.psi += opts.start_yaw_deg.to_radians();
        let mut driver = Driver::new(start_v);
        driver.with_bias = opts.driver_bias;
        let cam = cfg.camera();
        let mut me = Self {
            view: PreparedView::new(cfg, &cam, preprocess),
            cfg: cfg.clone(),
            opts: opts.clone(),
            pilot,
            road,
            scenery,
            cam,
            preprocess: preprocess.clone(),
            lane_d,
            dt,
            reference,
            driver,
            driver_rng,
            traffic: Traffic::new(cfg.physics_hz),
            traffic_rng: cfg.rng(Stream::Traffic),
            car,
            next: car,
            k: 0,
            frame: 0,
            cmd_delta: car.delta,
            end_s,
            interventions: Vec::new(),
            pending_interventions: 0,
            forced_reset: None,
            current: None,
            frame_car: None,
        };
        me.physics_step();
        Ok(me)
    }

    /// The options of this drive.
    pub fn options(&self) -> &DriveOptions {
        &self.opts
    }

    /// The prepared frame size (width, height).
    pub fn frame_size(&self) -> (u32, u32) {
        (self.preprocess.width, self.preprocess.height)
    }

    /// Lane width of the route, m.
    pub fn lane_width_m(&self) -> f64 {
        self.road.layout.lane_w
    }

    /// Computes `next` from `car` (physics step `k`): traffic, the pilot's road-wheel angle,
    /// the speed, then the motion.
    fn physics_step(&mut self) {
        self.traffic
            .tick(&self.road, self.k, &self.car, &mut self.traffic_rng);
        let (delta, v) = match self.pilot {
            Pilot::Driver => self.driver.step(
                &self.road,
                &self.car,
                self.lane_d,
                &mut self.driver_rng,
                self.dt,
            ),
            Pilot::Model => {
                let delta = if self.opts.actuator_lag_s > 0.0 {
                    let a = 1.0 - (-self.dt / self.opts.actuator_lag_s).exp();
                    self.car.delta + (self.cmd_delta - self.car.delta) * a
                } else {
                    self.cmd_delta
                };
                let v = speed_at(&self.reference, self.car.s + self.car.v * self.dt);
                (delta, v)
            }
        };
        self.next = self.car.advance(&self.road, delta, v, self.dt);
    }

    /// Offset of the car's centre from the lane centre, m.
    fn centre_offset(&self, c: &Car) -> f64 {
        let h = 0.5 * WHEELBASE_M;
        let (x, y) = (c.x + h * c.psi.cos(), c.y + h * c.psi.sin());
        let (_, d) = self.road.project(x, y, c.s + h);
        d - self.lane_d
    }

    fn side_of(&self, offset_m: f64) -> LineSide {
        // The median is at d = 0, on the −side of the lane centre `lane_d = side · q`.
        if offset_m * self.road.layout.side < 0.0 {
            LineSide::Median
        } else {
            LineSide::Shoulder
        }
    }

    /// Whether a car `offset_m` from the lane centre has its centre off the paved carriageway
    /// (or is nowhere: a non-finite offset).
    fn off_road(&self, offset_m: f64) -> bool {
        let lay = &self.road.layout;
        let q = lay.lane_centre_q(lay.ego_lane) + lay.side * offset_m;
        !(-lay.inner_sh..=lay.carriageway_w() + lay.outer_sh).contains(&q)
    }

    /// Why the car at `offset_m` from the lane centre must be reset now, if it must.
    fn reset_reason(&mut self, offset_m: f64) -> Option<InterventionReason> {
        if let Some(r) = self.forced_reset.take() {
            Some(r)
        } else if offset_m.abs() > self.opts.intervention_threshold_m {
            Some(InterventionReason::LeftLane)
        } else if self.off_road(offset_m) || !self.car.s.is_finite() {
            Some(InterventionReason::OffRoad)
        } else {
            None
        }
    }

    /// Moves to physics step `k + 1`, resetting the car when it has left the lane or the road
    /// or its command was not a number.
    fn advance_physics(&mut self) {
        self.car = self.next;
        self.k += 1;
        let off = self.centre_offset(&self.car);
        if let Some(reason) = self.reset_reason(off) {
            let t = self.k as f64 * self.dt;
            self.interventions.push(Intervention {
                t_s: t,
                distance_m: self.car.s - self.opts.start_s_m,
                side: self.side_of(off),
                reason,
            });
            self.pending_interventions += 1;
            let at = reference_at(&self.reference, self.car.s);
            self.car = at;
            self.cmd_delta = at.delta;
            // The driver (Pilot::Driver) keeps its noise state; its bias resets.
            self.driver.reset_bias();
        }
        self.physics_step();
    }

    /// Advances to the next camera frame and returns the car's state there; `None` once the
    /// drive's length is covered.
    pub fn next_frame(&mut self) -> Option<DriveStep> {
        let fps = self.cfg.fps;
        loop {
            let tf = self.frame as f64 / fps;
            let t0 = self.k as f64 * self.dt;
            let t1 = (self.k + 1) as f64 * self.dt;
            if tf < t1 {
                if self.car.s >= self.end_s {
                    self.current = None;
                    self.frame_car = None;
                    return None;
                }
                let f = ((tf - t0) / self.dt).clamp(0.0, 1.0);
                let c = self.car.lerp(&self.next, f);
                let mut vehicles = Vec::new();
                let mut st = frame_state(
                    &self.road,
                    self.lane_d,
                    &c,
                    tf,
                    &self.traffic,
                    &mut vehicles,
                );
                st.vehicles = 0..vehicles.len();
                let off = self.centre_offset(&c);
                let half = 0.5 * (self.road.layout.lane_w - CAR_WIDTH_M);
                let reference = c.pursuit(&self.road, self.lane_d);
                let step = DriveStep {
                    t_s: tf,
                    distance_m: c.s - self.opts.start_s_m,
                    lateral_offset_m: off,
                    heading_error_deg: wrap_angle(c.psi - self.road.pose(c.s)[2]).to_degrees(),
                    speed_mps: c.v,
                    steering_deg: c.steering_deg(),
                    reference_deg: (reference * STEERING_RATIO).to_degrees(),
                    over_line: (off.abs() > half).then(|| self.side_of(off)),
                    interventions: std::mem::take(&mut self.pending_interventions),
                };
                self.current = Some((st, vehicles));
                self.frame_car = Some(FrameCar { car: c, t: tf });
                self.frame += 1;
                return Some(step);
            }
            self.advance_physics();
        }
    }

    /// Renders the current frame (the one [`next_frame`](Self::next_frame) last returned) as
    /// `synth_to_steer` would; `None` before the first frame or after the last.
    pub fn render(&self) -> Option<PreparedFrame> {
        let mut frame = PreparedFrame {
            rgb: Vec::new(),
            yuv: Vec::new(),
            width: 0,
            height: 0,
        };
        self.render_into(&mut frame).then_some(frame)
    }

    /// [`render`](Self::render) into `out`, reusing its buffers: once they have the frame's
    /// size, a frame allocates nothing. `false` (and `out` unchanged) before the first frame
    /// or after the last.
    pub fn render_into(&self, out: &mut PreparedFrame) -> bool {
        let Some((st, vehicles)) = self.current.as_ref() else {
            return false;
        };
        let scene = scene_of(&self.cfg, self.cam, &self.road, &self.scenery);
        self.view
            .render_into(&scene, st, vehicles, &mut out.rgb, &mut out.yuv);
        out.width = self.preprocess.width;
        out.height = self.preprocess.height;
        true
    }

    /// The pilot's steering-wheel command after the current frame, degrees, positive = left;
    /// held until the next frame. Ignored when the driver steers. A command that is not a
    /// number is an intervention ([`InterventionReason::NanSteering`]): the car keeps its
    /// wheel angle to the next physics step and is reset there.
    pub fn command(&mut self, steering_deg: f64) {
        if self.pilot == Pilot::Model {
            if !steering_deg.is_finite() {
                self.forced_reset = Some(InterventionReason::NanSteering);
                return;
            }
            self.cmd_delta = (steering_deg / STEERING_RATIO).to_radians();
            // The rest of the physics step in flight (from the frame's time to step k + 1)
            // runs again from the frame's state with the new command.
            if let Some(c) = self.frame_car {
                let t1 = (self.k + 1) as f64 * self.dt;
                let rest = t1 - c.t;
                let mut car = c.car;
                let delta = if self.opts.actuator_lag_s > 0.0 {
                    let a = 1.0 - (-rest / self.opts.actuator_lag_s).exp();
                    car.delta + (self.cmd_delta - car.delta) * a
                } else {
                    car.delta = self.cmd_delta;
                    self.cmd_delta
                };
                if rest > 0.0 {
                    self.next = car.advance(&self.road, delta, self.next.v, rest);
                }
            }
        }
    }

    /// Every intervention so far.
    pub fn interventions(&self) -> &[Intervention] {
        &self.interventions
    }
}

/// Linear interpolation in the reference drive by arc length.
fn reference_at(reference: &[Car], s: f64) -> Car {
    let i = reference.partition_point(|c| c.s <= s);
    if i == 0 {
        return reference[0];
    }
    if i >= reference.len() {
        return *reference.last().expect("a reference drive has states");
    }
    let (a, b) = (&reference[i - 1], &reference[i]);
    let f = if b.s > a.s {
        (s - a.s) / (b.s - a.s)
    } else {
        0.0
    };
    a.lerp(b, f)
}

fn speed_at(reference: &[Car], s: f64) -> f64 {
    reference_at(reference, s).v
}

/// The lag constant of the human driver, s (the labels are its wheel angle after this lag).
pub const DRIVER_LAG_S: f64 = TAU_LAG_S;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Domain;

    fn cfg(domain: Domain, seed: u64, fps: f64) -> SimConfig {
        SimConfig {
            domain,
            seed,
            fps,
            ..SimConfig::default()
        }
    }

    fn drive(
        c: &SimConfig,
        opts: &DriveOptions,
        pilot: Pilot,
        mut steer: impl FnMut(usize, &DriveStep) -> f64,
    ) -> (Vec<DriveStep>, Vec<Intervention>) {
        let mut cl = ClosedLoop::new(c, &PreprocessConfig::default(), opts, pilot).unwrap();
        let mut steps = Vec::new();
        while let Some(s) = cl.next_frame() {
            let deg = steer(steps.len(), &s);
            cl.command(deg);
            steps.push(s);
        }
        (steps, cl.interventions().to_vec())
    }

    #[test]
    fn the_driver_pilot_is_the_synth_drive() {
        let c = SimConfig {
            frames: 300,
            ..cfg(Domain::LeftHand, 3, 26.0)
        };
        let labels = crate::steering_deg(&c).unwrap();
        let opts = DriveOptions {
            km: 0.3,
            ..DriveOptions::default()
        };
        let (steps, iv) = drive(&c, &opts, Pilot::Driver, |_, _| 0.0);
        assert!(iv.is_empty());
        assert!(steps.len() > 250, "{}", steps.len());
        for (s, l) in steps.iter().zip(&labels) {
            assert!(
                (s.steering_deg - *l as f64).abs() < 1e-4,
                "{} vs {l}",
                s.steering_deg
            );
        }
    }

    /// Worst |lateral offset| difference over the first `secs` of two drives.
    fn worst_gap(a: &[DriveStep], b: &[DriveStep], secs: f64) -> f64 {
        a.iter()
            .zip(b)
            .take_while(|(x, _)| x.t_s <= secs)
            .map(|(x, y)| (x.lateral_offset_m - y.lateral_offset_m).abs())
            .fold(0.0, f64::max)
    }

    /// Replays `synth`'s labels of the route at `fps` through the loop (no interventions).
    fn replay(domain: Domain, seed: u64, fps: f64, secs: f64) -> (Vec<DriveStep>, Vec<DriveStep>) {
        let c = SimConfig {
            frames: (fps * secs) as usize + 2,
            ..cfg(domain, seed, fps)
        };
        let labels = crate::steering_deg(&c).unwrap();
        let opts = DriveOptions {
            km: secs * 34.0 / 1000.0,
            intervention_threshold_m: f64::INFINITY,
            ..DriveOptions::default()
        };
        let (truth, _) = drive(&c, &opts, Pilot::Driver, |_, _| 0.0);
        let (replayed, _) = drive(&c, &opts, Pilot::Model, |i, _| {
            labels.get(i).copied().unwrap_or(0.0) as f64
        });
        (truth, replayed)
    }

    #[test]
    fn replaying_the_labels_reproduces_the_path() {
        // At the physics rate a held label is exactly the wheel angle of its step: the loop
        // adds no delay, and the path is reproduced to float precision over 50 s.
        let (truth, replayed) = replay(Domain::RightHand, 1, 100.0, 50.0);
        assert!(truth.len() >= 4900 && replayed.len() >= 4900);
        let gap = worst_gap(&truth, &replayed, 50.0);
        assert!(gap < 1e-3, "{gap} m");
        // At the study's 26 fps the zero-order hold itself lags the recorded wheel by half a
        // frame, and an open-loop replay integrates that: within a few centimetres over 5 s
        // (measured: 3–4 mm; 8 cm after 10 s on a curve entry).
        for (domain, seed) in [(Domain::RightHand, 1), (Domain::LeftHand, 2)] {
            let (truth, replayed) = replay(domain, seed, 26.0, 6.0);
            let gap = worst_gap(&truth, &replayed, 5.0);
            assert!(gap < 0.02, "{domain}: {gap} m");
        }
    }

    #[test]
    fn the_reference_driver_drives_without_interventions() {
        for (domain, seed) in [(Domain::RightHand, 1001), (Domain::LeftHand, 1002)] {
            let c = cfg(domain, seed, 26.0);
            let (steps, iv) = drive(&c, &DriveOptions::default(), Pilot::Driver, |_, _| 0.0);
            assert!(iv.is_empty(), "{domain}: {iv:?}");
            let last = steps.last().unwrap();
            assert!(last.distance_m > 990.0, "{}", last.distance_m);
        }
    }

    #[test]
    fn a_constant_zero_model_leaves_the_lane_on_curves() {
        // Seed 4's first km has curves both ways.
        let c = cfg(Domain::LeftHand, 4, 26.0);
        let (steps, iv) = drive(&c, &DriveOptions::default(), Pilot::Model, |_, _| 0.0);
        assert!(iv.len() >= 2, "{} interventions", iv.len());
        let elapsed = steps.len() as f64 / 26.0;
        let autonomy = crate::drive_metrics::autonomy_pct(iv.len() as u64, elapsed, 6.0);
        assert!(autonomy < 80.0, "{autonomy}");
        // After every reset the car is back near the lane centre.
        for w in steps.windows(2) {
            if w[1].interventions > 0 {
                assert!(w[1].lateral_offset_m.abs() < 1.0, "{:?}", w[1]);
            }
        }
    }

    #[test]
    fn a_command_that_is_not_a_number_is_an_intervention_and_the_drive_goes_on() {
        let c = cfg(Domain::LeftHand, 7, 26.0);
        let opts = DriveOptions {
            km: 0.2,
            ..DriveOptions::default()
        };
        let (steps, iv) = drive(&c, &opts, Pilot::Model, |i, s| {
            if i == 30 || i == 31 {
                f64::NAN
            } else {
                -2.0 * s.lateral_offset_m
            }
        });
        assert!(steps.last().unwrap().distance_m > 190.0);
        let nan: Vec<_> = iv
            .iter()
            .filter(|i| i.reason == InterventionReason::NanSteering)
            .collect();
        assert_eq!(nan.len(), 2, "{iv:?}");
        assert!((nan[0].t_s - 30.0 / 26.0).abs() < 0.011, "{:?}", nan[0]);
        let m = crate::drive_metrics::DriveMetrics::of(&steps, &iv, 26.0, 6.0);
        assert_eq!(m.interventions_nan_steering, 2);
    }

    #[test]
    fn a_car_leaving_the_road_is_reset_even_without_a_lane_threshold() {
        // Hard left with no lane threshold: the car crosses the paved edge, is reset there
        // (off the road), and keeps driving.
        let c = cfg(Domain::LeftHand, 4, 26.0);
        let opts = DriveOptions {
            km: 0.3,
            intervention_threshold_m: f64::INFINITY,
            ..DriveOptions::default()
        };
        let (steps, iv) = drive(&c, &opts, Pilot::Model, |_, _| 20.0);
        assert!(steps.last().unwrap().distance_m > 290.0);
        assert!(iv.len() >= 2, "{iv:?}");
        assert!(iv.iter().all(|i| i.reason == InterventionReason::OffRoad));
        assert!(steps.iter().all(|s| s.lateral_offset_m.abs() < 12.0));
    }

    #[test]
    fn interventions_written_before_reasons_read_as_lane_departures() {
        let old = r#"{"t_s": 1.5, "distance_m": 40.0, "side": "median"}"#;
        let i: Intervention = serde_json::from_str(old).unwrap();
        assert_eq!(i.reason, InterventionReason::LeftLane);
        let text = serde_json::to_string(&Intervention {
            reason: InterventionReason::NanSteering,
            ..i
        })
        .unwrap();
        assert!(text.contains(r#""reason":"nan-steering""#), "{text}");
    }

    #[test]
    fn the_same_route_gives_the_same_drive() {
        let c = cfg(Domain::LeftHand, 7, 26.0);
        let opts = DriveOptions {
            km: 0.2,
            ..DriveOptions::default()
        };
        let steer = |_: usize, s: &DriveStep| -2.0 * s.lateral_offset_m;
        assert_eq!(
            drive(&c, &opts, Pilot::Model, steer),
            drive(&c, &opts, Pilot::Model, steer)
        );
    }

    #[test]
    fn bad_options_name_the_field() {
        let c = cfg(Domain::LeftHand, 1, 26.0);
        let pre = PreprocessConfig::default();
        for (opts, field) in [
            (
                DriveOptions {
                    km: 0.0,
                    ..DriveOptions::default()
                },
                "km",
            ),
            (
                DriveOptions {
                    km: -1.0,
                    ..DriveOptions::default()
                },
                "km",
            ),
            (
                DriveOptions {
                    start_offset_m: 9.0,
                    ..DriveOptions::default()
                },
                "start_offset_m",
            ),
            (
                DriveOptions {
                    start_yaw_deg: 80.0,
                    ..DriveOptions::default()
                },
                "start_yaw_deg",
            ),
        ] {
            let e = ClosedLoop::new(&c, &pre, &opts, Pilot::Model)
                .unwrap_err()
                .to_string();
            assert!(e.contains(field), "{e}");
        }
    }

    #[test]
    fn rendered_frames_match_synth_to_steer() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("d.steer");
        // 20 frames at 2 fps: a synth run of 10 s, whose road and scenery are those of a
        // drive to 30 m + 320 m = 35 m/s · 10 s.
        let c = SimConfig {
            frames: 20,
            ..cfg(Domain::RightHand, 3, 2.0)
        };
        let opts = DriveOptions {
            km: 0.32,
            ..DriveOptions::default()
        };
        crate::synth_to_steer(
            &c,
            &out,
            &PreprocessConfig::default(),
            &steerlab_data::SplitOptions::default(),
            &|_| {},
        )
        .unwrap();
        let ds = steerlab_data::SteerDataset::open(&out).unwrap();
        let mut cl =
            ClosedLoop::new(&c, &PreprocessConfig::default(), &opts, Pilot::Driver).unwrap();
        for i in 0..6 {
            cl.next_frame().unwrap();
            let f = cl.render().unwrap();
            // (Not assert_eq!: a frame is 40,000 bytes.)
            let n = f
                .yuv
                .iter()
                .zip(ds.image(i))
                .filter(|(a, b)| a != b)
                .count();
            let first = f.yuv.iter().zip(ds.image(i)).position(|(a, b)| a != b);
            assert!(n == 0, "frame {i}: {n} bytes differ, first {first:?}");
        }
    }
}
