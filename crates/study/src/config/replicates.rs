//! Replicates: `replicates` (how many trained models each architecture's cells get),
//! `vary` (what a replicate varies: its world, or only the initialisation and batch order),
//! `--replicates`, and the world seeds derived from a replicate.
//!
//! A replicate `r = 1 … N` is trained with seed `r`. With `vary = "world"` it also simulates
//! its own source and target drives: the simulator seed of side `c` is
//! `c.sim_seed + WORLD_STRIDE · (r − 1)`, so replicate 1 drives the configured world and every
//! other replicate a new road, scenery and driver. The held-out test routes stay one set,
//! shared by every replicate and strategy, so comparisons stay paired.

use serde::{Deserialize, Serialize};
use steerlab_spec::Arch;

use super::ExperimentConfig;
use super::check::{ConfigError, ensure};
use crate::strategy::Side;

/// The distance between the simulator seeds of two consecutive replicates' worlds: far above
/// every route seed the presets use (1001–1030), so derived worlds and routes stay apart
/// (checked by [`ExperimentConfig::validate`]).
pub const WORLD_STRIDE: u64 = 1_000_000;

/// The most replicates an architecture may get.
pub const MAX_REPLICATES: u64 = 1000;

/// `replicates = N` (every architecture) or `replicates = { pilotnet = N, resnet18 = M }`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged, try_from = "ReplicatesRepr")]
pub enum Replicates {
    /// The same count for every architecture.
    All(u64),
    /// A count per architecture.
    PerArch(ReplicateCounts),
}

/// What a `replicates` value reads as, before its architecture names are checked.
#[derive(Deserialize)]
#[serde(untagged)]
enum ReplicatesRepr {
    All(u64),
    PerArch(std::collections::BTreeMap<String, u64>),
    Other(toml::Value),
}

impl TryFrom<ReplicatesRepr> for Replicates {
    type Error = String;

    fn try_from(r: ReplicatesRepr) -> Result<Self, String> {
        match r {
            ReplicatesRepr::All(n) => Ok(Replicates::All(n)),
            ReplicatesRepr::PerArch(map) => {
                let mut c = ReplicateCounts::default();
                for (name, n) in map {
                    let arch = Arch::ALL
                        .into_iter()
                        .find(|a| a.as_str() == name)
                        .ok_or_else(|| {
                            format!(
                                "replicates: {name:?} is not an architecture (pilotnet, resnet18)"
                            )
                        })?;
                    c.set(arch, n);
                }
                Ok(Replicates::PerArch(c))
            }
            ReplicatesRepr::Other(v) => Err(format!(
                "replicates = {v}: give a count, e.g. 3, or one per architecture, e.g. {{ pilotnet = 5, resnet18 = 3 }}"
            )),
        }
    }
}

/// Replicates per architecture (`{ pilotnet = 5, resnet18 = 3 }`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplicateCounts {
    /// PilotNet's replicates.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pilotnet: Option<u64>,
    /// ResNet-18's replicates.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resnet18: Option<u64>,
}

impl ReplicateCounts {
    /// The count of `arch`, if given.
    pub fn get(&self, arch: Arch) -> Option<u64> {
        match arch {
            Arch::PilotNet => self.pilotnet,
            Arch::ResNet18 => self.resnet18,
        }
    }

    /// Sets the count of `arch`.
    pub fn set(&mut self, arch: Arch, n: u64) {
        match arch {
            Arch::PilotNet => self.pilotnet = Some(n),
            Arch::ResNet18 => self.resnet18 = Some(n),
        }
    }
}

impl Replicates {
    /// The count of `arch` (`None`: a per-architecture table without it).
    pub fn of(&self, arch: Arch) -> Option<u64> {
        match self {
            Replicates::All(n) => Some(*n),
            Replicates::PerArch(c) => c.get(arch),
        }
    }

    /// `3`, or `pilotnet=5,resnet18=3` (the form `--replicates` reads).
    pub fn label(&self) -> String {
        match self {
            Replicates::All(n) => n.to_string(),
            Replicates::PerArch(c) => Arch::ALL
                .iter()
                .filter_map(|&a| c.get(a).map(|n| format!("{a}={n}")))
                .collect::<Vec<_>>()
                .join(","),
        }
    }
}

/// Parses a `--replicates` value: `N` (every architecture) or `pilotnet=N,resnet18=M`.
pub fn parse_replicates(s: &str) -> Result<Replicates, ConfigError> {
    let bad = |reason: String| ConfigError::new("replicates", format!("{s:?}"), reason);
    let count = |t: &str| {
        t.trim().parse::<u64>().map_err(|_| {
            bad(format!(
                "{:?} is not a count; give N or pilotnet=N,resnet18=M",
                t.trim()
            ))
        })
    };
    let t = s.trim();
    if !t.contains('=') {
        return Ok(Replicates::All(count(t)?));
    }
    let mut c = ReplicateCounts::default();
    for part in t.split(',') {
        let (name, n) = part
            .split_once('=')
            .ok_or_else(|| bad(format!("{part:?} is not ARCH=N")))?;
        let arch = Arch::ALL
            .into_iter()
            .find(|a| a.as_str() == name.trim())
            .ok_or_else(|| {
                bad(format!(
                    "{:?} is not an architecture (pilotnet, resnet18)",
                    name.trim()
                ))
            })?;
        if c.get(arch).is_some() {
            return Err(bad(format!("{arch} is given twice")));
        }
        c.set(arch, count(n)?);
    }
    Ok(Replicates::PerArch(c))
}

/// What a replicate varies (`vary`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Vary {
    /// `world` when the study counts `replicates`, both sides are simulated and the target has
    /// held-out test routes (the one test set of every replicate); `init` for a study of a
    /// user's `.steer`, one without test routes, or one that lists `seeds` (what `seeds` always
    /// meant).
    #[default]
    Auto,
    /// A new simulated world (source and target drives) and a new initialisation per
    /// replicate.
    World,
    /// The initialisation and batch order only: every replicate trains on the same data.
    Init,
}

impl Vary {
    /// `auto`, `world` or `init`.
    pub fn as_str(self) -> &'static str {
        match self {
            Vary::Auto => "auto",
            Vary::World => "world",
            Vary::Init => "init",
        }
    }
}

impl std::fmt::Display for Vary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The world of one replicate: its seed and the simulator seeds of its two drives (`None` for
/// a side that is the user's `.steer`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ReplicateWorld {
    /// The replicate's training seed.
    pub seed: u64,
    /// Simulator seed of its right-hand (source) drive.
    pub source_sim_seed: Option<u64>,
    /// Simulator seed of its left-hand (target) drive.
    pub target_sim_seed: Option<u64>,
}

impl ExperimentConfig {
    /// The replicate seeds of `arch`: `1 … N` for `replicates`, else the `seeds` list.
    pub fn replicate_seeds(&self, arch: Arch) -> Vec<u64> {
        match &self.replicates {
            Some(r) => (1..=r.of(arch).unwrap_or(0)).collect(),
            None => self.seeds.clone(),
        }
    }

    /// Every replicate seed of the study (of any architecture), ascending for `replicates`,
    /// in the order of `seeds` otherwise.
    pub fn all_seeds(&self) -> Vec<u64> {
        match &self.replicates {
            Some(_) => {
                let most = self
                    .archs
                    .iter()
                    .map(|&a| self.replicate_seeds(a).len() as u64)
                    .max()
                    .unwrap_or(0);
                (1..=most).collect()
            }
            None => self.seeds.clone(),
        }
    }

    /// Whether the replicates vary their world (`vary`, with `auto` decided).
    pub fn varies_world(&self) -> bool {
        match self.vary {
            Vary::World => true,
            Vary::Init => false,
            Vary::Auto => {
                self.replicates.is_some()
                    && self.source.steer.is_none()
                    && self.target.steer.is_none()
                    && self.target.test_routes.is_some()
            }
        }
    }

    /// `vary` decided (`world` or `init`): what a study folder records.
    pub fn vary_resolved(&self) -> Vary {
        if self.varies_world() {
            Vary::World
        } else {
            Vary::Init
        }
    }

    /// The simulator seed of `side`'s drive for the replicate `seed`: the configured one, or,
    /// when replicates vary their world, `sim_seed + WORLD_STRIDE · (seed − 1)`.
    pub fn world_seed(&self, side: Side, seed: u64) -> u64 {
        let base = match side {
            Side::Source => self.source.sim_seed,
            Side::Target => self.target.sim_seed,
        };
        if self.varies_world() {
            base.wrapping_add(WORLD_STRIDE.wrapping_mul(seed.saturating_sub(1)))
        } else {
            base
        }
    }

    /// The world of every replicate, by seed.
    pub fn replicate_worlds(&self) -> Vec<ReplicateWorld> {
        self.all_seeds()
            .into_iter()
            .map(|seed| ReplicateWorld {
                seed,
                source_sim_seed: self
                    .source
                    .steer
                    .is_none()
                    .then(|| self.world_seed(Side::Source, seed)),
                target_sim_seed: self
                    .target
                    .steer
                    .is_none()
                    .then(|| self.world_seed(Side::Target, seed)),
            })
            .collect()
    }

    /// `replicates` and `vary`: counts of 1 … [`MAX_REPLICATES`] for exactly the study's
    /// architectures, `vary = "world"` only for a simulated study, and derived world seeds
    /// apart from every route seed and from each other.
    pub(super) fn validate_replicates(&self) -> Result<(), ConfigError> {
        if let Some(r) = &self.replicates {
            self.validate_counts(r)?;
        }
        if self.vary == Vary::World
            && let Some(side) = [("source", &self.source), ("target", &self.target)]
                .into_iter()
                .find_map(|(k, d)| d.steer.as_ref().map(|_| k))
        {
            return Err(ConfigError::new(
                "vary",
                "\"world\"",
                format!(
                    "a replicate's world is simulated, but [{side}] is a user's .steer file; use vary = \"init\" (or \"auto\")"
                ),
            ));
        }
        if self.vary == Vary::World && self.target.test_routes.is_none() {
            return Err(ConfigError::new(
                "vary",
                "\"world\"",
                "replicates with their own worlds are evaluated on one shared test set, the target's held-out test_routes; add [target.test_routes] or use vary = \"init\"",
            ));
        }
        self.validate_world_seeds()
    }

    fn validate_counts(&self, r: &Replicates) -> Result<(), ConfigError> {
        let range = format!("must be between 1 and {MAX_REPLICATES}");
        for &arch in &Arch::ALL {
            let runs = self.archs.contains(&arch);
            match r.of(arch) {
                Some(n) if !runs && matches!(r, Replicates::PerArch(_)) => {
                    return Err(ConfigError::new(
                        format!("replicates.{arch}"),
                        n,
                        format!(
                            "is a count for {arch}, which this study does not run (archs = {:?})",
                            self.archs.iter().map(|a| a.as_str()).collect::<Vec<_>>()
                        ),
                    ));
                }
                Some(n) if runs => {
                    ensure((1..=MAX_REPLICATES).contains(&n), "replicates", n, &range)?
                }
                None if runs => {
                    return Err(ConfigError::new(
                        "replicates",
                        r.label(),
                        format!("gives no count for {arch}, which the study runs"),
                    ));
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// Every derived world seed is distinct from the route seeds (test, drive, ablation) and
    /// from the other side's and other replicates' world seeds.
    fn validate_world_seeds(&self) -> Result<(), ConfigError> {
        if !self.varies_world() {
            return Ok(());
        }
        let mut taken: Vec<(u64, String)> = Vec::new();
        if let Some(t) = &self.target.test_routes {
            taken.extend(
                t.road_seeds
                    .iter()
                    .map(|&s| (s, "a test route".to_string())),
            );
        }
        taken.extend(
            self.drive
                .routes
                .iter()
                .map(|&s| (s, "a drive route".to_string())),
        );
        if !self.ablation.is_off() {
            let ab = &self.ablation.routes.road_seeds;
            taken.extend(ab.iter().map(|&s| (s, "an ablation route".to_string())));
        }
        for w in self.replicate_worlds() {
            for (side, seed) in [("source", w.source_sim_seed), ("target", w.target_sim_seed)] {
                let Some(seed) = seed else { continue };
                if let Some((_, what)) = taken.iter().find(|(s, _)| *s == seed) {
                    return Err(ConfigError::new(
                        format!("{side}.sim_seed"),
                        self.world_seed_base(side),
                        format!(
                            "gives replicate {}'s {side} drive the simulator seed {seed}, which is also {what}'s; choose another sim_seed",
                            w.seed
                        ),
                    ));
                }
                taken.push((seed, format!("replicate {}'s {side} drive", w.seed)));
            }
        }
        Ok(())
    }

    fn world_seed_base(&self, side: &str) -> u64 {
        if side == "source" {
            self.source.sim_seed
        } else {
            self.target.sim_seed
        }
    }
}

impl std::str::FromStr for Replicates {
    type Err = String;

    /// [`parse_replicates`]; the error is the reason alone (the flag names itself).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        parse_replicates(s).map_err(|e| e.reason)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replicates_parse_as_one_count_or_one_per_architecture() {
        assert_eq!(parse_replicates("4").unwrap(), Replicates::All(4));
        let per = parse_replicates("pilotnet=5, resnet18=3").unwrap();
        assert_eq!(per.of(Arch::PilotNet), Some(5));
        assert_eq!(per.of(Arch::ResNet18), Some(3));
        assert_eq!(per.label(), "pilotnet=5,resnet18=3");
        assert_eq!(parse_replicates(&per.label()).unwrap(), per);
        let e = parse_replicates("vgg=2").unwrap_err().to_string();
        assert!(e.contains("\"vgg\" is not an architecture"), "{e}");
        let e = parse_replicates("pilotnet=2,pilotnet=3")
            .unwrap_err()
            .to_string();
        assert!(e.contains("given twice"), "{e}");
        let e = parse_replicates("three").unwrap_err().to_string();
        assert!(e.contains("is not a count"), "{e}");
    }

    #[test]
    fn zero_replicates_and_counts_for_missing_architectures_are_refused() {
        let mut c = ExperimentConfig {
            replicates: Some(Replicates::All(0)),
            ..ExperimentConfig::default()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(
            e.contains("`replicates` = 0: must be between 1 and 1000"),
            "{e}"
        );
        c.archs = vec![Arch::PilotNet];
        c.replicates = Some(parse_replicates("pilotnet=3,resnet18=4").unwrap());
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("`replicates.resnet18` = 4"), "{e}");
        assert!(e.contains("does not run"), "{e}");
        c.archs = Arch::ALL.to_vec();
        c.replicates = Some(parse_replicates("pilotnet=3").unwrap());
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("no count for resnet18"), "{e}");
    }

    #[test]
    fn every_replicate_gets_its_own_world_apart_from_the_routes() {
        let c = ExperimentConfig {
            replicates: Some(parse_replicates("pilotnet=4,resnet18=3").unwrap()),
            ..ExperimentConfig::default()
        };
        c.validate().unwrap();
        assert!(c.varies_world());
        assert_eq!(c.replicate_seeds(Arch::PilotNet), [1, 2, 3, 4]);
        assert_eq!(c.replicate_seeds(Arch::ResNet18), [1, 2, 3]);
        assert_eq!(c.all_seeds(), [1, 2, 3, 4]);
        let w = c.replicate_worlds();
        assert_eq!(w[0].source_sim_seed, Some(c.source.sim_seed));
        assert_eq!(w[0].target_sim_seed, Some(c.target.sim_seed));
        assert_eq!(w[1].source_sim_seed, Some(c.source.sim_seed + WORLD_STRIDE));
        let mut all: Vec<u64> = w
            .iter()
            .flat_map(|w| [w.source_sim_seed.unwrap(), w.target_sim_seed.unwrap()])
            .collect();
        all.sort_unstable();
        all.dedup();
        assert_eq!(all.len(), 8);
        // A derived seed on a test route is refused, naming the key.
        let mut bad = c.clone();
        bad.target.sim_seed = 1001;
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("`target.sim_seed` = 1001"), "{e}");
        assert!(e.contains("a test route"), "{e}");
        bad.source.sim_seed = 1;
        bad.target.sim_seed = 1 + WORLD_STRIDE;
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("replicate 2's source drive"), "{e}");
    }

    #[test]
    fn seeds_keep_their_meaning_and_a_users_steer_varies_the_initialisation_only() {
        let seeds = ExperimentConfig {
            replicates: None,
            seeds: vec![4, 5],
            ..ExperimentConfig::default()
        };
        assert!(!seeds.varies_world());
        assert_eq!(seeds.world_seed(Side::Target, 5), seeds.target.sim_seed);
        assert_eq!(seeds.replicate_seeds(Arch::ResNet18), [4, 5]);
        let mut user = ExperimentConfig::default();
        user.target.steer = Some("au.steer".into());
        user.target.test_routes = None;
        user.target.split = [0.7, 0.15, 0.15];
        assert!(!user.varies_world());
        user.vary = Vary::World;
        let e = user.validate().unwrap_err().to_string();
        assert!(e.contains("`vary` = \"world\""), "{e}");
        assert!(e.contains("[target] is a user's .steer"), "{e}");
    }
}
