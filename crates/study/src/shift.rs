//! The side × look ablation (`[ablation]`, `--suite shift`): the study's models evaluated
//! (and driven) in the four simulator worlds of (driving side, look), on held-out routes
//! drawn from the same road seeds in every world ([`steerlab_sim::SimConfig::shared_world`]:
//! the left-hand routes are the right-hand ones mirrored). The right-hand → left-hand gap then
//! splits into geometry (right-hand us → left-hand us) and appearance (left-hand us →
//! left-hand au), which the default study's two-way domain cannot separate.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use steerlab_sim::{Domain, Look};

use crate::config::TestRoutes;
use crate::layout::files;
use crate::strategy::Strategy;

/// One simulator world of the ablation: a driving side and a look.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct World {
    /// Geometry and traffic rules.
    pub side: Domain,
    /// Appearance.
    pub look: Look,
}

impl World {
    /// The four worlds, in the order of Table A's columns: the source's world, then the
    /// geometry changed, then the appearance too (the target's world), then the appearance
    /// alone.
    pub const ALL: [World; 4] = [
        World::new(Domain::RightHand, Look::Us),
        World::new(Domain::LeftHand, Look::Us),
        World::new(Domain::LeftHand, Look::Au),
        World::new(Domain::RightHand, Look::Au),
    ];

    /// The world of `side` and `look`.
    pub const fn new(side: Domain, look: Look) -> Self {
        Self { side, look }
    }

    /// `right-us`, `left-au`, …: the world's name in job ids, file names and JSON.
    pub fn id(self) -> String {
        let side = match self.side {
            Domain::RightHand => "right",
            Domain::LeftHand => "left",
        };
        format!("{side}-{}", self.look)
    }

    /// `right-hand, us look`: the world in words.
    pub fn label(self) -> String {
        format!("{}, {} look", self.side, self.look)
    }

    /// The simulator settings of this world for `base`: its side and look, in the shared
    /// world of the ablation.
    pub fn sim_config(self, base: steerlab_sim::SimConfig) -> steerlab_sim::SimConfig {
        steerlab_sim::SimConfig {
            domain: self.side,
            shared_world: true,
            ..base
        }
        .with_look(self.look)
    }

    /// `data/shift/<id>.steer`: the world's held-out routes, relative to the experiment
    /// folder.
    pub fn data_path(self) -> String {
        format!("{}/shift/{}.steer", files::DATA_DIR, self.id())
    }

    /// `shift/<id>`: the folder of a run's evaluation (and drives) in this world, relative to
    /// the run folder.
    pub fn run_subdir(self) -> String {
        format!("shift/{}", self.id())
    }
}

impl fmt::Display for World {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.id())
    }
}

impl FromStr for World {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        World::ALL.into_iter().find(|w| w.id() == s).ok_or_else(|| {
            let ids: Vec<String> = World::ALL.iter().map(|w| w.id()).collect();
            format!("unknown world `{s}`: expected one of {}", ids.join(", "))
        })
    }
}

impl Serialize for World {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.id())
    }
}

impl<'de> Deserialize<'de> for World {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// `[ablation]`: which models are evaluated in every world, on which routes. Off (no
/// strategies) by default: the ablation is not part of the default study, and reuses its
/// trained models when it is switched on later (`--suite shift` on the same folder).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AblationConfig {
    /// The strategies whose models (every architecture, every seed) are evaluated in the
    /// four worlds; empty: no ablation. Each must be one the study runs.
    pub strategies: Vec<Strategy>,
    /// The held-out routes of every world (the same road seeds in all four; selected by
    /// steering variation at the target drive's density, like the test routes).
    pub routes: TestRoutes,
    /// Whether every model also drives the drive stage's routes (`[drive]`) in every world
    /// (Table A's autonomy).
    pub drive: bool,
}

impl Default for AblationConfig {
    /// Off; when on, 8 routes of 20 s (road seeds 2001–2008, apart from the test routes'
    /// 1001–1020) and drives.
    fn default() -> Self {
        Self {
            strategies: Vec::new(),
            routes: TestRoutes::consecutive(2001, 8, 20.0),
            drive: true,
        }
    }
}

impl AblationConfig {
    /// The strategies `--suite shift` evaluates: the plain and the mirrored source models,
    /// and the mirrored model fine-tuned (is fine-tuning still needed once the geometry
    /// matches?).
    pub const SHIFT: [Strategy; 3] = [
        Strategy::Source,
        Strategy::SourceFlipped,
        Strategy::FinetunedFlipped,
    ];

    /// No ablation.
    pub fn is_off(&self) -> bool {
        self.strategies.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn worlds_have_distinct_ids_that_parse_back() {
        let ids: Vec<String> = World::ALL.iter().map(|w| w.id()).collect();
        assert_eq!(ids, ["right-us", "left-us", "left-au", "right-au"]);
        for w in World::ALL {
            assert_eq!(w.id().parse::<World>(), Ok(w));
        }
        let e = "left-uk".parse::<World>().unwrap_err();
        assert!(e.contains("left-uk") && e.contains("right-au"), "{e}");
    }

    #[test]
    fn a_world_sets_side_look_and_the_shared_world() {
        let base = steerlab_sim::SimConfig::default();
        let c = World::new(Domain::LeftHand, Look::Us).sim_config(base.clone());
        assert_eq!(c.domain, Domain::LeftHand);
        assert_eq!(c.look(), Look::Us);
        assert!(c.shared_world);
        // A side's own look stays implicit (the same sim_config.json as the domain alone).
        let own = World::new(Domain::LeftHand, Look::Au).sim_config(base);
        assert_eq!(own.look, None);
        assert_eq!(own.look(), Look::Au);
    }
}
