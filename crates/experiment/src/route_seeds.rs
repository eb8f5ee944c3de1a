//! The road seeds of several routes, as `steerlab drive --route-seeds` takes them: a range
//! `1001..=1020`, a list `1001,1005,1010`, or one seed; ranges and seeds may be mixed in a
//! list (`1001..=1004,1010`). Empty, reversed and repeated seeds are refused.

use std::fmt;
use std::str::FromStr;

/// Road seeds of distinct routes, in the order given.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RouteSeeds(pub Vec<u64>);

/// Most routes one `--route-seeds` may name.
pub const MAX_ROUTES: u64 = 100_000;

fn seed(text: &str, whole: &str) -> Result<u64, String> {
    text.trim().parse().map_err(|_| {
        format!(
            "`{}` in --route-seeds `{whole}` is not a road seed (a whole number ≥ 0)",
            text.trim()
        )
    })
}

impl FromStr for RouteSeeds {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let mut seeds: Vec<u64> = Vec::new();
        for part in s.split(',') {
            if part.trim().is_empty() {
                return Err(format!(
                    "--route-seeds `{s}` has an empty entry: give seeds as 1001..=1020 or \
                     1001,1002,1005"
                ));
            }
            if let Some((a, b)) = part.split_once("..") {
                let Some(b) = b.strip_prefix('=') else {
                    return Err(format!(
                        "--route-seeds `{part}`: write an inclusive range with `..=` \
                         (1001..=1020)"
                    ));
                };
                let (lo, hi) = (seed(a, s)?, seed(b, s)?);
                if lo > hi {
                    return Err(format!(
                        "--route-seeds `{part}` is reversed: the first seed must not be larger \
                         than the last ({hi}..={lo})"
                    ));
                }
                if hi - lo >= MAX_ROUTES || seeds.len() as u64 + (hi - lo) >= MAX_ROUTES {
                    return Err(format!(
                        "--route-seeds `{s}` names more than {MAX_ROUTES} routes"
                    ));
                }
                seeds.extend(lo..=hi);
            } else {
                seeds.push(seed(part, s)?);
            }
        }
        let mut sorted = seeds.clone();
        sorted.sort_unstable();
        if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
            return Err(format!(
                "--route-seeds `{s}` names route {} twice: each route is driven once",
                w[0]
            ));
        }
        Ok(RouteSeeds(seeds))
    }
}

impl fmt::Display for RouteSeeds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text: Vec<String> = self.0.iter().map(u64::to_string).collect();
        f.write_str(&text.join(","))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<Vec<u64>, String> {
        s.parse::<RouteSeeds>().map(|r| r.0)
    }

    #[test]
    fn ranges_lists_and_single_seeds_parse_in_order() {
        assert_eq!(parse("1001..=1004").unwrap(), [1001, 1002, 1003, 1004]);
        assert_eq!(parse("7").unwrap(), [7]);
        assert_eq!(parse("1005, 1001,1003").unwrap(), [1005, 1001, 1003]);
        assert_eq!(parse("1..=2,10").unwrap(), [1, 2, 10]);
        assert_eq!(parse("3..=3").unwrap(), [3]);
        assert_eq!(RouteSeeds(vec![1, 2]).to_string(), "1,2");
    }

    #[test]
    fn empty_reversed_repeated_and_malformed_seeds_are_refused_naming_them() {
        for (bad, want) in [
            ("", "empty entry"),
            ("1001,,1002", "empty entry"),
            ("1020..=1001", "reversed"),
            ("1001,1002,1001", "route 1001 twice"),
            ("1001..=1003,1002", "route 1002 twice"),
            ("1001..1020", "`..=`"),
            ("abc", "`abc`"),
            ("1001..=x", "`x`"),
            ("-3", "`-3`"),
            ("0..=18446744073709551615", "more than"),
        ] {
            let e = parse(bad).unwrap_err();
            assert!(e.contains(want), "{bad:?}: {e}");
        }
    }
}
