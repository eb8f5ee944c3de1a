//! The simulator's world flags shared by `synth` and `drive`: `--domain`, or `--side` with
//! `--look`, and `--shared-world`.

use anyhow::Result;
use clap::Args;
use steerlab_sim::{Domain, Look, SimConfig};

/// Which world the simulator renders: a domain (side and its own look), or a side and a look
/// given apart.
#[derive(Args, Debug, Clone)]
pub struct WorldArgs {
    /// Traffic side with its own look: right-hand (U.S.-like: right-hand traffic, U.S. look)
    /// or left-hand (Australia-like: left-hand traffic, Australian look). Or give --side and
    /// --look instead.
    #[arg(long, value_parser = parse_side, conflicts_with_all = ["side", "look"], required_unless_present = "side")]
    domain: Option<Domain>,
    /// Driving side alone, the geometry and traffic rules (ego lane, median side, oncoming
    /// carriageway, exits, sign side): right-hand or left-hand.
    #[arg(long, value_parser = parse_side)]
    side: Option<Domain>,
    /// Look alone, the appearance (line colours, vegetation, verges, asphalt tone, signs): us
    /// or au (default: the side's own, us for right-hand, au for left-hand).
    #[arg(long, value_parser = parse_look, requires = "side")]
    look: Option<Look>,
    /// The same world for both sides, mirrored: road, traffic, driver and scenery drawn from
    /// streams that do not depend on the side (default: each side has its own worlds).
    #[arg(long)]
    shared_world: bool,
}

fn parse_side(s: &str) -> Result<Domain, String> {
    s.parse()
        .map_err(|_| format!("unknown side `{s}`: expected right-hand or left-hand"))
}

fn parse_look(s: &str) -> Result<Look, String> {
    s.parse()
        .map_err(|_| format!("unknown look `{s}`: expected us or au"))
}

impl WorldArgs {
    /// `cfg` with this world: its side, its look (kept as the side's own when it is) and
    /// `shared_world`.
    pub fn apply(&self, cfg: SimConfig) -> SimConfig {
        let side = self.domain.or(self.side).unwrap_or_default();
        let look = self.look.unwrap_or(side.default_look());
        SimConfig {
            domain: side,
            shared_world: self.shared_world,
            ..cfg
        }
        .with_look(look)
    }
}
