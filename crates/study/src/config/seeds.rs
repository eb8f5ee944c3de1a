//! Seeds: the `seeds` key (a list, or the one-seed format's single integer), `--seeds`, and the
//! rule every list of seeds keeps (training seeds, route seeds).

use serde::{Deserialize, Deserializer};

use super::check::ConfigError;

#[derive(Deserialize)]
#[serde(untagged)]
enum OneOrMany {
    One(u64),
    Many(Vec<u64>),
}

/// The `seeds` key: a list, or (the one-seed format) a single integer.
pub(super) fn one_or_many<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u64>, D::Error> {
    Ok(match OneOrMany::deserialize(d)? {
        OneOrMany::One(s) => vec![s],
        OneOrMany::Many(v) => v,
    })
}

/// Parses a `--seeds` value: a comma list (`1,2,3`) or an inclusive range (`1..=5`, also
/// `1..5` for 1–4 and `1-5` for 1–5); seeds must be distinct.
pub fn parse_seeds(s: &str) -> Result<Vec<u64>, ConfigError> {
    let bad = |reason: &str| ConfigError::new("seeds", format!("{s:?}"), reason);
    let num = |t: &str| {
        t.trim()
            .parse::<u64>()
            .map_err(|_| bad(&format!("{:?} is not a non-negative integer", t.trim())))
    };
    let t = s.trim();
    if t.is_empty() {
        return Err(bad("give at least one seed, e.g. 1,2,3 or 1..=3"));
    }
    let seeds: Vec<u64> = if let Some((a, b)) = t.split_once("..=") {
        (num(a)?..=num(b)?).collect()
    } else if let Some((a, b)) = t.split_once("..") {
        (num(a)?..num(b)?).collect()
    } else if let Some((a, b)) = t.split_once('-').filter(|(a, _)| !a.trim().is_empty()) {
        (num(a)?..=num(b)?).collect()
    } else {
        t.split(',').map(num).collect::<Result<_, _>>()?
    };
    check_seeds(&seeds).map_err(|reason| bad(&reason))?;
    Ok(seeds)
}

/// Seeds must be non-empty, distinct and below 2^63.
pub(crate) fn check_seeds(seeds: &[u64]) -> Result<(), String> {
    if seeds.is_empty() {
        return Err("the range is empty: give at least one seed".into());
    }
    if seeds.len() > 1000 {
        return Err(format!("{} seeds is more than 1000", seeds.len()));
    }
    for (i, s) in seeds.iter().enumerate() {
        if *s > i64::MAX as u64 {
            return Err(format!("seed {s} must be below 2^63"));
        }
        if seeds[..i].contains(s) {
            return Err(format!("seed {s} is repeated"));
        }
    }
    Ok(())
}

/// [`check_seeds`] as the error of `key` (its value the list).
pub(crate) fn validate_seeds(key: &str, seeds: &[u64]) -> Result<(), ConfigError> {
    check_seeds(seeds).map_err(|reason| ConfigError::new(key, format!("{seeds:?}"), reason))
}

/// A `--seeds` list ([`parse_seeds`]); the error is the reason alone (the flag names itself).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SeedList(pub Vec<u64>);

impl std::str::FromStr for SeedList {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        parse_seeds(s).map(SeedList).map_err(|e| e.reason)
    }
}
