//! What the progress display says of the replicates while a study runs: per architecture how
//! many replicates are complete, and the difference each primary question could detect with
//! the replicates evaluated so far.
//!
//! The detectable difference here is the replicate term alone: `(t_{n−1, 1−α/2} +
//! t_{n−1, 0.80}) · s / √n`, with `s` the standard deviation over the `n` replicates of the
//! paired difference in test MSE (compared − baseline, both evaluated), `α = 0.05 / k` for a
//! primary family of `k` questions. It is what [`crate::replicate_budget`] plans with, in
//! deg² instead of units of `s`. The report's figure also counts the test set's sampling, so
//! it is at least as large. It is shown for information only: the number of replicates is
//! fixed before the run, and nothing stops or extends a run on it (an interval is not valid
//! under stopping on the data).

use std::collections::BTreeSet;
use std::path::Path;

use steerlab_spec::Arch;
use steerlab_study::jobs::{Graph, Job};
use steerlab_study::{ExperimentConfig, PlannedRun, Strategy};

/// One architecture's replicates in a running study.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplicateProgress {
    /// The architecture.
    pub arch: Arch,
    /// Replicates whose every job is done.
    pub done: usize,
    /// Replicates planned.
    pub total: usize,
    /// Per primary question of the architecture: `compared vs baseline`, the replicates with
    /// both models evaluated, and the difference detectable with them (deg²; `None` below 2
    /// replicates).
    pub detectable: Vec<(String, usize, Option<f64>)>,
}

/// The replicate progress of `graph` in `dir`, with `is_done` telling which jobs are done.
pub fn replicate_progress(
    cfg: &ExperimentConfig,
    dir: &Path,
    graph: &Graph,
    is_done: &dyn Fn(&Job) -> bool,
) -> Vec<ReplicateProgress> {
    let questions = cfg.findings.resolve(&cfg.archs);
    let level = 1.0 - 0.05 / questions.len().max(1) as f64;
    cfg.archs
        .iter()
        .map(|&arch| {
            let seeds: BTreeSet<u64> = runs_of(graph, arch).map(|(_, r)| r.seed).collect();
            let done = seeds
                .iter()
                .filter(|&&s| runs_of(graph, arch).all(|(j, r)| r.seed != s || is_done(j)))
                .count();
            let detectable = questions
                .iter()
                .filter(|q| q.0 == arch)
                .map(|&(_, compared, baseline, _)| {
                    let diffs = paired_diffs(dir, graph, arch, compared, baseline, is_done);
                    let label = format!("{} vs {}", compared.as_str(), baseline.as_str());
                    (label, diffs.len(), detectable_deg2(&diffs, level))
                })
                .collect();
            ReplicateProgress {
                arch,
                done,
                total: seeds.len(),
                detectable,
            }
        })
        .collect()
}

/// The jobs of `graph` that belong to a replicate of `arch` (every job with a planned run).
fn runs_of(graph: &Graph, arch: Arch) -> impl Iterator<Item = (&Job, &PlannedRun)> {
    graph
        .jobs
        .iter()
        .filter_map(|j| j.run().map(|r| (j, r)))
        .filter(move |(_, r)| r.arch == arch)
}

/// Per replicate with both Table I models of `arch` evaluated: compared − baseline test MSE.
fn paired_diffs(
    dir: &Path,
    graph: &Graph,
    arch: Arch,
    compared: Strategy,
    baseline: Strategy,
    is_done: &dyn Fn(&Job) -> bool,
) -> Vec<f64> {
    let mse = |strategy: Strategy, seed: u64| {
        let job = graph.jobs.iter().find(|j| {
            j.stage() == "eval"
                && j.run().is_some_and(|r| {
                    r.arch == arch && r.strategy == strategy && r.seed == seed && r.budget.is_none()
                })
        })?;
        if !is_done(job) {
            return None;
        }
        let run_dir = dir.join(job.run()?.dir());
        crate::jobs::eval::eval_mse(&run_dir)
    };
    let seeds: BTreeSet<u64> = runs_of(graph, arch).map(|(_, r)| r.seed).collect();
    seeds
        .into_iter()
        .filter_map(|s| Some(mse(compared, s)? - mse(baseline, s)?))
        .collect()
}

/// `(t_{n−1, 1−(1−level)/2} + t_{n−1, 0.80}) · s / √n` of the differences (module docs).
fn detectable_deg2(diffs: &[f64], level: f64) -> Option<f64> {
    let n = diffs.len();
    if n < 2 {
        return None;
    }
    let mean = diffs.iter().sum::<f64>() / n as f64;
    let var = diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let df = (n - 1) as f64;
    let t = steerlab_report::interval::t_quantile;
    Some((t(1.0 - (1.0 - level) / 2.0, df) + t(0.80, df)) * (var / n as f64).sqrt())
}

impl ReplicateProgress {
    /// `pilotnet 2/5 replicates, finetuned-flipped vs finetuned detectable ≈ 1.23 deg² (n = 2)`.
    pub fn message(&self) -> String {
        let mut s = format!("{} {}/{} replicates", self.arch, self.done, self.total);
        for (label, n, d) in &self.detectable {
            if let Some(d) = d {
                s += &format!(", {label} detectable ≈ {d:.2} deg² (n = {n})");
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_detectable_difference_needs_two_replicates_and_shrinks_with_more() {
        assert_eq!(detectable_deg2(&[0.5], 0.975), None);
        let three = detectable_deg2(&[0.5, -0.5, 0.1], 0.975).unwrap();
        let six = detectable_deg2(&[0.5, -0.5, 0.1, 0.5, -0.5, 0.1], 0.975).unwrap();
        assert!(six < three, "{six} vs {three}");
        // n = 2, s = 1/√2·|d1 − d2|: (t_{1,.9875} + t_{1,.8}) · s / √2.
        let two = detectable_deg2(&[1.0, 0.0], 0.975).unwrap();
        let t = steerlab_report::interval::t_quantile;
        let want = (t(0.9875, 1.0) + t(0.8, 1.0)) * (0.5f64).sqrt() / 2f64.sqrt();
        assert!((two - want).abs() < 1e-12, "{two} vs {want}");
    }

    #[test]
    fn a_fresh_study_has_no_replicate_done_and_nothing_detectable() {
        let cfg = ExperimentConfig::quick();
        let graph = Graph::of(&cfg);
        let dir = std::env::temp_dir().join("steerlab-replicate-progress-none");
        let p = replicate_progress(&cfg, &dir, &graph, &|_| false);
        assert_eq!(p.len(), cfg.archs.len());
        for r in &p {
            assert_eq!(r.done, 0);
            assert!(r.total >= 1);
            assert!(r.detectable.iter().all(|(_, n, d)| *n == 0 && d.is_none()));
            assert_eq!(r.message(), format!("{} 0/{} replicates", r.arch, r.total));
        }
        let all = replicate_progress(&cfg, &dir, &graph, &|_| true);
        assert!(all.iter().all(|r| r.done == r.total));
    }
}
