//! The two sides of the road ([`Domain`]) and the two looks of the world ([`Look`]).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::SimError;

/// Which side of the road traffic drives on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Domain {
    /// Traffic keeps right (U.S.-like): median on the driver's left.
    #[default]
    RightHand,
    /// Traffic keeps left (Australia-like): median on the driver's right.
    LeftHand,
}

impl Domain {
    /// The stream index of the side's own worlds (0 right-hand, 1 left-hand).
    pub(crate) fn index(self) -> u64 {
        match self {
            Domain::RightHand => 0,
            Domain::LeftHand => 1,
        }
    }
}

impl FromStr for Domain {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "right-hand" | "right" | "rht" => Ok(Domain::RightHand),
            "left-hand" | "left" | "lht" => Ok(Domain::LeftHand),
            _ => Err(SimError::InvalidConfig {
                field: "domain",
                value: s.to_string(),
                reason: "expected right-hand or left-hand".into(),
            }),
        }
    }
}

impl fmt::Display for Domain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Domain::RightHand => "right-hand",
            Domain::LeftHand => "left-hand",
        })
    }
}

impl Domain {
    /// The look a domain has unless [`SimConfig::look`](crate::SimConfig::look) says
    /// otherwise: right-hand traffic looks U.S., left-hand traffic Australian (what `--domain`
    /// has always meant).
    pub fn default_look(self) -> Look {
        match self {
            Domain::RightHand => Look::Us,
            Domain::LeftHand => Look::Au,
        }
    }

    /// Both sides, right-hand first.
    pub const ALL: [Domain; 2] = [Domain::RightHand, Domain::LeftHand];
}

/// How the world looks, independent of the driving side: line colours, vegetation, verge
/// colours, asphalt tone and sign style.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Look {
    /// U.S. interstate: a yellow median line, green grass and conifers, dark asphalt or pale
    /// concrete, distances in miles.
    Us,
    /// Australian freeway: all-white lines, dry grass and eucalypts, warmer asphalt,
    /// distances in km.
    Au,
}

impl Look {
    /// Every look, in the order of `--look`'s list.
    pub const ALL: [Look; 2] = [Look::Us, Look::Au];
}

impl FromStr for Look {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "us" => Ok(Look::Us),
            "au" => Ok(Look::Au),
            _ => Err(SimError::InvalidConfig {
                field: "look",
                value: s.to_string(),
                reason: "expected us or au".into(),
            }),
        }
    }
}

impl fmt::Display for Look {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Look::Us => "us",
            Look::Au => "au",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn domain_parses_and_displays() {
        for d in [Domain::RightHand, Domain::LeftHand] {
            assert_eq!(d.to_string().parse::<Domain>().unwrap(), d);
        }
        assert!("middle".parse::<Domain>().is_err());
    }
}
