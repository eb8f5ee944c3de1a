//! Quadrature rules on [0, 1] for the path integral of Integrated Gradients, with Captum's
//! definitions (`captum.attr._utils.approximation_methods`).
//!
//! A rule of `n` steps is `n` points `α_k ∈ [0, 1]` and weights `w_k` with
//! `∫₀¹ g(α) dα ≈ Σ_k w_k g(α_k)`:
//!
//! ```text
//! riemann-left       α_k = k / n,            k = 0..n−1     w_k = 1/n
//! riemann-right      α_k = (k + 1) / n                      w_k = 1/n
//! riemann-middle     α_k = (k + ½) / n                      w_k = 1/n
//! riemann-trapezoid  α_k = k / (n − 1)                      w_k = 1/n, first and last 1/(2n)
//! gauss-legendre     α_k = (1 + x_k) / 2                    w_k = v_k / 2
//! ```
//!
//! where `x_k`, `v_k` are the `n`-point Gauss–Legendre nodes (ascending) and weights on
//! [-1, 1] (what `numpy.polynomial.legendre.leggauss(n)` returns), computed here by Newton's
//! method on the Legendre polynomial `P_n`. Gauss–Legendre with `n` points integrates
//! polynomials of degree ≤ 2n − 1 exactly. As in Captum, the Riemann rules need `n ≥ 2`;
//! Captum's trapezoid weights sum to `1 − 1/n`, not 1 (kept here for parity).
//!
//! ## Reference
//!
//! - M. Sundararajan, A. Taly, Q. Yan, "Axiomatic Attribution for Deep Networks", ICML 2017,
//!   [arXiv:1703.01365](https://arxiv.org/abs/1703.01365).
//! - N. Kokhlikyan et al., "Captum: A unified and generic model interpretability library for
//!   PyTorch", 2020, [arXiv:2009.07896](https://arxiv.org/abs/2009.07896).
//! - G. H. Golub, J. H. Welsch, "Calculation of Gauss Quadrature Rules", Math. Comp. 23, 1969
//!   (the nodes and weights; computed here by Newton iteration instead).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::{Result, SpecError};

/// How the path integral of Integrated Gradients is approximated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Integration {
    /// Gauss–Legendre quadrature (Captum's default `gausslegendre`).
    #[default]
    GaussLegendre,
    /// Trapezoid rule on `n` evenly spaced points including both ends (Captum's
    /// `riemann_trapezoid`).
    RiemannTrapezoid,
    /// Midpoint rule (Captum's `riemann_middle`).
    RiemannMiddle,
    /// Left Riemann sum (Captum's `riemann_left`).
    RiemannLeft,
    /// Right Riemann sum (Captum's `riemann_right`).
    RiemannRight,
}

impl Integration {
    /// Every rule.
    pub const ALL: [Integration; 5] = [
        Integration::GaussLegendre,
        Integration::RiemannTrapezoid,
        Integration::RiemannMiddle,
        Integration::RiemannLeft,
        Integration::RiemannRight,
    ];

    /// The name used on the command line and in configs (`gauss-legendre`,
    /// `riemann-trapezoid`, `riemann-middle`, `riemann-left`, `riemann-right`).
    pub fn as_str(self) -> &'static str {
        match self {
            Integration::GaussLegendre => "gauss-legendre",
            Integration::RiemannTrapezoid => "riemann-trapezoid",
            Integration::RiemannMiddle => "riemann-middle",
            Integration::RiemannLeft => "riemann-left",
            Integration::RiemannRight => "riemann-right",
        }
    }

    /// The fewest steps the rule accepts (1 for Gauss–Legendre, 2 for the Riemann rules, as
    /// in Captum).
    pub fn min_steps(self) -> usize {
        match self {
            Integration::GaussLegendre => 1,
            _ => 2,
        }
    }

    /// The points `α_k` in [0, 1] (ascending) and weights `w_k` of the `n`-step rule; see the
    /// module docs. Errors when `n < min_steps()`.
    pub fn points_and_weights(self, n: usize) -> Result<(Vec<f64>, Vec<f64>)> {
        if n < self.min_steps() {
            return Err(SpecError::InvalidConfig {
                key: "steps".into(),
                value: n.to_string(),
                reason: format!(
                    "{self} integration needs at least {} steps",
                    self.min_steps()
                ),
            });
        }
        let nf = n as f64;
        let uniform = vec![1.0 / nf; n];
        Ok(match self {
            Integration::GaussLegendre => {
                let (x, v) = gauss_legendre(n);
                (
                    x.iter().map(|x| 0.5 * (1.0 + x)).collect(),
                    v.iter().map(|v| 0.5 * v).collect(),
                )
            }
            Integration::RiemannTrapezoid => {
                let mut w = uniform;
                w[0] /= 2.0;
                w[n - 1] /= 2.0;
                ((0..n).map(|k| k as f64 / (nf - 1.0)).collect(), w)
            }
            Integration::RiemannMiddle => {
                ((0..n).map(|k| (k as f64 + 0.5) / nf).collect(), uniform)
            }
            Integration::RiemannLeft => ((0..n).map(|k| k as f64 / nf).collect(), uniform),
            Integration::RiemannRight => ((0..n).map(|k| (k as f64 + 1.0) / nf).collect(), uniform),
        })
    }
}

impl fmt::Display for Integration {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Integration {
    type Err = SpecError;

    /// Parses the kebab-case name; Captum's spellings (`gausslegendre`, `riemann_trapezoid`, …)
    /// are accepted too.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let norm = s.to_ascii_lowercase().replace('_', "-");
        let norm = if norm == "gausslegendre" {
            "gauss-legendre".to_string()
        } else {
            norm
        };
        Integration::ALL
            .into_iter()
            .find(|i| i.as_str() == norm)
            .ok_or_else(|| SpecError::UnknownOption {
                what: "integration".into(),
                name: s.into(),
                expected: Integration::ALL.map(Integration::as_str).join(", "),
            })
    }
}

/// The `n`-point Gauss–Legendre nodes (ascending) and weights on [-1, 1], as
/// `numpy.polynomial.legendre.leggauss(n)`; empty for `n = 0`.
///
/// Each node is found by Newton's method on `P_n` from the Tricomi estimate
/// `cos(π (i − ¼) / (n + ½))`, with `P_n` and `P_n'` from the three-term recurrence; the
/// weight is `2 / ((1 − x²) P_n'(x)²)`. Accurate to about 1e-15 for the step counts used here
/// (tested against the closed forms and exact integration of polynomials).
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut nodes = vec![0.0; n];
    let mut weights = vec![0.0; n];
    let nf = n as f64;
    // Roots are symmetric: compute the upper half (descending from the largest) and mirror.
    for i in 0..n.div_ceil(2) {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (nf + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (p, d) = legendre_and_derivative(n, x);
            dp = d;
            let dx = p / d;
            x -= dx;
            if dx.abs() <= 4.0 * f64::EPSILON {
                break;
            }
        }
        let (_, d) = legendre_and_derivative(n, x);
        if d.is_finite() && d != 0.0 {
            dp = d;
        }
        let w = 2.0 / ((1.0 - x * x) * dp * dp);
        // i-th largest root at position n-1-i, its mirror at i.
        nodes[n - 1 - i] = x;
        weights[n - 1 - i] = w;
        nodes[i] = -x;
        weights[i] = w;
    }
    if n % 2 == 1 {
        nodes[n / 2] = 0.0;
    }
    (nodes, weights)
}

/// `P_n(x)` and `P_n'(x)` by the recurrence `(k+1) P_{k+1} = (2k+1) x P_k − k P_{k−1}`.
fn legendre_and_derivative(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, x);
    if n == 0 {
        return (1.0, 0.0);
    }
    for k in 1..n {
        let kf = k as f64;
        let p2 = ((2.0 * kf + 1.0) * x * p1 - kf * p0) / (kf + 1.0);
        p0 = p1;
        p1 = p2;
    }
    // P_n' = n (x P_n − P_{n−1}) / (x² − 1)
    let d = n as f64 * (x * p1 - p0) / (x * x - 1.0);
    (p1, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn gauss_legendre_matches_closed_forms() {
        let (x, w) = gauss_legendre(1);
        assert_eq!((x, w), (vec![0.0], vec![2.0]));
        let (x, w) = gauss_legendre(2);
        let r = 1.0 / 3f64.sqrt();
        assert!(close(x[0], -r, 1e-15) && close(x[1], r, 1e-15), "{x:?}");
        assert!(close(w[0], 1.0, 1e-15) && close(w[1], 1.0, 1e-15), "{w:?}");
        let (x, w) = gauss_legendre(3);
        let r = 0.6f64.sqrt();
        assert!(close(x[0], -r, 1e-15) && x[1] == 0.0 && close(x[2], r, 1e-15));
        for (a, b) in w.iter().zip([5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0]) {
            assert!(close(*a, b, 1e-15), "{w:?}");
        }
        // n = 5 (Abramowitz & Stegun 25.4.30; numpy.polynomial.legendre.leggauss(5)).
        let (x, w) = gauss_legendre(5);
        let want_x = [
            -0.906_179_845_938_664,
            -0.538_469_310_105_683,
            0.0,
            0.538_469_310_105_683,
            0.906_179_845_938_664,
        ];
        let want_w = [
            0.236_926_885_056_189,
            0.478_628_670_499_366,
            0.568_888_888_888_889,
            0.478_628_670_499_366,
            0.236_926_885_056_189,
        ];
        for k in 0..5 {
            assert!(close(x[k], want_x[k], 1e-14), "{x:?}");
            assert!(close(w[k], want_w[k], 1e-14), "{w:?}");
        }
    }

    #[test]
    fn gauss_legendre_integrates_polynomials_of_degree_2n_minus_1_exactly() {
        for n in [4, 7, 50, 300] {
            let (x, w) = gauss_legendre(n);
            assert!(
                x.windows(2).all(|p| p[0] < p[1]),
                "n = {n}: nodes not ascending"
            );
            let total: f64 = w.iter().sum();
            assert!(close(total, 2.0, 1e-12), "n = {n}: Σw = {total}");
            // ∫_{-1}^{1} x^d dx = 2/(d+1) for even d, 0 for odd d.
            for d in [2 * n - 2, 2 * n - 1].into_iter().chain([2, 3]) {
                let got: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(d as i32)).sum();
                let want = if d % 2 == 0 {
                    2.0 / (d as f64 + 1.0)
                } else {
                    0.0
                };
                assert!(
                    close(got, want, 1e-12),
                    "n = {n}, degree {d}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn rules_follow_captums_definitions() {
        let (a, w) = Integration::GaussLegendre.points_and_weights(2).unwrap();
        let r = 0.5 / 3f64.sqrt();
        assert!(close(a[0], 0.5 - r, 1e-15) && close(a[1], 0.5 + r, 1e-15));
        assert!(close(w[0], 0.5, 1e-15) && close(w[1], 0.5, 1e-15), "{w:?}");
        let (a, w) = Integration::RiemannTrapezoid.points_and_weights(5).unwrap();
        assert_eq!(a, [0.0, 0.25, 0.5, 0.75, 1.0]);
        assert_eq!(w, [0.1, 0.2, 0.2, 0.2, 0.1]);
        let (a, w) = Integration::RiemannMiddle.points_and_weights(4).unwrap();
        assert_eq!(a, [0.125, 0.375, 0.625, 0.875]);
        assert_eq!(w, [0.25; 4]);
        let (a, _) = Integration::RiemannLeft.points_and_weights(4).unwrap();
        assert_eq!(a, [0.0, 0.25, 0.5, 0.75]);
        let (a, _) = Integration::RiemannRight.points_and_weights(4).unwrap();
        assert_eq!(a, [0.25, 0.5, 0.75, 1.0]);
        // ∫₀¹ α³ dα = ¼ for every rule (Gauss–Legendre exactly, the others approximately).
        for rule in Integration::ALL {
            let (a, w) = rule.points_and_weights(50).unwrap();
            assert!(a.iter().all(|a| (0.0..=1.0).contains(a)), "{rule}");
            let got: f64 = a.iter().zip(&w).map(|(a, w)| w * a.powi(3)).sum();
            assert!(close(got, 0.25, 0.011), "{rule}: {got}");
        }
    }

    #[test]
    fn too_few_steps_and_unknown_names_are_refused() {
        assert!(Integration::GaussLegendre.points_and_weights(1).is_ok());
        let e = Integration::RiemannMiddle
            .points_and_weights(1)
            .unwrap_err();
        assert!(e.to_string().contains("at least 2 steps"), "{e}");
        assert!(Integration::GaussLegendre.points_and_weights(0).is_err());
        for rule in Integration::ALL {
            assert_eq!(rule.as_str().parse::<Integration>().unwrap(), rule);
            let json = serde_json::to_string(&rule).unwrap();
            assert_eq!(json, format!("\"{rule}\""));
        }
        assert_eq!(
            "gausslegendre".parse::<Integration>().unwrap(),
            Integration::GaussLegendre
        );
        assert_eq!(
            "riemann_trapezoid".parse::<Integration>().unwrap(),
            Integration::RiemannTrapezoid
        );
        let e = "simpson".parse::<Integration>().unwrap_err().to_string();
        assert!(e.contains("simpson") && e.contains("gauss-legendre"), "{e}");
    }
}
