//! The study as a graph of jobs: data → pretraining (arch, flip, seed) → fine-tuning →
//! evaluation → saliency → report. Every job has an id (a file-name- and Slurm-safe string),
//! the ids it depends on, and a hash of everything it reads: its part of the configuration,
//! `threads_per_job` and the hashes of the jobs it depends on. A job whose done-marker holds its
//! current hash is finished; a change of the configuration changes exactly the hashes of the
//! affected jobs and their dependants, which are then redone.
//!
//! Markers live in `DIR/jobs/` ([`markers`](crate::markers)), one file per job, so that jobs
//! running on several machines of a cluster never share a lock.

use serde::{Deserialize, Serialize};
use steerlab_spec::Arch;

use crate::config::ExperimentConfig;
use crate::layout::files;
use crate::plan::PlannedRun;
use crate::shift::World;

mod build;

/// What a job does.
#[derive(Debug, Clone, PartialEq)]
pub enum JobKind {
    /// Simulates (and selects) a dataset, or checks the user's `.steer` file.
    Data(DataJob),
    /// Trains one run (pretraining or fine-tuning).
    Train(PlannedRun),
    /// Evaluates a run's best checkpoint on the test set.
    Eval(PlannedRun),
    /// Saliency and lane regions of a run's model on its sample of test images.
    Saliency(PlannedRun),
    /// A run's model drives the held-out left-hand routes in closed loop.
    Drive(PlannedRun),
    /// A run's model is evaluated (and drives) in every world of the side × look ablation.
    Shift(PlannedRun),
    /// `results.json`, Table I, the figures, the findings and the HTML report.
    Report,
}

/// The three datasets of a study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DataJob {
    /// The right-hand drive (of one replicate, when replicates have their own worlds).
    Source(Option<u64>),
    /// The left-hand drive (train / val, and test when it has no held-out routes; of one
    /// replicate, when replicates have their own worlds).
    Target(Option<u64>),
    /// The held-out left-hand routes.
    Test,
    /// The label-budget subsets of the target train split, per seed and size.
    Budget,
    /// The held-out routes of one world of the side × look ablation.
    Shift(World),
}

impl DataJob {
    /// `source`, `target`, `test`, `budget`, `shift`.
    pub fn as_str(self) -> &'static str {
        match self {
            DataJob::Source(_) => "source",
            DataJob::Target(_) => "target",
            DataJob::Test => "test",
            DataJob::Budget => "budget",
            DataJob::Shift(_) => "shift",
        }
    }
}

/// One job of the graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// `data-source`, `train-pilotnet-source-s1`, `eval-…`, `saliency-…`, `report`.
    pub id: String,
    /// What it does.
    pub kind: JobKind,
    /// The jobs that must finish first.
    pub deps: Vec<String>,
    /// SHA-256 (hex) of its inputs and of its dependencies' hashes.
    pub hash: String,
}

impl Job {
    /// The stage: `data`, `train`, `eval`, `saliency`, `drive`, `shift` or `report`.
    pub fn stage(&self) -> &'static str {
        match self.kind {
            JobKind::Data(_) => "data",
            JobKind::Train(_) => "train",
            JobKind::Eval(_) => "eval",
            JobKind::Saliency(_) => "saliency",
            JobKind::Drive(_) => "drive",
            JobKind::Shift(_) => "shift",
            JobKind::Report => "report",
        }
    }

    /// The planned run of a train, eval, saliency, drive or shift job.
    pub fn run(&self) -> Option<&PlannedRun> {
        match &self.kind {
            JobKind::Train(r)
            | JobKind::Eval(r)
            | JobKind::Saliency(r)
            | JobKind::Drive(r)
            | JobKind::Shift(r) => Some(r),
            _ => None,
        }
    }

    /// Jobs of the same cost class share it (an ETA guesses a waiting job's time from the
    /// finished jobs of its class): stage, architecture and training stage.
    pub fn cost_class(&self) -> String {
        match self.run() {
            Some(r) => format!("{}-{}-{:?}", self.stage(), r.arch, r.stage),
            None => self.id.clone(),
        }
    }
}

/// Where the datasets of a study are, relative to the experiment folder (or as the user gave
/// them): with replicates that vary their world, each replicate's source and target drives
/// under `data/seed-<s>/`.
#[derive(Debug, Clone, PartialEq)]
pub struct DataPaths {
    /// The right-hand `.steer` file (of replicate `<s>`: the `{seed}` placeholder filled).
    source: String,
    /// The left-hand `.steer` file (likewise).
    target: String,
    /// The file of the test set (its Test split): the held-out routes, or the target.
    pub test: String,
    /// Whether every replicate has its own drives.
    per_replicate: bool,
}

impl DataPaths {
    /// The paths of `cfg`'s datasets.
    pub fn of(cfg: &ExperimentConfig) -> Self {
        let per_replicate = cfg.varies_world();
        let side = |c: &crate::DataConfig, name: &str| match &c.steer {
            Some(p) => p.display().to_string(),
            None => format!("{}/{name}.steer", files::DATA_DIR),
        };
        let target = side(&cfg.target, "target");
        let test = if cfg.target.test_routes.is_some() && cfg.target.steer.is_none() {
            format!("{}/target-test.steer", files::DATA_DIR)
        } else {
            target.clone()
        };
        Self {
            source: side(&cfg.source, "source"),
            target,
            test,
            per_replicate,
        }
    }

    /// The right-hand `.steer` file replicate `seed` trains on.
    pub fn source(&self, seed: u64) -> String {
        self.of_replicate(&self.source, seed)
    }

    /// The left-hand `.steer` file replicate `seed` trains on (and, without held-out routes,
    /// is evaluated on).
    pub fn target(&self, seed: u64) -> String {
        self.of_replicate(&self.target, seed)
    }

    /// `data/x.steer`, or `data/seed-<s>/x.steer` when replicates have their own worlds.
    fn of_replicate(&self, path: &str, seed: u64) -> String {
        match path.strip_prefix(&format!("{}/", files::DATA_DIR)) {
            Some(name) if self.per_replicate => {
                format!("{}/seed-{seed}/{name}", files::DATA_DIR)
            }
            _ => path.to_string(),
        }
    }

    /// The subset of `size` labelled target train frames drawn for `seed`:
    /// `data/budget/seed-<s>/n-<N>.steer`.
    pub fn budget(seed: u64, size: crate::BudgetSize) -> String {
        format!(
            "{}/budget/seed-{seed}/n-{}.steer",
            files::DATA_DIR,
            size.label()
        )
    }
}

/// The whole graph, in an order where every job comes after its dependencies.
#[derive(Debug, Clone, PartialEq)]
pub struct Graph {
    /// The jobs.
    pub jobs: Vec<Job>,
}

impl Graph {
    /// The job `id`.
    pub fn get(&self, id: &str) -> Option<&Job> {
        self.jobs.iter().find(|j| j.id == id)
    }

    /// The graph as written to `jobs/graph.json` (id, stage, dependencies, hash of each job).
    pub fn to_json(&self) -> String {
        let jobs: Vec<serde_json::Value> = self
            .jobs
            .iter()
            .map(|j| {
                serde_json::json!({
                    "id": j.id,
                    "stage": j.stage(),
                    "deps": j.deps,
                    "hash": j.hash,
                })
            })
            .collect();
        serde_json::to_string_pretty(&serde_json::json!({ "jobs": jobs })).expect("json") + "\n"
    }

    /// The longest chain of dependent jobs by `seconds(job)` (the critical path), from the
    /// first job to the last, and its total seconds.
    pub fn critical_path(&self, seconds: impl Fn(&Job) -> f64) -> (Vec<String>, f64) {
        let mut best: Vec<(f64, Option<usize>)> = Vec::with_capacity(self.jobs.len());
        for j in &self.jobs {
            let (from, t) = j
                .deps
                .iter()
                .filter_map(|d| self.jobs.iter().position(|x| &x.id == d))
                .map(|i| (Some(i), best[i].0))
                .fold((None, 0.0), |acc, x| if x.1 > acc.1 { x } else { acc });
            best.push((t + seconds(j), from));
        }
        let Some(mut at) = (0..best.len()).max_by(|&a, &b| best[a].0.total_cmp(&best[b].0)) else {
            return (Vec::new(), 0.0);
        };
        let total = best[at].0;
        let mut path = vec![self.jobs[at].id.clone()];
        while let Some(prev) = best[at].1 {
            path.push(self.jobs[prev].id.clone());
            at = prev;
        }
        path.reverse();
        (path, total)
    }
}

impl Graph {
    /// The jobs' indices in the order a scheduler with free workers should start them: the
    /// longest chain of `cost` that a job heads (its own and its dependants' down to the
    /// report) first, so the long chains (ResNet-18's pretraining → fine-tuning → saliency)
    /// start early and the last workers do not idle behind one of them; ties in graph order.
    pub fn by_priority(&self, cost: impl Fn(&Job) -> f64) -> Vec<usize> {
        let index: std::collections::HashMap<&str, usize> = self
            .jobs
            .iter()
            .enumerate()
            .map(|(i, j)| (j.id.as_str(), i))
            .collect();
        // Dependants come after their dependencies, so one pass from the end suffices.
        let mut level: Vec<f64> = self.jobs.iter().map(&cost).collect();
        for i in (0..self.jobs.len()).rev() {
            for d in &self.jobs[i].deps {
                if let Some(&k) = index.get(d.as_str()) {
                    let via = cost(&self.jobs[k]) + level[i];
                    if via > level[k] {
                        level[k] = via;
                    }
                }
            }
        }
        let mut order: Vec<usize> = (0..self.jobs.len()).collect();
        order.sort_by(|&a, &b| level[b].total_cmp(&level[a]).then(a.cmp(&b)));
        order
    }
}

/// Test images per saliency job of `arch`: `attention.samples` for PilotNet,
/// `attention.resnet18_samples` (at most `samples`) for ResNet-18.
pub fn saliency_images(cfg: &ExperimentConfig, arch: Arch) -> usize {
    match arch {
        Arch::PilotNet => cfg.attention.samples,
        Arch::ResNet18 => cfg.attention.resnet18_samples.min(cfg.attention.samples),
    }
}

/// The seed of a saliency job's image sample: the attention seed mixed with the training
/// seed, so that every seed looks at its own images (the sample is spread over seeds) while
/// all strategies of one seed and architecture look at the same ones (their shares are paired).
pub fn saliency_sample_seed(cfg: &ExperimentConfig, seed: u64) -> u64 {
    cfg.attention
        .seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(seed)
}

#[cfg(test)]
mod golden;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::budget_plan;

    #[test]
    fn the_graph_orders_dependencies_first_and_names_every_job_once() {
        let cfg = ExperimentConfig::quick();
        let g = Graph::of(&cfg);
        let mut seen = std::collections::HashSet::new();
        for j in &g.jobs {
            for d in &j.deps {
                assert!(
                    seen.contains(d.as_str()),
                    "{} before its dependency {d}",
                    j.id
                );
            }
            assert!(seen.insert(j.id.as_str()), "{} twice", j.id);
        }
        // 4 + 4 PilotNet and 4 + 1 ResNet-18 runs per replicate, each trained, evaluated,
        // explained and driven.
        let seeds = cfg.all_seeds().len();
        let n = (8 + 5) * seeds;
        // The budget curve: its data job, and train, eval and drive of each of its runs.
        let budget = 1 + 3 * budget_plan(&cfg).len();
        // Every replicate's own source and target drive, and the shared test routes.
        assert_eq!(g.jobs.len(), 2 * seeds + 1 + 4 * n + budget + 1);
        let b = g.get("train-pilotnet-finetuned-flipped-b20-s2").unwrap();
        assert_eq!(b.deps, ["data-budget", "train-pilotnet-source-flipped-s2"]);
        let ff = g.get("train-pilotnet-finetuned-flipped-s2").unwrap();
        assert_eq!(
            ff.deps,
            ["data-target-s2", "train-pilotnet-source-flipped-s2"]
        );
        // The from-scratch baselines read the target frames too; AdaBN and L2-SP start from
        // the source model.
        let coral = g.get("train-pilotnet-coral-s1").unwrap();
        assert_eq!(coral.deps, ["data-source-s1", "data-target-s1"]);
        let adabn = g.get("train-resnet18-adabn-s2").unwrap();
        assert_eq!(adabn.deps, ["data-target-s2", "train-resnet18-source-s2"]);
        // Every replicate is evaluated on the one shared test set.
        let eval = g.get("eval-resnet18-source-s2").unwrap();
        assert_eq!(
            eval.deps,
            ["train-resnet18-source-s2", "data-test", "data-target-s2"]
        );
        // Seeds keep their meaning: one shared world.
        let init = ExperimentConfig {
            replicates: None,
            ..cfg.clone()
        };
        let gi = Graph::of(&init);
        let ff = gi.get("train-pilotnet-finetuned-flipped-s2").unwrap();
        assert_eq!(ff.deps, ["data-target", "train-pilotnet-source-flipped-s2"]);
        assert!(gi.get("data-source-s1").is_none());
        assert_eq!(g.jobs.last().unwrap().id, "report");
    }

    /// The scheduler builds the graph from the config as given, the jobs from the resolved
    /// copy in `jobs/config.toml`: both must hash alike. The precision changes exactly the
    /// training jobs and their dependants.
    #[test]
    fn auto_precision_hashes_as_its_resolved_value() {
        use steerlab_spec::PrecisionChoice;
        let auto = ExperimentConfig {
            precision: PrecisionChoice::Auto,
            ..ExperimentConfig::quick()
        };
        assert_eq!(Graph::of(&auto), Graph::of(&auto.resolved()));
        let fp32 = ExperimentConfig {
            precision: PrecisionChoice::Fp32,
            ..auto.clone()
        };
        let bf16 = ExperimentConfig {
            precision: PrecisionChoice::Bf16Mixed,
            ..auto
        };
        let (ga, gb) = (Graph::of(&fp32), Graph::of(&bf16));
        for (ja, jb) in ga.jobs.iter().zip(&gb.jobs) {
            let data = ja.id.starts_with("data-");
            assert_eq!(ja.hash == jb.hash, data, "{}", ja.id);
        }
    }

    #[test]
    fn a_change_redoes_exactly_the_affected_jobs_and_their_dependants() {
        let a = ExperimentConfig::quick();
        let mut b = a.clone();
        b.finetune.pilotnet.lr *= 2.0;
        let (ga, gb) = (Graph::of(&a), Graph::of(&b));
        let changed: Vec<&str> = ga
            .jobs
            .iter()
            .zip(&gb.jobs)
            .filter(|(x, y)| x.hash != y.hash)
            .map(|(x, _)| x.id.as_str())
            .collect();
        for id in &changed {
            assert!(
                id.contains("pilotnet-finetuned")
                    || id.contains("pilotnet-l2-sp")
                    || *id == "report",
                "{id} changed"
            );
        }
        // The PilotNet cells of the fine-tuning stage (finetuned, finetuned-flipped, l2-sp) × 2
        // seeds × (train, eval, saliency, drive), the budget runs (2 sizes × 2 seeds × train,
        // eval, drive) and the report.
        assert_eq!(changed.len(), 3 * 2 * 4 + 2 * 2 * 3 + 1, "{changed:?}");
        // A baseline's own setting redoes its cell only.
        let mut d = a.clone();
        d.adapt.coral_lambda = Some(0.5);
        let gd = Graph::of(&d);
        let changed: Vec<&str> = ga
            .jobs
            .iter()
            .zip(&gd.jobs)
            .filter(|(x, y)| x.hash != y.hash)
            .map(|(x, _)| x.id.as_str())
            .collect();
        assert_eq!(changed.len(), 2 * 4 + 1, "{changed:?}");
        assert!(
            changed
                .iter()
                .all(|id| id.contains("coral") || *id == "report")
        );
        let mut c = a.clone();
        c.threads_per_job = 2;
        let gc = Graph::of(&c);
        assert!(ga.jobs.iter().zip(&gc.jobs).all(|(x, y)| x.hash != y.hash));
        assert_eq!(Graph::of(&a), ga, "hashes are deterministic");
    }

    #[test]
    fn the_ablation_adds_its_worlds_and_models_and_changes_no_other_job() {
        let off = ExperimentConfig::default();
        let mut on = off.clone();
        on.with_shift();
        let (a, b) = (Graph::of(&off), Graph::of(&on));
        for j in &a.jobs {
            let k = b.get(&j.id).expect("every job stays");
            if j.id == "report" {
                assert_ne!(j.hash, k.hash, "the report reads the ablation");
            } else {
                assert_eq!(j.hash, k.hash, "{} is not redone", j.id);
            }
        }
        let data: Vec<&str> = b
            .jobs
            .iter()
            .filter(|j| matches!(j.kind, JobKind::Data(DataJob::Shift(_))))
            .map(|j| j.id.as_str())
            .collect();
        assert_eq!(
            data,
            [
                "data-shift-right-us",
                "data-shift-left-us",
                "data-shift-left-au",
                "data-shift-right-au"
            ]
        );
        let shift: Vec<&Job> = b.jobs.iter().filter(|j| j.stage() == "shift").collect();
        // 3 strategies × 2 architectures × 3 seeds.
        assert_eq!(shift.len(), 18);
        let j = b.get("shift-resnet18-finetuned-flipped-s2").unwrap();
        assert!(
            j.deps
                .contains(&"train-resnet18-finetuned-flipped-s2".to_string())
        );
        assert!(j.deps.contains(&"data-shift-left-au".to_string()));
        assert!(b.get("report").unwrap().deps.contains(&j.id));
        assert!(b.get("shift-resnet18-adabn-s1").is_none());
        // Driving in every world is an input of the shift jobs only.
        let mut no_drive = on.clone();
        no_drive.ablation.drive = false;
        let c = Graph::of(&no_drive);
        assert_ne!(c.get(&j.id).unwrap().hash, j.hash);
        assert_eq!(
            c.get("data-shift-left-au").unwrap().hash,
            b.get("data-shift-left-au").unwrap().hash
        );
    }

    #[test]
    fn the_heads_of_the_longest_chains_start_first() {
        let g = Graph::of(&ExperimentConfig::quick());
        let cost = |j: &Job| match j.run() {
            Some(r) if r.arch == Arch::ResNet18 && j.stage() == "train" => 10.0,
            _ => 1.0,
        };
        let order = g.by_priority(cost);
        assert_eq!(order.len(), g.jobs.len());
        let pos = |id: &str| {
            let i = g.jobs.iter().position(|j| j.id == id).unwrap();
            order.iter().position(|&k| k == i).unwrap()
        };
        // ResNet-18's chains outrank PilotNet's; a dependency still outranks its dependant.
        assert!(pos("train-resnet18-source-s1") < pos("train-pilotnet-source-s1"));
        assert!(pos("data-source-s1") < pos("train-resnet18-source-s1"));
        assert!(pos("train-resnet18-source-s1") < pos("train-resnet18-finetuned-s1"));
        assert_eq!(
            order.last().copied(),
            Some(g.jobs.len() - 1),
            "the report last"
        );
    }

    #[test]
    fn the_critical_path_is_the_longest_chain() {
        let g = Graph::of(&ExperimentConfig::quick());
        let (path, total) = g.critical_path(|j| if j.stage() == "train" { 10.0 } else { 1.0 });
        // data, pretrain, fine-tune, eval or saliency, report.
        assert_eq!(total, 1.0 + 10.0 + 10.0 + 1.0 + 1.0);
        assert_eq!(path.first().map(String::as_str), Some("data-source-s1"));
        assert_eq!(path.last().map(String::as_str), Some("report"));
    }
}
