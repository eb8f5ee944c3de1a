//! One side's data (`[source]`, `[target]`): a prepared `.steer` file of the user's, or a
//! simulated recording, and its held-out test routes.

use std::ops::Bound::{Excluded, Included};
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::check::{ConfigError, ensure, in_range};
use super::seeds::validate_seeds;

/// One side's data: a prepared `.steer` file of the user's, or a simulated recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DataConfig {
    /// A prepared `.steer` file to use instead of the simulator (its stored splits are used).
    pub steer: Option<PathBuf>,
    /// Driving side of a simulated side's world (`right-hand`, `left-hand`); absent: the
    /// side's own (the source right-hand, the target left-hand).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub side: Option<steerlab_sim::Domain>,
    /// Look of a simulated side's world (`us`, `au`); absent: its driving side's own (us for
    /// right-hand, au for left-hand).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub look: Option<steerlab_sim::Look>,
    /// Simulated frames before selection.
    pub frames: usize,
    /// Frame rate of the simulated recording.
    pub fps: f64,
    /// Simulator seed.
    pub sim_seed: u64,
    /// Frames kept by selection by steering variation (none: keep all).
    pub select: Option<usize>,
    /// Smallest gap between selected frames, seconds.
    pub min_gap_s: f64,
    /// Train / val / test shares.
    pub split: [f64; 3],
    /// Split block length, seconds.
    pub block_s: f64,
    /// Harder road and light conditions of a simulated side (grain, cracks, patches, faded
    /// markings, shadows, glare, wet road, dusk; each 0–1, 0 = off, the default).
    pub conditions: steerlab_sim::Conditions,
    /// Held-out simulated routes that form the test set of a simulated side (then its own
    /// drive should be split train / val only). `None`: the test set is the drive's test split.
    pub test_routes: Option<TestRoutes>,
    /// Recovery views of a simulated side's drive (NVIDIA's viewpoint augmentation, rendered
    /// exactly; `steerlab_sim::recovery`): off by default, the paper's method, and then
    /// omitted from the printed configuration. Never added to the held-out test routes; not
    /// combinable with `select` (selection by steering variation would favour the views).
    #[serde(skip_serializing_if = "steerlab_sim::RecoveryViews::is_off")]
    pub recovery: steerlab_sim::RecoveryViews,
}

/// Held-out simulated routes: one short drive per road seed, each selected by steering
/// variation at the density of the side's own drive (`select` / `frames`). A route is the
/// test set's resampling unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestRoutes {
    /// Simulator seed of every route (its road, scenery and driver).
    pub road_seeds: Vec<u64>,
    /// Length of every route, seconds.
    pub seconds: f64,
}

impl TestRoutes {
    /// `count` routes of `seconds` with road seeds `first, first + 1, …`.
    pub fn consecutive(first: u64, count: u64, seconds: f64) -> Self {
        Self {
            road_seeds: (first..first + count).collect(),
            seconds,
        }
    }

    /// Checks the routes of the table `key` (`target.test_routes`, `ablation.routes`),
    /// recorded at `fps`: at least one road seed, distinct, and routes of at least 2 frames
    /// (and at most 10 h), else `seconds_reason`.
    pub fn validate(&self, key: &str, fps: f64, seconds_reason: &str) -> Result<(), ConfigError> {
        let seeds = format!("{key}.road_seeds");
        ensure(
            !self.road_seeds.is_empty(),
            &seeds,
            "[]",
            "list at least one route seed",
        )?;
        validate_seeds(&seeds, &self.road_seeds)?;
        let s = self.seconds;
        ensure(
            s.is_finite() && s * fps >= 2.0 && s <= 36_000.0,
            format!("{key}.seconds"),
            s,
            seconds_reason,
        )
    }
}

impl DataConfig {
    /// The simulator settings of this side (its `side`, or `domain` when it sets none, and
    /// its `look`), or `None` when it is the user's `.steer` file: what `steerlab experiment`
    /// simulates, and what the report re-simulates.
    pub fn sim_config(&self, domain: steerlab_sim::Domain) -> Option<steerlab_sim::SimConfig> {
        self.steer.is_none().then(|| {
            let side = self.side.unwrap_or(domain);
            steerlab_sim::SimConfig {
                domain: side,
                frames: self.frames,
                fps: self.fps,
                seed: self.sim_seed,
                conditions: self.conditions.clone(),
                recovery: self.recovery.clone(),
                ..steerlab_sim::SimConfig::default()
            }
            .with_look(self.look.unwrap_or(side.default_look()))
        })
    }

    /// Checks this side's settings, every key under `side` (`source`, `target`); the first
    /// bad one is returned.
    pub fn validate(&self, side: &str) -> Result<(), ConfigError> {
        let key = |k: &str| format!("{side}.{k}");
        let simulated = self.steer.is_none();
        if simulated {
            in_range(key("frames"), self.frames, 2.., "must be at least 2 frames")?;
        }
        let fps = (Excluded(0.0), Included(1000.0));
        in_range(key("fps"), self.fps, fps, "must be in (0, 1000]")?;
        if let Some(n) = self.select {
            in_range(key("select"), n, 1.., "must be at least 1 frame")?;
            if simulated {
                let more = format!("is more than the {} simulated frames", self.frames);
                in_range(key("select"), n, ..=self.frames, more)?;
            }
        }
        self.conditions.validate().map_err(|e| {
            ConfigError::new(key(&format!("conditions.{}", e.key)), e.value, e.reason)
        })?;
        self.recovery
            .check()
            .map_err(|(field, value, reason)| ConfigError::new(key(field), value, reason))?;
        self.validate_recovery(side)?;
        if let Some(r) = &self.test_routes {
            self.validate_test_routes(r, side)?;
        }
        let gap = "must be a non-negative number of seconds";
        in_range(key("min_gap_s"), self.min_gap_s, 0.0.., gap)?;
        self.validate_split(side)
    }

    /// Recovery views are the simulator's, and not combinable with selection.
    fn validate_recovery(&self, side: &str) -> Result<(), ConfigError> {
        if self.recovery.is_off() {
            return Ok(());
        }
        let (key, share) = (format!("{side}.recovery.share"), self.recovery.share);
        ensure(
            self.steer.is_none(),
            &key,
            share,
            "recovery views are rendered by the simulator: a user's .steer has none to add; remove recovery or steer",
        )?;
        match self.select {
            Some(n) => Err(ConfigError::new(
                key,
                share,
                format!(
                    "is not combinable with select = {n}: selection by steering variation would favour the recovery views; remove one"
                ),
            )),
            None => Ok(()),
        }
    }

    /// Held-out test routes are simulated, and the drive then has no test share.
    fn validate_test_routes(&self, r: &TestRoutes, side: &str) -> Result<(), ConfigError> {
        ensure(
            self.steer.is_none(),
            format!("{side}.test_routes"),
            "(table)",
            "a user's .steer keeps its own test split; remove test_routes",
        )?;
        if self.split[2] > 0.0 {
            return Err(ConfigError::new(
                format!("{side}.split"),
                format!("{:?}", self.split),
                "with test_routes the drive is split train / val only: give a test share of 0, e.g. [0.85, 0.15, 0.0]",
            ));
        }
        r.validate(
            &format!("{side}.test_routes"),
            self.fps,
            "must give every route at least 2 frames (and at most 10 h)",
        )
    }

    /// The split's shares and block length (the data crate's rule), naming `block_s` when
    /// the block length is what is wrong.
    fn validate_split(&self, side: &str) -> Result<(), ConfigError> {
        let split = steerlab_data::SplitOptions {
            fractions: self.split,
            block_s: self.block_s,
        };
        split.validate().map_err(|e| {
            if self.block_s.is_finite() && self.block_s > 0.0 {
                ConfigError::new(
                    format!("{side}.split"),
                    format!("{:?}", self.split),
                    e.to_string(),
                )
            } else {
                ConfigError::new(format!("{side}.block_s"), self.block_s, e.to_string())
            }
        })
    }
}

impl Default for DataConfig {
    fn default() -> Self {
        Self {
            steer: None,
            side: None,
            look: None,
            frames: 3000,
            fps: 10.0,
            sim_seed: 1,
            select: None,
            min_gap_s: 0.1,
            split: [0.7, 0.15, 0.15],
            block_s: 15.0,
            conditions: steerlab_sim::Conditions::default(),
            test_routes: None,
            recovery: steerlab_sim::RecoveryViews::default(),
        }
    }
}
