//! Lockstep driving: many closed loops ([`crate::ClosedLoop`]) stepped together, their work
//! (physics, traffic, rendering) spread over a fixed number of threads, so that a caller can
//! give all their frames to one batched forward pass per step.
//!
//! [`Fleet`] is the thread pool of such a drive: [`Fleet::map`] runs a closure on every item
//! of a slice (a car) on the pool and returns the results in the slice's order. A car's
//! work depends on the car alone, so the results do not depend on the number of threads or
//! on which other cars share the step.

use rayon::prelude::*;

use crate::SimError;

/// The threads of a lockstep drive.
pub struct Fleet {
    pool: rayon::ThreadPool,
    threads: usize,
}

impl std::fmt::Debug for Fleet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fleet")
            .field("threads", &self.threads)
            .finish()
    }
}

impl Fleet {
    /// A pool of `threads` threads (at least 1).
    pub fn new(threads: usize) -> Result<Self, SimError> {
        let threads = threads.max(1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("steerlab-fleet-{i}"))
            .build()
            .map_err(|e| SimError::InvalidConfig {
                field: "threads",
                value: threads.to_string(),
                reason: format!("cannot start the lockstep threads: {e}"),
            })?;
        Ok(Self { pool, threads })
    }

    /// Threads of the pool.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// `f` of every item of `items`, on the pool, in the items' order.
    pub fn map<T, R, F>(&self, items: &mut [T], f: F) -> Vec<R>
    where
        T: Send,
        R: Send,
        F: Fn(&mut T) -> R + Sync + Send,
    {
        self.pool.install(|| items.par_iter_mut().map(f).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ClosedLoop, Domain, DriveOptions, Pilot, SimConfig};
    use steerlab_data::PreprocessConfig;

    #[test]
    fn cars_stepped_on_a_pool_render_what_they_render_alone() {
        let pre = PreprocessConfig::default();
        let opts = DriveOptions {
            km: 0.02,
            ..DriveOptions::default()
        };
        let car = |seed| {
            let sim = SimConfig {
                domain: Domain::LeftHand,
                seed,
                fps: 26.0,
                ..SimConfig::default()
            };
            ClosedLoop::new(&sim, &pre, &opts, Pilot::Model).unwrap()
        };
        let mut alone = car(1002);
        let mut cars: Vec<ClosedLoop> = [1001, 1002, 1003].map(car).into();
        let fleet = Fleet::new(2).unwrap();
        for _ in 0..5 {
            let frames = fleet.map(&mut cars, |c| {
                c.next_frame().unwrap();
                let f = c.render().unwrap();
                c.command(1.0);
                f
            });
            alone.next_frame().unwrap();
            assert_eq!(frames[1], alone.render().unwrap());
            alone.command(1.0);
            assert_ne!(frames[0], frames[1]);
        }
    }
}
