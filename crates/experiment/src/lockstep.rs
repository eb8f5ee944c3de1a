//! Lockstep driving: the cars of one model step together. Each step every car still driving
//! moves to its next camera frame and renders it, spread over the job's threads
//! ([`steerlab_sim::fleet::Fleet`]); then the model predicts all their frames in batched
//! forward passes of exactly [`DRIVE_BATCH`] rows each ([`BatchPredictor`]; more cars run in
//! several such passes), and each car takes its command. A car whose route (or trial) ends
//! drops out; the others go on.
//!
//! A car's drive depends on its own frames only: the forward pass has the same shape whether
//! it is alone or with many (its row's bits do not depend on the other rows: the
//! batch-invariance test of [`BatchPredictor`]), and its physics and rendering are its own.
//! So a route's `drive.csv` and `drive.json` are the same bytes whether it is driven alone or
//! with others (the test of `drive_fleet`).

use std::sync::atomic::{AtomicBool, Ordering};

use steerlab_data::PreprocessConfig;
use steerlab_nn::{BatchPredictor, DRIVE_BATCH, SteeringModel};
use steerlab_sim::fleet::Fleet;
use steerlab_sim::{
    ClosedLoop, DriveOptions, DriveStep, Intervention, Pilot, PreparedFrame, SimConfig,
};

use crate::drive::RECOVERY_HOLD_S;
use crate::error::{Result, bail};

/// A car of a lockstep drive.
pub(crate) trait FleetCar: Send {
    /// Moves to the next camera frame and renders it; `false` once the car is done (it drops
    /// out of the fleet).
    fn advance(&mut self) -> bool;
    /// The frame the last [`FleetCar::advance`] rendered.
    fn frame(&self) -> &PreparedFrame;
    /// The model's steering for that frame, degrees.
    fn command(&mut self, steering_deg: f64);
}

/// Drives `cars` in lockstep until every one is done; `after(car, deg)` sees each command
/// (in the cars' order). `Ok(false)`: stopped by `stop` first (the frames of the step in
/// flight are not commanded).
pub(crate) fn run<C: FleetCar>(
    cars: &mut [C],
    predictor: &mut BatchPredictor<'_>,
    fleet: &Fleet,
    stop: Option<&AtomicBool>,
    after: &mut dyn FnMut(&C, f64) -> Result<()>,
) -> Result<bool> {
    let mut active: Vec<&mut C> = cars.iter_mut().collect();
    loop {
        advance(&mut active, fleet);
        if active.is_empty() {
            return Ok(true);
        }
        if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            return Ok(false);
        }
        command(&mut active, predictor, after)?;
    }
}

/// Moves every car of `active` to its next frame on the fleet's threads; the cars that are
/// done drop out.
fn advance<C: FleetCar>(active: &mut Vec<&mut C>, fleet: &Fleet) {
    let going = fleet.map(active, |c| c.advance());
    let mut i = 0;
    active.retain(|_| {
        i += 1;
        going[i - 1]
    });
}

/// The model's commands for the frames of `active`, in forward passes of [`DRIVE_BATCH`].
fn command<C: FleetCar>(
    active: &mut [&mut C],
    predictor: &mut BatchPredictor<'_>,
    after: &mut dyn FnMut(&C, f64) -> Result<()>,
) -> Result<()> {
    let mut degrees = [0.0f64; DRIVE_BATCH];
    for chunk in active.chunks_mut(DRIVE_BATCH) {
        let n = chunk.len();
        {
            let frames: Vec<&[u8]> = chunk.iter().map(|c| c.frame().yuv.as_slice()).collect();
            degrees[..n].copy_from_slice(predictor.predict_deg(&frames)?);
        }
        for (c, &deg) in chunk.iter_mut().zip(&degrees[..n]) {
            c.command(deg);
            after(c, deg)?;
        }
    }
    Ok(())
}

/// Model drives of several routes that the caller steps (benchmarks and profiles:
/// [`LockstepDrives::step`]); `steerlab drive` and the study drive with
/// [`crate::drive::drive_fleet`].
pub struct LockstepDrives<'m> {
    cars: Vec<ModelCar>,
    done: Vec<bool>,
    predictor: BatchPredictor<'m>,
    fleet: Fleet,
}

impl std::fmt::Debug for LockstepDrives<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LockstepDrives")
            .field("cars", &self.cars.len())
            .field("fleet", &self.fleet)
            .finish_non_exhaustive()
    }
}

/// Time one lockstep step took, by phase.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepTimes {
    /// Physics, traffic and rendering of every car (on the fleet's threads).
    pub advance: std::time::Duration,
    /// Copying the frames in, normalising, the forward passes and the commands.
    pub infer: std::time::Duration,
}

impl<'m> LockstepDrives<'m> {
    /// `model` drives each route `(sim, opts)` of `routes` (frames prepared as `pre`), its
    /// batches on `device`, over `threads` threads.
    pub fn new(
        model: &'m SteeringModel,
        pre: &PreprocessConfig,
        routes: &[(SimConfig, DriveOptions)],
        device: tch::Device,
        threads: usize,
    ) -> Result<Self> {
        let fleet = Fleet::new(threads)?;
        let mut cars = Vec::with_capacity(routes.len());
        for (sim, opts) in routes {
            cars.push(ModelCar::new(ClosedLoop::new(
                sim,
                pre,
                opts,
                Pilot::Model,
            )?));
        }
        Ok(Self {
            done: vec![false; cars.len()],
            cars,
            predictor: BatchPredictor::new(model, device),
            fleet,
        })
    }

    /// One step of every car still driving; the cars still driving after it and the time by
    /// phase.
    pub fn step(&mut self) -> Result<(usize, StepTimes)> {
        let t0 = std::time::Instant::now();
        let mut active: Vec<(&mut ModelCar, &mut bool)> = self
            .cars
            .iter_mut()
            .zip(self.done.iter_mut())
            .filter(|(_, d)| !**d)
            .collect();
        let going = self.fleet.map(&mut active, |(c, _)| c.advance());
        let mut live: Vec<&mut ModelCar> = Vec::with_capacity(active.len());
        for ((c, d), g) in active.into_iter().zip(going) {
            *d = !g;
            if g {
                live.push(c);
            }
        }
        let t1 = std::time::Instant::now();
        command(&mut live, &mut self.predictor, &mut |_, _| Ok(()))?;
        let times = StepTimes {
            advance: t1 - t0,
            infer: t1.elapsed(),
        };
        Ok((live.len(), times))
    }
}

/// A model's drive of one route.
pub(crate) struct ModelCar {
    cl: ClosedLoop,
    current: Option<(DriveStep, PreparedFrame)>,
    steps: Vec<(DriveStep, f64)>,
}

impl ModelCar {
    pub(crate) fn new(cl: ClosedLoop) -> Self {
        Self {
            cl,
            current: None,
            steps: Vec::new(),
        }
    }

    /// The current frame's step and picture, and the interventions so far.
    pub(crate) fn current(&self) -> Option<(&DriveStep, &PreparedFrame, usize)> {
        let (s, f) = self.current.as_ref()?;
        Some((s, f, self.cl.interventions().len()))
    }

    /// Its frames with the model's commands, and its interventions.
    pub(crate) fn finish(self) -> (Vec<(DriveStep, f64)>, Vec<Intervention>) {
        (self.steps, self.cl.interventions().to_vec())
    }
}

impl FleetCar for ModelCar {
    fn advance(&mut self) -> bool {
        self.current = self.cl.next_frame().map(|step| {
            let frame = self.cl.render().expect("a frame after next_frame");
            (step, frame)
        });
        self.current.is_some()
    }

    fn frame(&self) -> &PreparedFrame {
        &self
            .current
            .as_ref()
            .expect("a car commanded after a frame")
            .1
    }

    fn command(&mut self, steering_deg: f64) {
        self.cl.command(steering_deg);
        let (step, _) = self
            .current
            .as_ref()
            .expect("a car commanded after a frame");
        self.steps.push((*step, steering_deg));
    }
}

/// One recovery trial: back once the car's centre is inside `within_m` of the lane centre by
/// `within_s` and still inside [`RECOVERY_HOLD_S`] later (a car that only swings through the
/// centre has not recovered); over at the first intervention or when the time is up.
pub(crate) struct RecoveryCar {
    cl: ClosedLoop,
    within_m: f64,
    within_s: f64,
    /// Render frames (the model steers) or not (the driver does).
    render: bool,
    entered: Option<f64>,
    back: Option<f64>,
    frame: Option<PreparedFrame>,
}

impl RecoveryCar {
    pub(crate) fn new(cl: ClosedLoop, within_m: f64, within_s: f64, render: bool) -> Self {
        Self {
            cl,
            within_m,
            within_s,
            render,
            entered: None,
            back: None,
            frame: None,
        }
    }

    /// The trial driven to its end without a model (the driver steers).
    pub(crate) fn run_alone(mut self) -> Option<f64> {
        while self.advance() {}
        self.back
    }

    /// When it entered the band for good (`None`: not recovered).
    pub(crate) fn time_back(&self) -> Option<f64> {
        self.back
    }
}

impl FleetCar for RecoveryCar {
    fn advance(&mut self) -> bool {
        let Some(step) = self.cl.next_frame() else {
            return false;
        };
        if !self.cl.interventions().is_empty() {
            return false;
        }
        if step.lateral_offset_m.abs() <= self.within_m {
            let t = *self.entered.get_or_insert(step.t_s);
            if step.t_s - t >= RECOVERY_HOLD_S {
                self.back = Some(t);
                return false;
            }
        } else {
            self.entered = None;
            if step.t_s > self.within_s {
                return false;
            }
        }
        if self.render {
            self.frame = self.cl.render();
        }
        true
    }

    fn frame(&self) -> &PreparedFrame {
        self.frame
            .as_ref()
            .expect("a rendering trial commanded after a frame")
    }

    fn command(&mut self, steering_deg: f64) {
        self.cl.command(steering_deg);
    }
}

/// Resident memory of this process, bytes (`/proc/self/statm`; `None` elsewhere).
pub(crate) fn resident_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}

/// Refuses to drive `cars` cars at once when they need more than the memory free: `per_car`
/// bytes each (measured from the first), `free` the `(free, total)` bytes of the host (as
/// training reports them; `None`: unknown, no check). The error names the cars, the batch
/// they are predicted in and the free memory.
pub(crate) fn check_memory(cars: usize, per_car: u64, free: Option<(u64, u64)>) -> Result<()> {
    let Some((free, total)) = free else {
        return Ok(());
    };
    let need = per_car.saturating_mul(cars as u64);
    if need > free {
        let gib = steerlab_nn::memory::gib;
        bail!(
            "driving {cars} cars at once (forward passes of {DRIVE_BATCH} frames, {} batches \
             a step) needs about {} ({} a car), but only {} of {} is free: drive fewer routes \
             at once",
            cars.div_ceil(DRIVE_BATCH),
            gib(need),
            gib(per_car),
            gib(free),
            gib(total)
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fleet_that_does_not_fit_names_the_cars_the_batch_and_the_free_memory() {
        let gb = 1u64 << 30;
        let e = check_memory(400, gb / 4, Some((10 * gb, 16 * gb)))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("400 cars")
                && e.contains(&format!("forward passes of {DRIVE_BATCH} frames"))
                && e.contains("100.0 GiB")
                && e.contains("10.0 GiB of 16.0 GiB is free"),
            "{e}"
        );
        assert!(check_memory(20, gb / 4, Some((10 * gb, 16 * gb))).is_ok());
        assert!(check_memory(400, gb, None).is_ok());
    }
}
