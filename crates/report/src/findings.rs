//! The paper's research questions answered from an experiment's numbers (`findings.md` and
//! the report's "Research questions"), each with its
//! uncertainty: a 95 % block-bootstrap interval of the test-MSE difference, resampling the
//! target test split's time blocks (neighbouring frames are near-duplicates, so frames are not
//! independent draws). Where the interval contains 0 the sentence says so.

use std::collections::BTreeMap;

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use std::path::Path;

use anyhow::Context as _;
use serde::Serialize;
use steerlab_lanes::RegionShares;
use steerlab_spec::Arch;
use steerlab_spec::run::files as run_files;
use steerlab_study::attention::AttentionReport;
use steerlab_study::{Results, Strategy};

use crate::study::{Predictions, open_data};

/// Bootstrap resamples per comparison.
pub const RESAMPLES: usize = 2000;

/// One comparison of two models of one architecture on the same test frames.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// Architecture.
    pub arch: Arch,
    /// The research question.
    pub question: String,
    /// Baseline strategy.
    pub baseline: Strategy,
    /// Compared strategy.
    pub strategy: Strategy,
    /// MSE of the baseline, deg².
    pub baseline_mse_deg2: f64,
    /// MSE of the compared strategy, deg².
    pub mse_deg2: f64,
    /// `mse − baseline_mse`, deg² (negative = the compared strategy is better).
    pub diff_deg2: f64,
    /// 95 % block-bootstrap interval of the difference, deg².
    pub ci95_deg2: [f64; 2],
    /// Time blocks resampled.
    pub blocks: usize,
    /// Whether the interval excludes 0.
    pub significant: bool,
}

/// One of the paper's research questions: does `compared` beat `baseline`?
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Question {
    /// The strategy compared against.
    pub baseline: Strategy,
    /// The strategy asked about.
    pub compared: Strategy,
    /// The question in words.
    pub text: &'static str,
}

/// The paper's three questions.
pub const QUESTIONS: [Question; 3] = [
    Question {
        baseline: Strategy::Source,
        compared: Strategy::Finetuned,
        text: "Does fine-tuning on left-hand data improve on the right-hand model?",
    },
    Question {
        baseline: Strategy::Source,
        compared: Strategy::SourceFlipped,
        text: "Does pretraining on mirrored right-hand data alone transfer better to left-hand roads?",
    },
    Question {
        baseline: Strategy::Finetuned,
        compared: Strategy::FinetunedFlipped,
        text: "Does fine-tuning from the mirrored pretraining beat fine-tuning from the plain one?",
    },
];

/// Per-frame squared errors of two models on the same frames, with the frames' time blocks:
/// the difference of their MSEs and its 95 % percentile interval over `RESAMPLES` resamples
/// of whole blocks (seeded, so reports are reproducible). `None` when the inputs are empty or
/// differ in length.
pub fn block_bootstrap_diff(
    sq_err_a: &[f64],
    sq_err_b: &[f64],
    blocks: &[(u32, u64)],
    seed: u64,
) -> Option<(f64, [f64; 2], usize)> {
    let n = sq_err_a.len();
    if n == 0 || sq_err_b.len() != n || blocks.len() != n {
        return None;
    }
    // Per block: (frames, Σ e_a, Σ e_b).
    let mut per: BTreeMap<(u32, u64), (f64, f64, f64)> = BTreeMap::new();
    for i in 0..n {
        let e = per.entry(blocks[i]).or_default();
        e.0 += 1.0;
        e.1 += sq_err_a[i];
        e.2 += sq_err_b[i];
    }
    let sums: Vec<(f64, f64, f64)> = per.into_values().collect();
    let k = sums.len();
    let diff = |pick: &mut dyn FnMut() -> usize| {
        let (mut m, mut a, mut b) = (0.0, 0.0, 0.0);
        for _ in 0..k {
            let s = sums[pick()];
            m += s.0;
            a += s.1;
            b += s.2;
        }
        (b - a) / m
    };
    let mut all = 0..k;
    let point = diff(&mut || all.next().expect("k draws"));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut draws: Vec<f64> = (0..RESAMPLES)
        .map(|_| diff(&mut || ((rng.next_u64() as u128 * k as u128) >> 64) as usize))
        .collect();
    draws.sort_by(f64::total_cmp);
    let q = |p: f64| draws[((p * (RESAMPLES - 1) as f64).round() as usize).min(RESAMPLES - 1)];
    Some((point, [q(0.025), q(0.975)], k))
}

/// The mean of `b − a` over paired values (e.g. one image's region share under two models) and
/// its 95 % percentile interval over `RESAMPLES` resamples of the pairs (seeded). `None` when
/// empty or of different lengths.
pub fn paired_bootstrap_mean_diff(a: &[f64], b: &[f64], seed: u64) -> Option<(f64, [f64; 2])> {
    let n = a.len();
    if n == 0 || b.len() != n {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
    let point = d.iter().sum::<f64>() / n as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut draws: Vec<f64> = (0..RESAMPLES)
        .map(|_| {
            (0..n)
                .map(|_| d[((rng.next_u64() as u128 * n as u128) >> 64) as usize])
                .sum::<f64>()
                / n as f64
        })
        .collect();
    draws.sort_by(f64::total_cmp);
    let q = |p: f64| draws[((p * (RESAMPLES - 1) as f64).round() as usize).min(RESAMPLES - 1)];
    Some((point, [q(0.025), q(0.975)]))
}

/// The sentence on a region-share difference: `what` (e.g. "Left share"), the mean
/// difference in percentage points and its interval over `n` images.
pub fn share_sentence(what: &str, diff: f64, ci: [f64; 2], n: usize) -> String {
    let verdict = if ci[0] > 0.0 || ci[1] < 0.0 {
        "significant"
    } else {
        "not significant"
    };
    format!(
        "{what} {diff:+.1} points (95 % bootstrap interval over {n} images [{:+.1}, {:+.1}], {verdict})",
        ci[0], ci[1]
    )
}

/// Below this many test blocks a block bootstrap has too few distinct resamples to give a
/// trustworthy interval, and the sentence says so.
pub const FEW_BLOCKS: usize = 10;

/// The sentence of one comparison.
pub fn sentence(c: &Comparison, model: &str) -> String {
    let rel = if c.baseline_mse_deg2 > 0.0 {
        100.0 * c.diff_deg2 / c.baseline_mse_deg2
    } else {
        f64::NAN
    };
    let verb = if c.diff_deg2 < 0.0 {
        "lowered"
    } else {
        "raised"
    };
    let mut verdict = if c.significant {
        "the interval excludes 0".to_string()
    } else {
        "the interval contains 0: no significant difference".to_string()
    };
    if c.blocks < FEW_BLOCKS {
        verdict += &format!(
            "; with only {} blocks the interval is coarse: treat it as a rough guide",
            c.blocks
        );
    }
    format!(
        "{model}: {} {verb} the test MSE by {:.0} % relative to {} ({:.3} vs {:.3} deg², difference {:+.3} deg², 95 % block-bootstrap interval [{:+.3}, {:+.3}] over {} time blocks; {verdict}).",
        c.strategy,
        rel.abs(),
        c.baseline,
        c.mse_deg2,
        c.baseline_mse_deg2,
        c.diff_deg2,
        c.ci95_deg2[0],
        c.ci95_deg2[1],
        c.blocks,
    )
}

/// The research questions answered per architecture from an experiment folder: (question,
/// sentence), with the MSE difference's block-bootstrap interval and, where both runs have an
/// attention analysis of the same images, the Left and Right share differences.
pub fn answer(
    dir: &Path,
    results: &Results,
    preds: &BTreeMap<String, Predictions>,
) -> anyhow::Result<Vec<(String, String)>> {
    let target = open_data(dir, &results.target.path)?;
    let blocks = steerlab_data::split::time_blocks(
        target.timestamps_s(),
        target.sequence_ids(),
        results.config.target.block_s,
    );
    let errors = |run: &str| -> anyhow::Result<(&[usize], Vec<f64>)> {
        let p = preds
            .get(run)
            .with_context(|| format!("{run}: no predictions"))?;
        let sq = p.truth.iter().zip(&p.pred).map(|(t, y)| (y - t).powi(2));
        Ok((&p.index, sq.collect()))
    };
    let mut out = Vec::new();
    for &arch in &results.config.archs {
        for (k, q) in QUESTIONS.iter().enumerate() {
            let row = |s: Strategy| {
                results
                    .rows
                    .iter()
                    .find(|r| r.arch == arch && r.strategy == s)
            };
            let (Some(a), Some(b)) = (row(q.baseline), row(q.compared)) else {
                continue;
            };
            let (ia, ea) = errors(&a.run)?;
            let (ib, eb) = errors(&b.run)?;
            if ia != ib {
                anyhow::bail!("{} and {} were evaluated on different frames", a.run, b.run);
            }
            let bl: Vec<(u32, u64)> = ia
                .iter()
                .map(|&i| blocks.get(i).copied().unwrap_or((u32::MAX, i as u64)))
                .collect();
            let seed = results.config.seed ^ (k as u64) << 8;
            let Some((diff, ci, nb)) = block_bootstrap_diff(&ea, &eb, &bl, seed) else {
                continue;
            };
            let c = Comparison {
                arch,
                question: q.text.into(),
                baseline: q.baseline,
                strategy: q.compared,
                baseline_mse_deg2: a.mse_deg2,
                mse_deg2: b.mse_deg2,
                diff_deg2: diff,
                ci95_deg2: ci,
                blocks: nb,
                significant: ci[0] > 0.0 || ci[1] < 0.0,
            };
            let mut text = sentence(&c, arch.display_name());
            if let Some(shares) = share_comparison(dir, &a.run, &b.run, seed) {
                text += &format!(" Saliency, {shares}.");
            }
            out.push((q.text.to_string(), text));
        }
    }
    Ok(out)
}

/// The Left and Right share differences (whole image) between two runs' analyses of the same
/// images, if both have one.
fn share_comparison(dir: &Path, run_a: &str, run_b: &str, seed: u64) -> Option<String> {
    let read = |run: &str| {
        let path = dir
            .join(run)
            .join(run_files::SALIENCY_DIR)
            .join(run_files::SALIENCY_JSON);
        AttentionReport::read(&path).ok()
    };
    let (a, b) = (read(run_a)?, read(run_b)?);
    let by_frame: BTreeMap<usize, RegionShares> = a
        .images
        .iter()
        .filter_map(|i| Some((i.frame, i.shares?)))
        .collect();
    let pairs: Vec<(RegionShares, RegionShares)> = b
        .images
        .iter()
        .filter_map(|i| Some((*by_frame.get(&i.frame)?, i.shares?)))
        .collect();
    if pairs.is_empty() {
        return None;
    }
    let part = |what: &str, f: fn(&RegionShares) -> f64, k: u64| {
        let xa: Vec<f64> = pairs.iter().map(|p| f(&p.0)).collect();
        let xb: Vec<f64> = pairs.iter().map(|p| f(&p.1)).collect();
        let (d, ci) = paired_bootstrap_mean_diff(&xa, &xb, seed ^ k)?;
        Some(share_sentence(what, d, ci, pairs.len()))
    };
    Some(format!(
        "{}; {}",
        part("Left share", |s| s.left, 1)?,
        part("Right share", |s| s.right, 2)?
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_models_differ_by_zero_and_not_significantly() {
        let e: Vec<f64> = (0..60).map(|i| (i % 7) as f64).collect();
        let blocks: Vec<(u32, u64)> = (0..60).map(|i| (0, i / 10)).collect();
        let (d, ci, k) = block_bootstrap_diff(&e, &e, &blocks, 1).unwrap();
        assert_eq!((d, ci, k), (0.0, [0.0, 0.0], 6));
    }

    #[test]
    fn a_uniformly_better_model_is_significant_and_the_point_is_the_mse_difference() {
        let a: Vec<f64> = (0..100).map(|i| 2.0 + (i % 5) as f64 * 0.1).collect();
        let b: Vec<f64> = a.iter().map(|v| v * 0.5).collect();
        let blocks: Vec<(u32, u64)> = (0..100).map(|i| (0, i / 10)).collect();
        let (d, ci, _) = block_bootstrap_diff(&a, &b, &blocks, 7).unwrap();
        let mse = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        assert!((d - (mse(&b) - mse(&a))).abs() < 1e-12);
        assert!(ci[0] <= d && d <= ci[1] && ci[1] < 0.0, "{ci:?}");
        // Seeded: the same interval every time.
        assert_eq!(block_bootstrap_diff(&a, &b, &blocks, 7).unwrap().1, ci);
    }

    #[test]
    fn a_difference_carried_by_one_block_is_not_significant() {
        // Equal everywhere except one block where b is much worse: resampling blocks puts
        // that block in or out, so the interval reaches 0.
        let a = vec![1.0; 100];
        let mut b = a.clone();
        for v in &mut b[..10] {
            *v = 30.0;
        }
        let blocks: Vec<(u32, u64)> = (0..100).map(|i| (0, i / 10)).collect();
        let (d, ci, _) = block_bootstrap_diff(&a, &b, &blocks, 3).unwrap();
        assert!(d > 0.0 && ci[0] <= 0.0, "{d} {ci:?}");
    }

    #[test]
    fn sentences_state_direction_interval_and_significance() {
        let c = Comparison {
            arch: Arch::PilotNet,
            question: QUESTIONS[2].text.into(),
            baseline: Strategy::Finetuned,
            strategy: Strategy::FinetunedFlipped,
            baseline_mse_deg2: 2.0,
            mse_deg2: 1.5,
            diff_deg2: -0.5,
            ci95_deg2: [-0.9, 0.1],
            blocks: 12,
            significant: false,
        };
        assert_eq!(
            sentence(&c, "PilotNet"),
            "PilotNet: finetuned-flipped lowered the test MSE by 25 % relative to finetuned (1.500 vs 2.000 deg², difference -0.500 deg², 95 % block-bootstrap interval [-0.900, +0.100] over 12 time blocks; the interval contains 0: no significant difference)."
        );
        let few = Comparison { blocks: 5, ..c };
        assert!(
            sentence(&few, "PilotNet").ends_with(
                "no significant difference; with only 5 blocks the interval is coarse: treat it as a rough guide)."
            ),
            "{}",
            sentence(&few, "PilotNet")
        );
    }

    #[test]
    fn paired_share_differences_and_their_sentence() {
        let a = [10.0, 12.0, 11.0, 9.0];
        let b = [20.0, 22.0, 21.0, 19.0];
        let (d, ci) = paired_bootstrap_mean_diff(&a, &b, 5).unwrap();
        assert_eq!((d, ci), (10.0, [10.0, 10.0]));
        assert_eq!(
            share_sentence("Left share", d, ci, 4),
            "Left share +10.0 points (95 % bootstrap interval over 4 images [+10.0, +10.0], significant)"
        );
        let (d, ci) = paired_bootstrap_mean_diff(&[0.0, 0.0], &[1.0, -1.0], 5).unwrap();
        assert!(d == 0.0 && ci[0] < 0.0 && ci[1] > 0.0);
        assert!(share_sentence("Right share", d, ci, 2).ends_with("not significant)"));
    }

    #[test]
    fn mismatched_inputs_give_none() {
        assert!(paired_bootstrap_mean_diff(&[], &[], 0).is_none());
        assert!(block_bootstrap_diff(&[], &[], &[], 0).is_none());
        assert!(block_bootstrap_diff(&[1.0], &[1.0, 2.0], &[(0, 0)], 0).is_none());
    }

    /// The computed sentences on fixed inputs: a significant improvement, a significant loss,
    /// no significant difference, and the saliency-share sentences; then the whole path from
    /// fixed per-frame errors through the block bootstrap to the sentence.
    #[test]
    fn sentences_snapshot() {
        let c = |baseline: Strategy, strategy: Strategy, base: f64, mse: f64, ci: [f64; 2]| {
            Comparison {
                arch: Arch::PilotNet,
                question: QUESTIONS[0].text.into(),
                baseline,
                strategy,
                baseline_mse_deg2: base,
                mse_deg2: mse,
                diff_deg2: mse - base,
                ci95_deg2: ci,
                blocks: 12,
                significant: ci[0] > 0.0 || ci[1] < 0.0,
            }
        };
        let mut text = vec![
            sentence(
                &c(
                    Strategy::Source,
                    Strategy::Finetuned,
                    2.0,
                    0.5,
                    [-2.1, -0.9],
                ),
                "PilotNet",
            ),
            sentence(
                &c(
                    Strategy::Source,
                    Strategy::SourceFlipped,
                    1.0,
                    1.52,
                    [0.05, 1.68],
                ),
                "ResNet-18",
            ),
            sentence(
                &c(
                    Strategy::Finetuned,
                    Strategy::FinetunedFlipped,
                    0.689,
                    0.7,
                    [-0.2, 0.25],
                ),
                "PilotNet",
            ),
            share_sentence("Left share", -3.25, [-5.0, -1.5], 100),
            share_sentence("Right share", 0.4, [-0.6, 1.4], 100),
        ];
        // 8 blocks of 10 frames; model b is better in every block, by more in later ones.
        let a: Vec<f64> = (0..80).map(|i| 1.0 + (i % 10) as f64 / 10.0).collect();
        let b: Vec<f64> = (0..80).map(|i| a[i] - 0.1 * (i / 10) as f64).collect();
        let blocks: Vec<(u32, u64)> = (0..80).map(|i| (0, i / 10)).collect();
        let (d, ci, n) = block_bootstrap_diff(&a, &b, &blocks, 7).unwrap();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        text.push(sentence(
            &Comparison {
                arch: Arch::ResNet18,
                question: QUESTIONS[2].text.into(),
                baseline: Strategy::Finetuned,
                strategy: Strategy::FinetunedFlipped,
                baseline_mse_deg2: mean(&a),
                mse_deg2: mean(&b),
                diff_deg2: d,
                ci95_deg2: ci,
                blocks: n,
                significant: ci[0] > 0.0 || ci[1] < 0.0,
            },
            "ResNet-18",
        ));
        insta::assert_snapshot!(text.join("\n"));
    }
}
