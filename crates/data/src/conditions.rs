//! Road and light conditions as data: eight intensities in [0, 1] (0 = off) that the simulator
//! renders (its `conditions` module says what each one draws), with their keys, label, range
//! check and the benchmark presets. Each frame's conditions are recorded in a sidecar CSV
//! ([`crate::sidecars::conditions`]).

use serde::{Deserialize, Serialize};

/// Intensities of the harder conditions, each in [0, 1]; 0 (the default) leaves the rendering
/// exactly as it was. The simulator's `conditions` module says what each one draws.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Conditions {
    /// Coarse asphalt grain (aggregate texture).
    pub grain: f64,
    /// Sealed cracks, longitudinal and transverse.
    pub cracks: f64,
    /// Repair patches.
    pub patches: f64,
    /// Worn, faded markings with gaps.
    pub faded: f64,
    /// Shadows of poles, trees and gantries across the road (a clear low sun from the side).
    pub shadows: f64,
    /// A low sun ahead: glare and low contrast.
    pub glare: f64,
    /// Wet road: darker asphalt, reflections, puddles.
    pub wet: f64,
    /// Dusk: dim, cool light and sensor noise.
    pub dusk: f64,
}

/// A condition value out of range: the key (e.g. `grain`), the value and what is allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("condition `{key}` = {value}: {reason}")]
pub struct InvalidCondition {
    /// The key, as in the configuration (`grain`, `cracks`, …).
    pub key: &'static str,
    /// The value given.
    pub value: f64,
    /// What is allowed.
    pub reason: &'static str,
}

/// The names of [`Conditions::preset`], in the order of the benchmark table.
pub const PRESETS: [&str; 10] = [
    "clean", "grain", "cracks", "patches", "faded", "shadows", "glare", "wet", "dusk", "all",
];

impl Conditions {
    /// The keys, in the field order (the columns of `conditions.csv`).
    pub const KEYS: [&'static str; 8] = [
        "grain", "cracks", "patches", "faded", "shadows", "glare", "wet", "dusk",
    ];

    /// The eight intensities in [`Self::KEYS`] order.
    pub fn values(&self) -> [f64; 8] {
        [
            self.grain,
            self.cracks,
            self.patches,
            self.faded,
            self.shadows,
            self.glare,
            self.wet,
            self.dusk,
        ]
    }

    /// Mutable access to the intensity named `key`, if it is one of [`Self::KEYS`].
    pub fn get_mut(&mut self, key: &str) -> Option<&mut f64> {
        Some(match key {
            "grain" => &mut self.grain,
            "cracks" => &mut self.cracks,
            "patches" => &mut self.patches,
            "faded" => &mut self.faded,
            "shadows" => &mut self.shadows,
            "glare" => &mut self.glare,
            "wet" => &mut self.wet,
            "dusk" => &mut self.dusk,
            _ => return None,
        })
    }

    /// Whether every intensity is 0 (today's clean rendering).
    pub fn is_clean(&self) -> bool {
        self.values().iter().all(|&v| v == 0.0)
    }

    /// A short label: `clean`, or the keys of the conditions on with their values, e.g.
    /// `grain=1+wet=0.5`.
    pub fn label(&self) -> String {
        if self.is_clean() {
            return "clean".into();
        }
        Self::KEYS
            .iter()
            .zip(self.values())
            .filter(|(_, v)| *v != 0.0)
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join("+")
    }

    /// Checks every intensity is a finite number in [0, 1]; the error names the key.
    pub fn validate(&self) -> Result<(), InvalidCondition> {
        for (key, value) in Self::KEYS.iter().zip(self.values()) {
            if !(value.is_finite() && (0.0..=1.0).contains(&value)) {
                return Err(InvalidCondition {
                    key,
                    value,
                    reason: "must be a number in [0, 1] (0 = off)",
                });
            }
        }
        Ok(())
    }

    /// A named set of the benchmark ([`PRESETS`]): `clean` (all off), one condition at 1.0
    /// (`grain`, `cracks`, `patches`, `faded`, `shadows`, `glare`, `wet`, `dusk`), or `all`
    /// (every one at 0.5). `None` for another name.
    pub fn preset(name: &str) -> Option<Conditions> {
        let mut c = Conditions::default();
        match name {
            "clean" => {}
            "all" => {
                for k in Self::KEYS {
                    *c.get_mut(k)? = 0.5;
                }
            }
            k => *c.get_mut(k)? = 1.0,
        }
        Some(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_clean_and_valid() {
        let c = Conditions::default();
        assert!(c.is_clean());
        assert_eq!(c.label(), "clean");
        assert!(c.validate().is_ok());
        for p in PRESETS {
            let c = Conditions::preset(p).unwrap();
            assert!(c.validate().is_ok(), "{p}");
            assert_eq!(c.is_clean(), p == "clean");
        }
        assert!(Conditions::preset("fog").is_none());
        assert_eq!(Conditions::preset("wet").unwrap().label(), "wet=1");
    }

    #[test]
    fn out_of_range_names_the_key_and_the_range() {
        for key in Conditions::KEYS {
            for bad in [-0.1, 1.5, f64::NAN, f64::INFINITY] {
                let mut c = Conditions::default();
                *c.get_mut(key).unwrap() = bad;
                let e = c.validate().unwrap_err();
                assert_eq!(e.key, key);
                let msg = e.to_string();
                assert!(msg.contains(key) && msg.contains("[0, 1]"), "{msg}");
            }
        }
    }

    #[test]
    fn toml_and_json_tables_take_some_keys() {
        let c: Conditions = serde_json::from_str(r#"{"wet": 0.5}"#).unwrap();
        assert_eq!(c.wet, 0.5);
        assert_eq!(c.grain, 0.0);
        assert!(serde_json::from_str::<Conditions>(r#"{"fog": 1}"#).is_err());
    }
}
