//! The figures of a closed-loop drive: NVIDIA's autonomy, interventions per km with a Poisson
//! interval, lane keeping, time over a lane line by side, steering smoothness and recovery.
//!
//! * **Autonomy** (Bojarski et al. 2016): `max(0, 1 − interventions · penalty_s / elapsed_s) ·
//!   100 %`, penalty 6 s per intervention. NVIDIA's formula goes negative when interventions
//!   come more often than once per 6 s; steerlab clamps it at 0 %.
//! * **Interventions per km**: the count over the km driven, with the exact (Garwood) Poisson
//!   95 % interval `[χ²(0.025; 2n) / 2, χ²(0.975; 2n + 2) / 2] / km`.
//! * **Offsets and heading**: mean and 95th percentile of `|lateral offset|` (the car's centre
//!   from the lane centre) and `|heading error|` over the camera frames.
//! * **Time over a line**: frames whose car body crosses a lane line
//!   (`|offset| > lane width / 2 − car width / 2`), by side (median / shoulder), in seconds.
//! * **Steering rate RMS**: the RMS of the frame-to-frame change of the car's steering-wheel
//!   angle, deg/s, over consecutive frames without an intervention between them.
//! * **Recovery**: trials started off the lane centre; the share back within `within_m` of it
//!   within `within_s`, with a Wilson 95 % interval.
//!
//! ## Reference
//! M. Bojarski et al., "End to End Learning for Self-Driving Cars", arXiv:1604.07316, 2016;
//! F. Garwood, "Fiducial limits for the Poisson distribution", Biometrika 28, 1936;
//! E. B. Wilson, "Probable inference, the law of succession, and statistical inference",
//! JASA 22, 1927.

use serde::{Deserialize, Serialize};
use statrs::distribution::{ChiSquared, ContinuousCDF, Normal};

use crate::closed_loop::{DriveStep, Intervention, InterventionReason, LineSide};

/// Seconds charged per intervention (NVIDIA: 6 s).
pub const PENALTY_S: f64 = 6.0;

/// A rate with its 95 % interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RateInterval {
    /// Point estimate.
    pub rate: f64,
    /// Lower 95 % bound.
    pub lo: f64,
    /// Upper 95 % bound.
    pub hi: f64,
}

/// The exact (Garwood) 95 % interval of a Poisson count `n` over `exposure` units, as a rate.
pub fn poisson_rate_interval(n: u64, exposure: f64) -> RateInterval {
    let e = exposure.max(f64::MIN_POSITIVE);
    let lo = if n == 0 {
        0.0
    } else {
        ChiSquared::new(2.0 * n as f64)
            .expect("positive degrees of freedom")
            .inverse_cdf(0.025)
            / 2.0
    };
    let hi = ChiSquared::new(2.0 * n as f64 + 2.0)
        .expect("positive degrees of freedom")
        .inverse_cdf(0.975)
        / 2.0;
    RateInterval {
        rate: n as f64 / e,
        lo: lo / e,
        hi: hi / e,
    }
}

/// The Wilson 95 % interval of `k` successes in `n` trials, as a share (0–1).
pub fn wilson_interval(k: u64, n: u64) -> RateInterval {
    if n == 0 {
        return RateInterval {
            rate: f64::NAN,
            lo: 0.0,
            hi: 1.0,
        };
    }
    let z = Normal::standard().inverse_cdf(0.975);
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    RateInterval {
        rate: p,
        lo: (centre - half).max(0.0),
        hi: (centre + half).min(1.0),
    }
}

/// NVIDIA's autonomy, percent, clamped at 0.
pub fn autonomy_pct(interventions: u64, elapsed_s: f64, penalty_s: f64) -> f64 {
    if elapsed_s <= 0.0 {
        return 0.0;
    }
    (1.0 - interventions as f64 * penalty_s / elapsed_s).max(0.0) * 100.0
}

/// The figures of one drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriveMetrics {
    /// Distance driven, km.
    pub km: f64,
    /// Simulated time driven, s.
    pub elapsed_s: f64,
    /// Camera frames.
    pub frames: usize,
    /// Interventions.
    pub interventions: u64,
    /// Of them, resets because the car's centre left the paved road (or its pose stopped
    /// being a number); 0 in drive.json files written before reasons.
    #[serde(default)]
    pub interventions_off_road: u64,
    /// Of them, resets because the pilot's command was not a number.
    #[serde(default)]
    pub interventions_nan_steering: u64,
    /// NVIDIA autonomy, percent (clamped at 0).
    pub autonomy_pct: f64,
    /// Interventions per km with the Poisson 95 % interval.
    pub interventions_per_km: RateInterval,
    /// Distance to the first intervention, m (none: the whole drive).
    pub first_intervention_m: Option<f64>,
    /// Mean |lateral offset| of the car's centre, m.
    pub offset_mean_abs_m: f64,
    /// 95th percentile of |lateral offset|, m.
    pub offset_p95_abs_m: f64,
    /// Mean |heading error|, degrees.
    pub heading_mean_abs_deg: f64,
    /// 95th percentile of |heading error|, degrees.
    pub heading_p95_abs_deg: f64,
    /// Time with the car over the median-side lane line, s.
    pub over_line_median_s: f64,
    /// Time with the car over the shoulder-side lane line, s.
    pub over_line_shoulder_s: f64,
    /// RMS steering-wheel rate, deg/s.
    pub steering_rate_rms_deg_s: f64,
    /// RMS difference between the car's steering and the reference driver's command, degrees.
    pub reference_rms_deg: f64,
}

/// The 95th percentile (linear interpolation between order statistics) of `v`.
fn p95(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let x = 0.95 * (v.len() - 1) as f64;
    let i = x.floor() as usize;
    let f = x - i as f64;
    if i + 1 < v.len() {
        v[i] + f * (v[i + 1] - v[i])
    } else {
        v[i]
    }
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

impl DriveMetrics {
    /// The figures of the frames `steps` (at `fps`) and the `interventions` of one drive.
    pub fn of(
        steps: &[DriveStep],
        interventions: &[Intervention],
        fps: f64,
        penalty_s: f64,
    ) -> Self {
        let dt = 1.0 / fps;
        let elapsed_s = steps.len() as f64 * dt;
        let km = steps
            .last()
            .map_or(0.0, |s| (s.distance_m + s.speed_mps * dt).max(0.0))
            / 1000.0;
        let n = interventions.len() as u64;
        let because =
            |r: InterventionReason| interventions.iter().filter(|i| i.reason == r).count() as u64;
        let mut off: Vec<f64> = steps.iter().map(|s| s.lateral_offset_m.abs()).collect();
        let mut head: Vec<f64> = steps.iter().map(|s| s.heading_error_deg.abs()).collect();
        let over =
            |side: LineSide| steps.iter().filter(|s| s.over_line == Some(side)).count() as f64 * dt;
        let rates: Vec<f64> = steps
            .windows(2)
            .filter(|w| w[1].interventions == 0)
            .map(|w| ((w[1].steering_deg - w[0].steering_deg) / dt).powi(2))
            .collect();
        let ref_sq: Vec<f64> = steps
            .iter()
            .map(|s| (s.steering_deg - s.reference_deg).powi(2))
            .collect();
        Self {
            km,
            elapsed_s,
            frames: steps.len(),
            interventions: n,
            interventions_off_road: because(InterventionReason::OffRoad),
            interventions_nan_steering: because(InterventionReason::NanSteering),
            autonomy_pct: autonomy_pct(n, elapsed_s, penalty_s),
            interventions_per_km: poisson_rate_interval(n, km),
            first_intervention_m: interventions.first().map(|i| i.distance_m),
            offset_mean_abs_m: mean(&off),
            offset_p95_abs_m: p95(&mut off),
            heading_mean_abs_deg: mean(&head),
            heading_p95_abs_deg: p95(&mut head),
            over_line_median_s: over(LineSide::Median),
            over_line_shoulder_s: over(LineSide::Shoulder),
            steering_rate_rms_deg_s: mean(&rates).sqrt(),
            reference_rms_deg: mean(&ref_sq).sqrt(),
        }
    }
}

/// The outcome of recovery trials.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecoveryMetrics {
    /// Trials.
    pub trials: u64,
    /// Trials back within `within_m` of the lane centre within `within_s` (and staying there:
    /// the caller decides for how long).
    pub recovered: u64,
    /// Share recovered with its Wilson 95 % interval.
    pub share: RateInterval,
    /// Start offset magnitude, m.
    pub start_offset_m: f64,
    /// Start heading magnitude, degrees.
    pub start_yaw_deg: f64,
    /// Recovery band, m.
    pub within_m: f64,
    /// Time allowed, s.
    pub within_s: f64,
    /// Mean time to recover over the recovered trials, s.
    pub mean_time_s: Option<f64>,
}

impl RecoveryMetrics {
    /// The metrics of trials whose times to recover are `times` (`None`: not recovered).
    pub fn of(
        times: &[Option<f64>],
        start_offset_m: f64,
        start_yaw_deg: f64,
        within_m: f64,
        within_s: f64,
    ) -> Self {
        let ok: Vec<f64> = times.iter().flatten().copied().collect();
        Self {
            trials: times.len() as u64,
            recovered: ok.len() as u64,
            share: wilson_interval(ok.len() as u64, times.len() as u64),
            start_offset_m,
            start_yaw_deg,
            within_m,
            within_s,
            mean_time_s: (!ok.is_empty()).then(|| mean(&ok)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(t: f64, off: f64, steer: f64, iv: u32) -> DriveStep {
        DriveStep {
            t_s: t,
            distance_m: 30.0 * t,
            lateral_offset_m: off,
            heading_error_deg: 0.0,
            speed_mps: 30.0,
            steering_deg: steer,
            reference_deg: 0.0,
            over_line: (off.abs() > 0.9).then_some(if off > 0.0 {
                LineSide::Median
            } else {
                LineSide::Shoulder
            }),
            interventions: iv,
        }
    }

    #[test]
    fn autonomy_is_nvidias_formula_clamped_at_zero() {
        // NVIDIA's example: 10 interventions in 600 s → 90 %.
        assert!((autonomy_pct(10, 600.0, 6.0) - 90.0).abs() < 1e-12);
        assert_eq!(autonomy_pct(0, 60.0, 6.0), 100.0);
        assert_eq!(autonomy_pct(20, 60.0, 6.0), 0.0);
        assert_eq!(autonomy_pct(1, 0.0, 6.0), 0.0);
    }

    #[test]
    fn poisson_interval_matches_tables() {
        // Garwood limits for n = 0 (0, 3.689) and n = 5 (1.623, 11.668), exposure 1.
        let z = poisson_rate_interval(0, 1.0);
        assert_eq!(z.lo, 0.0);
        assert!((z.hi - 3.689).abs() < 1e-3, "{z:?}");
        let f = poisson_rate_interval(5, 2.0);
        assert!((f.rate - 2.5).abs() < 1e-12);
        assert!(
            (f.lo - 1.623 / 2.0).abs() < 1e-3 && (f.hi - 11.668 / 2.0).abs() < 1e-3,
            "{f:?}"
        );
    }

    #[test]
    fn wilson_interval_matches_a_known_case() {
        // 18 of 20: Wilson 95 % (0.699, 0.972).
        let w = wilson_interval(18, 20);
        assert!(
            (w.lo - 0.699).abs() < 1e-3 && (w.hi - 0.972).abs() < 1e-3,
            "{w:?}"
        );
        let all = wilson_interval(20, 20);
        assert!(all.hi == 1.0 && all.lo > 0.8);
    }

    #[test]
    fn a_scripted_trajectory_gives_the_expected_figures() {
        // 100 frames at 10 fps (10 s, 300 m): drifting left to 1.2 m, reset at frame 50 (one
        // intervention), then centred.
        let mut steps = Vec::new();
        for i in 0..100 {
            let t = i as f64 / 10.0;
            let (off, iv) = if i < 50 {
                (i as f64 * 0.024, 0)
            } else {
                (0.0, u32::from(i == 50))
            };
            steps.push(step(t, off, if i % 2 == 0 { 1.0 } else { -1.0 }, iv));
        }
        let iv = [Intervention {
            t_s: 5.0,
            distance_m: 150.0,
            side: LineSide::Median,
            reason: InterventionReason::LeftLane,
        }];
        let m = DriveMetrics::of(&steps, &iv, 10.0, PENALTY_S);
        assert_eq!(m.frames, 100);
        assert!((m.elapsed_s - 10.0).abs() < 1e-12);
        assert_eq!(m.interventions, 1);
        assert_eq!(
            (m.interventions_off_road, m.interventions_nan_steering),
            (0, 0)
        );
        assert!((m.autonomy_pct - 40.0).abs() < 1e-9, "{}", m.autonomy_pct);
        assert_eq!(m.first_intervention_m, Some(150.0));
        // Frames 38..50 have offset > 0.9 m (0.912 … 1.176): 12 frames = 1.2 s.
        assert!(
            (m.over_line_median_s - 1.2).abs() < 1e-9,
            "{}",
            m.over_line_median_s
        );
        assert_eq!(m.over_line_shoulder_s, 0.0);
        // ±1° alternating at 10 fps: rate 20 deg/s on every pair without an intervention.
        assert!((m.steering_rate_rms_deg_s - 20.0).abs() < 1e-9);
        assert!((m.km - 0.3).abs() < 1e-9, "{}", m.km);
        assert!((m.interventions_per_km.rate - 1.0 / 0.3).abs() < 1e-9);
    }

    #[test]
    fn recovery_counts_and_times() {
        let r = RecoveryMetrics::of(&[Some(1.0), None, Some(2.0), Some(3.0)], 0.5, 3.0, 0.3, 3.0);
        assert_eq!((r.trials, r.recovered), (4, 3));
        assert_eq!(r.mean_time_s, Some(2.0));
        assert!((r.share.rate - 0.75).abs() < 1e-12);
    }
}
