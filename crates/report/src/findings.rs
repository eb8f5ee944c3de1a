//! The paper's research questions answered from an experiment's numbers (`findings.md` and
//! the report's "Research questions"). The trained model (a seed) is the unit of evidence:
//! every comparison pairs the two strategies' models of the same seed, evaluated on the same
//! test set, and gives the seed-paired 95 % interval of [`crate::interval`], which counts
//! training randomness (the spread over seeds) and test-set sampling (the test blocks).
//!
//! - **MSE**: per seed, both runs' `predictions.csv` (the same test frames), per-frame squared
//!   errors, summed per test block.
//! - **Region shares** (Left / Center / Right, without and with the ROI): per seed, the model's
//!   mean share over its images (`saliency/saliency.json`); the test-set variance comes from
//!   the blocks of the images' frames, pairing the images of both models of a seed. Where the
//!   two models of a seed were analysed on different images (or on another file than the test
//!   set), the images cannot be paired: the test-set variance is then each model's variance
//!   over images divided by its image count, which treats images as independent and so
//!   understates it (images from one route look alike); the sentence says so.
//!
//! - **Driving** (where the models drove the drive stage's routes): per seed, the
//!   interventions and the autonomy per route, the **route** as the test block
//!   ([`crate::driving`], [`crate::drivestats`]), and, where the drives ran recovery trials,
//!   the recovered shares; per architecture, whether the fine-tuned strategy of lower MSE also
//!   drives better, with the within-replicate comparison of the fine-tuned strategies'
//!   orderings ([`crate::concordance`]), and every strategy's own driving and recovery.
//!
//! The study's pre-registered primary questions (`[findings] primary`, default the paper's:
//! finetuned-flipped vs finetuned in test MSE, per architecture) form the primary family: their
//! p-values are Holm-adjusted and their intervals Bonferroni-adjusted ([`crate::primary`]);
//! `findings.md` opens with their answers. Every other interval is exploratory, unadjusted,
//! 95 % each, and the text says so. Where an interval contains 0 the text says "no significant
//! difference" (and uses no "lowered"/"raised"); two strategies that gave the same model
//! (predictions within [`SAME_MODEL_TOL_DEG`] on every test frame), a spread below
//! [`crate::interval::SPREAD_TOLERANCE`] of the metric's scale, and one seed give no verdict
//! ([`crate::interval::Verdict`]). Every comparison also states the smallest difference it
//! could have detected with 80 % power. Below [`FEW_BLOCKS`] test blocks (the MSE's routes,
//! the drives' routes, the ablation's routes) a warning says the intervals are coarse.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use steerlab_data::Split;
use steerlab_spec::run::files as run_files;
use steerlab_study::attention::AttentionReport;
use steerlab_study::{Results, Row, Strategy};

pub use crate::compare::{CellComparison, compare_studies, comparison_markdown};
use crate::error::{ReportError, Result};
use crate::interval::{BlockSums, PairedInterval, TestVariance, Verdict, seed_paired_interval};
use crate::primary::Contrast;
use crate::study::{Predictions, open_data};

/// Two models whose predictions differ by at most this on every test frame, degrees of
/// steering, are the same model: their comparison gets no verdict.
pub const SAME_MODEL_TOL_DEG: f64 = 1e-3;

/// Below this many test blocks the intervals are coarse (the default study has 20 routes),
/// and the findings say so.
pub const FEW_BLOCKS: usize = 20;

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

/// The paper's three questions, then those of the domain-adaptation baselines (asked where the
/// study ran them): each unsupervised method against mirroring (neither reads a target label)
/// and against the source model, and the label-using ones against plain fine-tuning. The pairs
/// are named here, before any result, so no comparison is picked on the test set.
pub const QUESTIONS: [Question; 11] = [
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
    Question {
        baseline: Strategy::SourceFlipped,
        compared: Strategy::Coral,
        text: "(Beyond the paper) Does Deep CORAL beat mirroring, both without target labels?",
    },
    Question {
        baseline: Strategy::SourceFlipped,
        compared: Strategy::Dann,
        text: "(Beyond the paper) Does DANN beat mirroring, both without target labels?",
    },
    Question {
        baseline: Strategy::SourceFlipped,
        compared: Strategy::AdaBn,
        text: "(Beyond the paper) Does AdaBN beat mirroring, both without target labels?",
    },
    Question {
        baseline: Strategy::Source,
        compared: Strategy::Coral,
        text: "(Beyond the paper) Does Deep CORAL improve on the right-hand model?",
    },
    Question {
        baseline: Strategy::Source,
        compared: Strategy::Dann,
        text: "(Beyond the paper) Does DANN improve on the right-hand model?",
    },
    Question {
        baseline: Strategy::Source,
        compared: Strategy::AdaBn,
        text: "(Beyond the paper) Does AdaBN improve on the right-hand model?",
    },
    Question {
        baseline: Strategy::Finetuned,
        compared: Strategy::L2Sp,
        text: "(Beyond the paper) Does L2-SP fine-tuning beat plain fine-tuning?",
    },
    Question {
        baseline: Strategy::Finetuned,
        compared: Strategy::Joint,
        text: "(Beyond the paper) Does joint training on both domains beat fine-tuning?",
    },
];

/// The question asked of the closed-loop drives (Codevilla et al., ECCV 2018).
pub const OFFLINE_VS_DRIVING: &str = "Does the better offline strategy also drive better?";

/// The question of every strategy's own driving (beyond the paper).
pub const CLOSED_LOOP: &str = "(Beyond the paper) How often does each strategy need an intervention, and does it recover from a start off the lane centre?";

/// The test-MSE comparison of two strategies of one architecture.
#[derive(Debug, Clone, PartialEq)]
pub struct MseComparison {
    /// Baseline strategy.
    pub baseline: Strategy,
    /// Compared strategy.
    pub strategy: Strategy,
    /// Mean over the paired seeds of the baseline's test MSE, deg².
    pub baseline_mse_deg2: f64,
    /// Mean over the paired seeds of the compared strategy's test MSE, deg².
    pub mse_deg2: f64,
    /// The seed-paired interval of `mse − baseline_mse`, deg² (negative = the compared
    /// strategy is better).
    pub interval: PairedInterval,
}

/// A region-share comparison: `what` (e.g. `Left`), its seed-paired interval in percentage
/// points, and whether the images of the two models could be paired by test block.
#[derive(Debug, Clone, PartialEq)]
pub struct ShareComparison {
    /// The region, e.g. `Left`.
    pub what: &'static str,
    /// The seed-paired interval of the share difference (compared − baseline), points.
    pub interval: PairedInterval,
    /// Whether the test-set variance comes from test blocks of paired images (else from the
    /// image-level variance, images treated as independent).
    pub by_blocks: bool,
}

/// The research questions answered: the method, the coarse-interval warning and one
/// (question, sentence) per architecture and question.
#[derive(Debug, Clone, PartialEq)]
pub struct Findings {
    /// One sentence: the method, seeds and test blocks.
    pub method: String,
    /// The warning when the test set has fewer than [`FEW_BLOCKS`] blocks.
    pub warning: Option<String>,
    /// (question, sentence) per architecture and question.
    pub answers: Vec<(String, String)>,
    /// The test-MSE contrasts, the primary questions first (adjusted), then the exploratory.
    pub contrasts: Vec<Contrast>,
}

impl Findings {
    /// `findings.md`.
    pub fn markdown(&self) -> String {
        let mut md = String::from("# Findings\n\n");
        if let Some(p) = self.primary_paragraph() {
            md += &format!("{p}\n\n");
        }
        md += &format!("{}\n\n", self.method);
        if let Some(w) = &self.warning {
            md += &format!("**{w}**\n\n");
        }
        if !self.contrasts.is_empty() {
            md += &crate::primary::table_markdown(&self.contrasts);
            md += "\n";
        }
        for (q, s) in &self.answers {
            md += &format!("- {q} {s}\n");
        }
        md
    }

    /// The primary answers in one paragraph (`None` without a primary contrast).
    pub fn primary_paragraph(&self) -> Option<String> {
        crate::primary::paragraph(&self.contrasts)
    }
}

/// The 95 % interval's verdict in words: "significant", "no significant difference", or why
/// there is none ([`Verdict`]).
pub fn verdict(i: &PairedInterval) -> &'static str {
    i.verdict().text()
}

/// How the interval's seeds are described: `over 3 seeds and 20 test blocks`, or for one seed
/// `over 20 test blocks (one seed: training randomness not counted)`.
pub(crate) fn over(i: &PairedInterval, unit: &str) -> String {
    if i.one_seed() {
        format!(
            "over {} {unit} (one seed: training randomness not counted)",
            i.blocks
        )
    } else {
        format!("over {} seeds and {} {unit}", i.seeds, i.blocks)
    }
}

/// The sentence of an MSE comparison for `model` (e.g. `PilotNet`).
pub fn mse_sentence(c: &MseComparison, model: &str) -> String {
    let i = &c.interval;
    let rel = |v: f64| {
        if c.baseline_mse_deg2 > 0.0 {
            100.0 * v / c.baseline_mse_deg2
        } else {
            f64::NAN
        }
    };
    let significant = i.verdict() == Verdict::Significant;
    let head = if significant {
        let verb = if i.diff < 0.0 { "lowered" } else { "raised" };
        format!(
            "{} {verb} the test MSE by {:.0} % relative to {}",
            c.strategy,
            rel(i.diff).abs(),
            c.baseline
        )
    } else {
        format!(
            "{} vs {}: test MSE {:+.0} % [{:+.0}, {:+.0}], {}",
            c.strategy,
            c.baseline,
            rel(i.diff),
            rel(i.ci95[0]),
            rel(i.ci95[1]),
            i.verdict().text()
        )
    };
    let means = if i.one_seed() {
        format!("{:.3} vs {:.3} deg²", c.mse_deg2, c.baseline_mse_deg2)
    } else {
        format!(
            "mean over {} seeds {:.3} vs {:.3} deg²",
            i.seeds, c.mse_deg2, c.baseline_mse_deg2
        )
    };
    format!(
        "{model}: {head} ({means}; seed-paired difference {:+.3} deg², 95 % interval [{:+.3}, {:+.3}] {}, exploratory, unadjusted, p = {}{}; smallest difference detectable with 80 % power: {:.3} deg²).",
        i.diff,
        i.ci95[0],
        i.ci95[1],
        over(i, "test blocks"),
        crate::primary::fmt_p(i.p_value()),
        if significant { ": significant" } else { "" },
        i.mdd80,
    )
}

/// The clause of one region-share comparison, e.g. `Left −3.2 points [−5.0, −1.5],
/// significant, detectable 1.2`.
pub fn share_clause(c: &ShareComparison) -> String {
    let i = &c.interval;
    format!(
        "{} {:+.1} points [{:+.1}, {:+.1}], {}, detectable {:.1}",
        c.what,
        i.diff,
        i.ci95[0],
        i.ci95[1],
        verdict(i),
        i.mdd80
    )
}

/// The saliency sentence of a question: the whole-image and ROI share comparisons.
pub fn share_sentence(whole: &[ShareComparison], roi: &[ShareComparison]) -> String {
    let Some(first) = whole.first().or(roi.first()) else {
        return String::new();
    };
    let i = &first.interval;
    let unit = if whole.iter().chain(roi).all(|c| c.by_blocks) {
        over(i, "test blocks of the paired images")
    } else {
        format!(
            "{}; the two models were analysed on different images, so the test-set variance treats images as independent and is understated",
            if i.one_seed() {
                "one seed: training randomness not counted"
            } else {
                "over seeds and images"
            }
        )
    };
    let part = |v: &[ShareComparison]| v.iter().map(share_clause).collect::<Vec<_>>().join("; ");
    let mut s = format!(
        "Saliency shares (mean over each model's images, seed-paired 95 % intervals {unit}, unadjusted; \"detectable\": smallest difference detectable with 80 % power, points):"
    );
    if !whole.is_empty() {
        s += &format!(" whole image: {}.", part(whole));
    }
    if !roi.is_empty() {
        s += &format!(" With ROI: {}.", part(roi));
    }
    s
}

/// The method sentence of the findings: `intervals` intervals over `seeds` seeds and `blocks`
/// test blocks of `test` (the test set's path).
pub fn method_sentence(intervals: usize, seeds: usize, blocks: usize, test: &str) -> String {
    let seeds_part = if seeds == 1 {
        "one training seed (one seed: training randomness not counted)".to_string()
    } else {
        format!(
            "{seeds} training seeds (training randomness: the spread of the per-seed differences)"
        )
    };
    format!(
        "Method: each comparison pairs the two strategies' models of the same seed and gives a 95 % interval of the difference (compared − baseline), d̄ ± t_ν·√(s²_seed/n + s²_test) with Satterthwaite ν, over {seeds_part} and {blocks} test blocks of {test} (test-set sampling: the cluster variance of the seed-averaged difference over blocks); the model, not the image, is the unit for saliency shares; p-values from the same t; of the {intervals} intervals, those of the primary questions ([findings] primary) are Holm-adjusted with Bonferroni-adjusted intervals above, every other is exploratory, unadjusted, 95 % each (about one in 20 excludes 0 by chance); no verdict where the two models predict the same (within {SAME_MODEL_TOL_DEG} deg on every frame), where the spread is below {:e} of the metric's scale, or with one seed; {}.",
        crate::interval::SPREAD_TOLERANCE,
        crate::interval::coverage_caveat()
    )
}

/// The warning for a test set of `blocks` < [`FEW_BLOCKS`] blocks, else `None`.
pub fn few_blocks_warning(blocks: usize) -> Option<String> {
    few_blocks_note("test set", blocks).map(|n| format!("Warning: {n}"))
}

/// The warning clause for `what` (the test set, the drives' routes, the ablation's routes)
/// resting on `blocks` < [`FEW_BLOCKS`] blocks, with the coverage the simulation measured for
/// that many blocks ([`crate::interval::coverage_note`]), else `None`.
pub fn few_blocks_note(what: &str, blocks: usize) -> Option<String> {
    (blocks < FEW_BLOCKS).then(|| {
        format!(
            "the {what} has only {blocks} blocks (fewer than {FEW_BLOCKS}): the test-set variance rests on few blocks, so the intervals are coarse{}; read them as a rough guide.",
            crate::interval::coverage_note(blocks)
        )
    })
}

/// The test set's blocks: frame index → block key, for the test-split frames of the file.
pub struct TestBlocks {
    by_frame: BTreeMap<usize, (u32, u64)>,
    /// The test set's checksum.
    pub checksum: String,
    /// Distinct blocks among the test frames.
    pub count: usize,
}

impl TestBlocks {
    /// The blocks of `results.test`: `steerlab_data::split::time_blocks` with the file's own
    /// `split.block_s`, restricted to its test-split frames.
    pub fn read(dir: &Path, results: &Results) -> Result<Self> {
        let ds = open_data(dir, &results.test.path)?;
        let blocks = steerlab_data::split::time_blocks(
            ds.timestamps_s(),
            ds.sequence_ids(),
            ds.meta().split.block_s,
        );
        let by_frame: BTreeMap<usize, (u32, u64)> = ds
            .indices(Split::Test)
            .into_iter()
            .map(|i| (i, blocks[i]))
            .collect();
        let count = by_frame.values().collect::<BTreeSet<_>>().len();
        Ok(Self {
            by_frame,
            checksum: ds.checksum(),
            count,
        })
    }

    /// The block of test frame `i`.
    pub fn of(&self, i: usize) -> Option<(u32, u64)> {
        self.by_frame.get(&i).copied()
    }
}

/// The seeds two rows share, in the baseline's order: (seed, baseline run, compared run).
fn paired_seeds<'r>(a: &'r Row, b: &'r Row) -> Vec<(u64, &'r str, &'r str)> {
    a.seeds
        .iter()
        .filter_map(|sa| {
            let sb = b.seeds.iter().find(|sb| sb.seed == sa.seed)?;
            Some((sa.seed, sa.run.as_str(), sb.run.as_str()))
        })
        .collect()
}

/// The MSE comparison of rows `a` (baseline) and `b` over their paired seeds with
/// predictions; `None` when no seed has both runs' predictions.
pub(crate) fn compare_mse(
    a: &Row,
    b: &Row,
    preds: &BTreeMap<String, Predictions>,
    blocks: &TestBlocks,
) -> Result<Option<MseComparison>> {
    let mut items = Vec::new();
    let (mut ma, mut mb) = (Vec::new(), Vec::new());
    let mut same = true;
    for (_, ra, rb) in paired_seeds(a, b) {
        let (Some(pa), Some(pb)) = (preds.get(ra), preds.get(rb)) else {
            continue;
        };
        if pa.index != pb.index {
            return Err(ReportError::DifferentFrames {
                a: ra.to_string(),
                b: rb.to_string(),
            });
        }
        let mut seed_items = Vec::with_capacity(pa.index.len());
        same &= pa
            .pred
            .iter()
            .zip(&pb.pred)
            .all(|(x, y)| (x - y).abs() <= SAME_MODEL_TOL_DEG);
        for (k, &i) in pa.index.iter().enumerate() {
            let block = blocks.of(i).ok_or_else(|| ReportError::NotATestFrame {
                run: ra.to_string(),
                frame: i,
            })?;
            let sq = |p: &Predictions| (p.pred[k] - p.truth[k]).powi(2);
            seed_items.push((block, sq(pa), sq(pb)));
        }
        let n = seed_items.len() as f64;
        ma.push(seed_items.iter().map(|x| x.1).sum::<f64>() / n);
        mb.push(seed_items.iter().map(|x| x.2).sum::<f64>() / n);
        items.push(seed_items);
    }
    if items.is_empty() {
        return Ok(None);
    }
    let Some(interval) = BlockSums::from_items(&items).interval() else {
        return Ok(None);
    };
    let interval = interval.flag_same_model(same);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    Ok(Some(MseComparison {
        baseline: a.strategy,
        strategy: b.strategy,
        baseline_mse_deg2: mean(&ma),
        mse_deg2: mean(&mb),
        interval,
    }))
}

/// A test block: (sequence id, time block), as `steerlab_data::split::time_blocks` gives it.
type BlockKey = (u32, u64);

/// One seed's images of both models: (frame, share) of the baseline's and the compared
/// model's images.
type SeedImages = (Vec<(usize, f64)>, Vec<(usize, f64)>);

/// The region names of the share comparisons.
const REGIONS: [&str; 3] = ["Left", "Center", "Right"];

/// The attention analyses (`saliency.json`) of rows `a` and `b` for the seeds that have both.
fn attention_pairs(dir: &Path, a: &Row, b: &Row) -> Vec<(AttentionReport, AttentionReport)> {
    let read = |run: &str| {
        let path = dir
            .join(run)
            .join(run_files::SALIENCY_DIR)
            .join(run_files::SALIENCY_JSON);
        AttentionReport::read(&path).ok()
    };
    paired_seeds(a, b)
        .into_iter()
        .filter_map(|(_, ra, rb)| Some((read(ra)?, read(rb)?)))
        .collect()
}

/// Why no share comparison is drawn from `pairs`: some model's shares rest on fewer images
/// with trusted lane lines than its policy's minimum (`None` when every model has enough).
fn thin_shares(pairs: &[(AttentionReport, AttentionReport)]) -> Option<String> {
    let reports: Vec<&AttentionReport> = pairs.iter().flat_map(|(a, b)| [a, b]).collect();
    let thin: Vec<&&AttentionReport> = reports.iter().filter(|r| !r.has_enough_shares()).collect();
    let first = thin.first()?;
    let used: Vec<String> = reports
        .iter()
        .map(|r| format!("{}/{}", r.trust.used, r.samples))
        .collect();
    Some(format!(
        "No saliency-share finding: {} of the {} models have their shares from fewer than {} images with trusted lane lines (used/analysed images per model: {}).",
        thin.len(),
        reports.len(),
        first.trust_policy.min_frames,
        used.join(", ")
    ))
}

/// The share comparisons (whole image, ROI) of rows `a` and `b` over the paired seeds that
/// have both attention analyses; empty when none has, or when some model's shares rest on
/// too few images ([`AttentionReport::has_enough_shares`]).
pub(crate) fn compare_shares(
    dir: &Path,
    a: &Row,
    b: &Row,
    blocks: &TestBlocks,
) -> (Vec<ShareComparison>, Vec<ShareComparison>) {
    compare_share_pairs(&attention_pairs(dir, a, b), blocks)
}

/// [`compare_shares`] of analyses already read.
fn compare_share_pairs(
    pairs: &[(AttentionReport, AttentionReport)],
    blocks: &TestBlocks,
) -> (Vec<ShareComparison>, Vec<ShareComparison>) {
    let mut out = (Vec::new(), Vec::new());
    if pairs.is_empty() || thin_shares(pairs).is_some() {
        return out;
    }
    for roi in [false, true] {
        for (k, what) in REGIONS.into_iter().enumerate() {
            let value = |r: &AttentionReport| -> Vec<(usize, f64)> {
                r.images
                    .iter()
                    .filter_map(|i| {
                        let s = if roi { i.shares_roi } else { i.shares }?;
                        Some((i.frame, [s.left, s.center, s.right][k]))
                    })
                    .collect()
            };
            let per_seed: Vec<SeedImages> = pairs
                .iter()
                .map(|(ra, rb)| (value(ra), value(rb)))
                .filter(|(va, vb)| !va.is_empty() && !vb.is_empty())
                .collect();
            if per_seed.len() < pairs.len() || per_seed.is_empty() {
                continue;
            }
            let same_data = pairs.iter().all(|(ra, rb)| {
                ra.data_checksum == blocks.checksum && rb.data_checksum == blocks.checksum
            });
            if let Some(c) = share_by_blocks(&per_seed, blocks, same_data, what) {
                if roi { &mut out.1 } else { &mut out.0 }.push(c);
            }
        }
    }
    out
}

/// One share comparison: by test blocks of paired images when both models of every seed
/// have the same images of the test set, else from the image-level variances.
fn share_by_blocks(
    per_seed: &[SeedImages],
    blocks: &TestBlocks,
    same_data: bool,
    what: &'static str,
) -> Option<ShareComparison> {
    let paired = same_data
        && per_seed.iter().all(|(va, vb)| {
            va.len() == vb.len()
                && va.iter().zip(vb).all(|(x, y)| x.0 == y.0)
                && va.iter().all(|x| blocks.of(x.0).is_some())
        });
    if paired {
        let items: Vec<Vec<(BlockKey, f64, f64)>> = per_seed
            .iter()
            .map(|(va, vb)| {
                va.iter()
                    .zip(vb)
                    .map(|(x, y)| (blocks.of(x.0).expect("checked"), x.1, y.1))
                    .collect()
            })
            .collect();
        if let Some(interval) = BlockSums::from_items(&items).interval() {
            return Some(ShareComparison {
                what,
                interval,
                by_blocks: true,
            });
        }
    }
    image_level(per_seed).map(|interval| ShareComparison {
        what,
        interval,
        by_blocks: false,
    })
}

/// The fallback for unpaired images: `d_s = mean_B − mean_A` per seed and the test-set
/// variance `(1/n²) Σ_s (var_A,s / n_A,s + var_B,s / n_B,s)` (images as independent draws),
/// on `Σ images − 2n` degrees of freedom.
fn image_level(per_seed: &[SeedImages]) -> Option<PairedInterval> {
    let stats = |v: &[(usize, f64)]| {
        let n = v.len() as f64;
        let m = v.iter().map(|x| x.1).sum::<f64>() / n;
        let var = if v.len() > 1 {
            v.iter().map(|x| (x.1 - m).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        (m, var / n, v.len())
    };
    let n = per_seed.len() as f64;
    let mut d = Vec::new();
    let (mut var, mut images) = (0.0, 0usize);
    for (va, vb) in per_seed {
        let (a, b) = (stats(va), stats(vb));
        d.push(b.0 - a.0);
        var += a.1 + b.1;
        images += a.2 + b.2;
    }
    let df = (images as f64 - 2.0 * n).max(1.0);
    let scale = per_seed
        .iter()
        .flat_map(|(va, vb)| va.iter().chain(vb))
        .map(|x| x.1.abs())
        .sum::<f64>()
        / images.max(1) as f64;
    seed_paired_interval(
        &d,
        TestVariance {
            var: var / (n * n),
            df,
            blocks: df.round() as usize + 1,
        },
        scale,
    )
}

/// The full sentence of one question's answer for `model`: the MSE comparison, the share
/// comparisons (no verdict where the MSE comparison found the same model) and the drives;
/// with the number of intervals it states.
fn question_text(
    dir: &Path,
    a: &Row,
    b: &Row,
    mse: &MseComparison,
    blocks: &TestBlocks,
    model: &str,
) -> (String, usize) {
    let mut intervals = 1;
    let mut text = mse_sentence(mse, model);
    let pairs = attention_pairs(dir, a, b);
    let (mut whole, mut roi) = compare_share_pairs(&pairs, blocks);
    // The same model's saliency is the same model's: no share verdict either.
    for c in whole.iter_mut().chain(roi.iter_mut()) {
        c.interval = c.interval.flag_same_model(mse.interval.same_model);
    }
    intervals += whole.len() + roi.len();
    if !whole.is_empty() || !roi.is_empty() {
        text += " ";
        text += &share_sentence(&whole, &roi);
    } else if let Some(note) = thin_shares(&pairs) {
        text += " ";
        text += &note;
    }
    if let Some(mut d) = crate::driving::compare_drives(a, b) {
        // The same model drives the same: no driving verdict either.
        let same = mse.interval.same_model;
        d.interval = d.interval.flag_same_model(same);
        d.autonomy = d.autonomy.map(|i| i.flag_same_model(same));
        intervals += 1 + usize::from(d.autonomy.is_some());
        text += " ";
        text += &crate::driving::drive_sentence(&d);
    }
    match crate::drivestats::compare_recovery(dir, a, b) {
        Ok(Some(r)) => {
            intervals += 1;
            text += " ";
            text += &crate::drivestats::recovery_comparison_clause(a.strategy, b.strategy, &r);
        }
        Ok(None) => {}
        Err(e) => text += &format!(" Recovery not compared: {}.", crate::error::full_chain(&e)),
    }
    (text, intervals)
}

/// The research questions answered per architecture from an experiment folder, each with the
/// seed-paired MSE interval and, where the runs have attention analyses, the region-share
/// intervals (module docs). `preds` are the runs' predictions by run folder.
pub fn answer(
    dir: &Path,
    results: &Results,
    preds: &BTreeMap<String, Predictions>,
) -> Result<Findings> {
    let blocks = TestBlocks::read(dir, results)?;
    let mut answers = Vec::new();
    let mut intervals = 0usize;
    let mut seeds_used = BTreeSet::new();
    let mut contrasts = primary_contrasts(results, preds, &blocks)?;
    for &arch in &results.config.archs {
        for q in &QUESTIONS {
            let row = |s: Strategy| {
                results
                    .rows
                    .iter()
                    .find(|r| r.arch == arch && r.strategy == s)
            };
            let (Some(a), Some(b)) = (row(q.baseline), row(q.compared)) else {
                continue;
            };
            let Some(mse) = compare_mse(a, b, preds, &blocks)? else {
                continue;
            };
            seeds_used.insert(mse.interval.seeds);
            let (text, n) = question_text(dir, a, b, &mse, &blocks, arch.display_name());
            intervals += n;
            answers.push((q.text.to_string(), text));
            let is_primary = contrasts.iter().any(|c| {
                c.model == arch.display_name()
                    && (c.mse.strategy, c.mse.baseline) == (mse.strategy, mse.baseline)
            });
            if !is_primary {
                contrasts.push(Contrast {
                    model: arch.display_name().to_string(),
                    mse,
                    primary: None,
                });
            }
        }
        if let Some(text) = crate::driving::offline_vs_driving(results, arch) {
            intervals += 1;
            answers.push((OFFLINE_VS_DRIVING.to_string(), text));
        }
        if let Some((text, n)) = crate::drivestats::closed_loop_finding(dir, results, arch) {
            intervals += n;
            answers.push((CLOSED_LOOP.to_string(), text));
        }
        if let Some((question, text, n)) = budget_finding(results, arch, preds, &blocks)? {
            intervals += n;
            answers.push((question, text));
        }
    }
    let (shift, n) = crate::shift::findings(dir, results)?;
    intervals += n;
    answers.extend(shift);
    let seeds = seeds_used
        .iter()
        .next_back()
        .copied()
        .unwrap_or(results.config.all_seeds().len());
    Ok(Findings {
        method: method_sentence(intervals, seeds, blocks.count, &results.test.path),
        warning: few_blocks_warning(blocks.count),
        answers,
        contrasts,
    })
}

/// The primary questions of `[findings] primary` that the study has both rows of, as
/// contrasts with Holm-adjusted p-values (a question without both rows' predictions is left
/// out, and the family is the questions answered).
fn primary_contrasts(
    results: &Results,
    preds: &BTreeMap<String, Predictions>,
    blocks: &TestBlocks,
) -> Result<Vec<Contrast>> {
    let mut out = Vec::new();
    for (arch, compared, baseline, _) in results.config.findings.resolve(&results.config.archs) {
        let row = |s: Strategy| {
            results
                .rows
                .iter()
                .find(|r| r.arch == arch && r.strategy == s)
        };
        let (Some(a), Some(b)) = (row(baseline), row(compared)) else {
            continue;
        };
        if let Some(mse) = compare_mse(a, b, preds, blocks)? {
            out.push(Contrast {
                model: arch.display_name().to_string(),
                mse,
                primary: None,
            });
        }
    }
    let all = vec![true; out.len()];
    crate::primary::adjust(&mut out, &all);
    Ok(out)
}

/// The smallest budget N from which every budget (in increasing order; `(N, significantly
/// lower)`) is significantly lower, the last included; `None` when the largest is not.
fn from_n_on(lower: &[(usize, bool)]) -> Option<usize> {
    let tail = lower.iter().rev().take_while(|l| l.1).count();
    (tail > 0).then(|| lower[lower.len() - tail].0)
}

/// The budget finding of `arch`: the comparison `[budget] compare = [a, b]` named before any
/// result, the smallest budget N at which `a` trained on N labels has a significantly lower
/// test MSE than Table I's `b`, seed-paired like every MSE question, with every budget's
/// interval. `None` without budget rows for `arch`; the question, the sentence and the number
/// of intervals otherwise.
fn budget_finding(
    results: &Results,
    arch: steerlab_spec::Arch,
    preds: &BTreeMap<String, Predictions>,
    blocks: &TestBlocks,
) -> Result<Option<(String, String, usize)>> {
    let [a, b] = results.config.budget.compare;
    let mut points: Vec<&steerlab_study::BudgetRow> = results
        .budget
        .iter()
        .filter(|r| r.arch == arch && r.strategy == a)
        .collect();
    if points.is_empty() {
        return Ok(None);
    }
    points.sort_by_key(|r| r.frames);
    let question = format!(
        "(Beyond the paper, named before the results) From how many labelled left-hand frames does {a} beat {b}?"
    );
    let model = arch.display_name();
    let Some(base) = results
        .rows
        .iter()
        .find(|r| r.arch == arch && r.strategy == b)
    else {
        return Ok(Some((
            question,
            format!("{model}: {b} is not part of this study, so the comparison was not made."),
            0,
        )));
    };
    let mut lower = Vec::new();
    let mut clauses = Vec::new();
    for p in &points {
        let Some(c) = compare_mse(base, &p.as_row(), preds, blocks)? else {
            continue;
        };
        let i = &c.interval;
        lower.push((p.frames, i.significant() && i.diff < 0.0));
        clauses.push((
            *i,
            format!(
                "N = {}: {:.3} vs {:.3} deg², {:+.3} [{:+.3}, {:+.3}], {}",
                p.frames,
                c.mse_deg2,
                c.baseline_mse_deg2,
                i.diff,
                i.ci95[0],
                i.ci95[1],
                verdict(i)
            ),
        ));
    }
    let Some((last, _)) = clauses.last() else {
        return Ok(None);
    };
    let unit = over(last, "test blocks");
    let largest = points.last().map_or(0, |p| p.frames);
    let head = match from_n_on(&lower) {
        Some(n) => format!(
            "{model}: {a} has a significantly lower test MSE than {b} from N = {n} labelled target frames on"
        ),
        None if lower.iter().any(|l| l.1) => format!(
            "{model}: {a} has a significantly lower test MSE than {b} at some budgets but not at every larger one up to N = {largest}, so from no N on"
        ),
        None => format!(
            "{model}: at no budget up to N = {largest} does {a} have a significantly lower test MSE than {b}"
        ),
    };
    let n = clauses.len();
    let list: Vec<String> = clauses.into_iter().map(|(_, t)| t).collect();
    Ok(Some((
        question,
        format!(
            "{head} (seed-paired differences of {a} − {b}, 95 % intervals {unit}, unadjusted; every budget trained the same number of optimiser steps, N counting every target label read: {}).",
            list.join("; ")
        ),
        n,
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn interval(diff: f64, half: f64, seeds: usize, blocks: usize) -> PairedInterval {
        PairedInterval {
            diff,
            seeds,
            blocks,
            seed_var: (seeds > 1).then_some(half * half / 8.0),
            test_var: half * half / 8.0,
            se: half / crate::interval::t_quantile(0.975, 4.0),
            df: 4.0,
            ci95: [diff - half, diff + half],
            mdd80: half * 1.3,
            test_df: 4.0,
            no_spread: false,
            same_model: false,
        }
    }

    fn mse(base: f64, m: f64, half: f64, seeds: usize) -> MseComparison {
        MseComparison {
            baseline: Strategy::Finetuned,
            strategy: Strategy::FinetunedFlipped,
            baseline_mse_deg2: base,
            mse_deg2: m,
            interval: interval(m - base, half, seeds, 20),
        }
    }

    #[test]
    fn an_interval_covering_zero_says_no_significant_difference() {
        let s = mse_sentence(&mse(2.0, 1.5, 0.6, 3), "PilotNet");
        assert_eq!(
            s,
            "PilotNet: finetuned-flipped vs finetuned: test MSE -25 % [-55, +5], no significant difference (mean over 3 seeds 1.500 vs 2.000 deg²; seed-paired difference -0.500 deg², 95 % interval [-1.100, +0.100] over 3 seeds and 20 test blocks, exploratory, unadjusted, p = 0.082; smallest difference detectable with 80 % power: 0.780 deg²)."
        );
        let s = mse_sentence(&mse(2.0, 1.0, 0.6, 2), "PilotNet");
        assert!(
            s.contains("[-1.600, -0.400] over 2 seeds")
                && s.contains(": significant;")
                && s.contains("lowered the test MSE by 50 %"),
            "{s}"
        );
    }

    #[test]
    fn one_seed_is_labelled() {
        let s = mse_sentence(&mse(2.0, 1.5, 0.6, 1), "ResNet-18");
        assert!(
            s.contains("over 20 test blocks (one seed: training randomness not counted)"),
            "{s}"
        );
        assert!(s.contains("(1.500 vs 2.000 deg²;"), "{s}");
        assert!(
            method_sentence(7, 1, 20, "data/target.steer")
                .contains("one seed: training randomness not counted")
        );
    }

    #[test]
    fn from_n_on_needs_every_larger_budget() {
        assert_eq!(
            from_n_on(&[(50, false), (150, true), (500, true)]),
            Some(150)
        );
        // Significant at 150 but not at 500: from no N on (the old rule said 150).
        assert_eq!(from_n_on(&[(50, false), (150, true), (500, false)]), None);
        assert_eq!(
            from_n_on(&[(50, true), (150, false), (500, true)]),
            Some(500)
        );
        assert_eq!(from_n_on(&[]), None);
    }

    #[test]
    fn fewer_than_20_blocks_warn() {
        assert!(few_blocks_warning(20).is_none());
        let w = few_blocks_warning(5).unwrap();
        assert!(w.contains("only 5 blocks") && w.contains("coarse"), "{w}");
    }

    #[test]
    fn image_level_fallback_counts_images_as_independent() {
        let a: Vec<(usize, f64)> = (0..10).map(|i| (i, 10.0 + (i % 2) as f64)).collect();
        let b: Vec<(usize, f64)> = (100..110).map(|i| (i, 12.0 + (i % 2) as f64)).collect();
        let i = image_level(&[(a.clone(), b.clone()), (a, b)]).unwrap();
        assert!((i.diff - 2.0).abs() < 1e-12);
        // var over images 0.2778 / 10 per model, two models, two seeds: / n² = / 4, × 2 seeds.
        let v = 10.0 / 36.0 / 10.0;
        assert!(
            (i.test_var - 2.0 * (2.0 * v) / 4.0).abs() < 1e-12,
            "{}",
            i.test_var
        );
        assert_eq!(i.seed_var, Some(0.0));
    }

    #[test]
    fn shares_of_paired_images_use_their_test_blocks() {
        // 10 test frames in 5 blocks (two frames each), 2 seeds; both models of a seed saw
        // the same 6 images. B's Left share is 2 points above A's on every image, plus a
        // block-dependent wobble.
        let blocks = TestBlocks {
            by_frame: (0..10).map(|i| (i, (0, (i / 2) as u64))).collect(),
            checksum: "c".into(),
            count: 5,
        };
        let seed = |off: f64| -> SeedImages {
            let frames = [0usize, 2, 4, 5, 7, 9];
            let a = frames.iter().map(|&f| (f, 20.0 + f as f64)).collect();
            let b = frames
                .iter()
                .map(|&f| (f, 22.0 + f as f64 + off * ((f / 2) as f64 - 2.0)))
                .collect();
            (a, b)
        };
        let per_seed = [seed(0.1), seed(-0.1)];
        let c = share_by_blocks(&per_seed, &blocks, true, "Left").unwrap();
        assert!(c.by_blocks);
        assert_eq!((c.interval.seeds, c.interval.blocks), (2, 5));
        assert!(!c.interval.contains_zero(), "{:?}", c.interval);
        assert!(
            share_clause(&c).starts_with("Left +2.0 points ["),
            "{}",
            share_clause(&c)
        );
        // Another file's images (a checksum that is not the test set's) are not paired.
        let c = share_by_blocks(&per_seed, &blocks, false, "Left").unwrap();
        assert!(!c.by_blocks);
        assert!(share_sentence(&[c], &[]).contains("treats images as independent"));
    }

    /// The computed sentences on fixed intervals: a significant improvement, a significant
    /// loss, no significant difference, one seed, the saliency sentence, the method and the
    /// warning.
    #[test]
    fn sentences_snapshot() {
        let share = |what, d: f64, half, by_blocks| ShareComparison {
            what,
            interval: interval(d, half, 3, 20),
            by_blocks,
        };
        let text = [
            mse_sentence(&mse(2.0, 0.5, 0.6, 3), "PilotNet"),
            mse_sentence(&mse(1.0, 1.52, 0.5, 3), "ResNet-18"),
            mse_sentence(&mse(0.689, 0.7, 0.25, 3), "PilotNet"),
            mse_sentence(&mse(0.689, 0.7, 0.25, 1), "PilotNet"),
            share_sentence(
                &[
                    share("Left", -3.25, 1.75, true),
                    share("Center", 0.4, 1.0, true),
                    share("Right", 2.85, 3.0, true),
                ],
                &[share("Left", -1.0, 0.5, true)],
            ),
            share_sentence(&[share("Left", 0.3, 0.2, false)], &[]),
            method_sentence(21, 3, 20, "data/target-test.steer"),
            few_blocks_warning(5).unwrap(),
        ];
        insta::assert_snapshot!(text.join("\n"));
    }
}
