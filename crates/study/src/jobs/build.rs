//! Building the graph of a study, one stage at a time ([`Builder`]): the data, the Table I
//! runs (train, eval, saliency, drive), the budget curve's runs (train, eval, drive), the
//! side × look ablation (its worlds' data and a shift job per model), and the report. Each
//! job's hash covers its id, its inputs, `threads_per_job` and its dependencies' hashes.

use serde::Serialize;
use sha2::{Digest, Sha256};
use steerlab_spec::AdaptMethod;

use super::{DataJob, Graph, Job, JobKind, saliency_images};
use crate::config::ExperimentConfig;
use crate::plan::{PlannedRun, budget_plan, plan};
use crate::shift::World;
use crate::strategy::{Method, Side};

/// `train-<arch>-<strategy>-s<seed>` and the like.
fn run_job_id(stage: &str, r: &PlannedRun) -> String {
    format!("{stage}-{}-s{}", r.name(), r.seed)
}

/// `data-source`, or `data-source-s<r>` for replicate `r`'s own drive.
fn data_id(side: &str, r: Option<u64>) -> String {
    match r {
        Some(r) => format!("data-{side}-s{r}"),
        None => format!("data-{side}"),
    }
}

/// The `[adapt]` settings a baseline's run depends on.
fn adapt_inputs(cfg: &ExperimentConfig, r: &PlannedRun) -> serde_json::Value {
    let a = &cfg.adapt;
    match r.strategy.recipe().method {
        Method::Adapt(AdaptMethod::Coral) => match a.coral_lambda {
            Some(lambda) => serde_json::json!({"coral_lambda": lambda}),
            None => serde_json::json!({"coral_lambda": "balanced"}),
        },
        Method::Adapt(AdaptMethod::Dann) => {
            serde_json::json!({"dann_lambda": a.dann_lambda, "dann_hidden": a.dann_hidden})
        }
        Method::Adapt(AdaptMethod::Joint) => {
            serde_json::json!({"joint_target_share": a.joint_target_share})
        }
        Method::L2Sp => match a.l2_sp_alpha {
            Some(alpha) => serde_json::json!({"l2_sp_alpha": alpha}),
            None => serde_json::json!({"l2_sp_alphas": a.l2_sp_alphas}),
        },
        Method::AdaBn | Method::Supervised => serde_json::json!({}),
    }
}

/// What a drive job reads of `cfg`: the left-hand routes (of the target's side and look when
/// it sets them), the drive stage and the target's conditions.
fn drive_inputs(cfg: &ExperimentConfig) -> serde_json::Value {
    let mut v = serde_json::json!({
        "domain": "left-hand",
        "drive": to_value(&cfg.drive),
        "conditions": to_value(&cfg.target.conditions),
    });
    // Only a world set apart changes the hash (the default study's drives keep theirs).
    if cfg.target.side.is_some() || cfg.target.look.is_some() {
        v["world"] = serde_json::json!({"side": cfg.target.side, "look": cfg.target.look});
    }
    v
}

/// SHA-256 of `value`'s JSON, hex.
fn hash_of(value: &serde_json::Value) -> String {
    let digest = Sha256::digest(value.to_string().as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

fn to_value<T: Serialize>(t: &T) -> serde_json::Value {
    serde_json::to_value(t).expect("config types serialise")
}

/// The graph under construction: the jobs so far, in order, and what later stages need of the
/// earlier ones.
struct Builder<'a> {
    /// The configuration, resolved.
    cfg: &'a ExperimentConfig,
    /// The jobs so far, every one after its dependencies.
    jobs: Vec<Job>,
    /// The Table I runs ([`plan`]), which fine-tuned and budget runs start from.
    runs: Vec<PlannedRun>,
    /// The data job of the test set: `data-test` (held-out routes) or `data-target`.
    test_job: &'static str,
    /// The jobs the report waits for.
    finals: Vec<String>,
}

impl<'a> Builder<'a> {
    fn new(cfg: &'a ExperimentConfig) -> Self {
        Self {
            cfg,
            jobs: Vec::new(),
            runs: plan(cfg),
            test_job: "data-target",
            finals: Vec::new(),
        }
    }

    /// Adds the job `id`, hashing `inputs` with its dependencies' hashes (which come first).
    fn push(&mut self, id: String, kind: JobKind, deps: Vec<String>, inputs: serde_json::Value) {
        let dep_hashes: Vec<String> = deps
            .iter()
            .map(|d| {
                self.jobs
                    .iter()
                    .find(|j| &j.id == d)
                    .map(|j| j.hash.clone())
                    .expect("dependencies come first")
            })
            .collect();
        let hash = hash_of(&serde_json::json!({
            "id": id,
            "inputs": inputs,
            "threads_per_job": self.cfg.threads_per_job,
            "deps": dep_hashes,
        }));
        self.jobs.push(Job {
            id,
            kind,
            deps,
            hash,
        });
    }

    /// The source and target drives (one pair per replicate when replicates have their own
    /// worlds), the held-out test routes when the target has them, and the budget subsets
    /// when there is a budget curve.
    fn data(&mut self) {
        let cfg = self.cfg;
        let replicates: Vec<Option<u64>> = if cfg.varies_world() {
            cfg.all_seeds().into_iter().map(Some).collect()
        } else {
            vec![None]
        };
        for &r in &replicates {
            self.drives(r);
        }
        if cfg.target.test_routes.is_some() && cfg.target.steer.is_none() {
            let test = serde_json::json!({"domain": "left-hand", "data": to_value(&cfg.target)});
            self.push(
                "data-test".into(),
                JobKind::Data(DataJob::Test),
                vec![],
                test,
            );
            self.test_job = "data-test";
        }
        // The budget subsets come with the data, so a budget larger than the target train
        // split fails before any training.
        if !budget_plan(cfg).is_empty() {
            let deps = replicates.iter().map(|&r| data_id("target", r)).collect();
            self.push(
                "data-budget".into(),
                JobKind::Data(DataJob::Budget),
                deps,
                serde_json::json!({"sizes": to_value(&cfg.budget.sizes), "seeds": cfg.all_seeds()}),
            );
        }
    }

    /// The source and target drives of replicate `r` (`None`: the one pair every seed shares),
    /// each side's settings with the replicate's simulator seed.
    fn drives(&mut self, r: Option<u64>) {
        let cfg = self.cfg;
        let data = |domain: &str, c: &crate::DataConfig, side: Side| {
            let mut c = c.clone();
            if let Some(seed) = r {
                c.sim_seed = cfg.world_seed(side, seed);
            }
            serde_json::json!({"domain": domain, "data": to_value(&c)})
        };
        let source = data("right-hand", &cfg.source, Side::Source);
        self.push(
            data_id("source", r),
            JobKind::Data(DataJob::Source(r)),
            vec![],
            source,
        );
        let mut drive = cfg.target.clone();
        drive.test_routes = None;
        let target = data("left-hand", &drive, Side::Target);
        self.push(
            data_id("target", r),
            JobKind::Data(DataJob::Target(r)),
            vec![],
            target,
        );
    }

    /// The data job of replicate `seed`'s drive of `side`.
    fn drive_job(&self, side: Side, seed: u64) -> String {
        data_id(side.as_str(), self.cfg.varies_world().then_some(seed))
    }

    /// The train job of the Table I run `r` starts from.
    fn init_dep(&self, r: &PlannedRun, what: &str) -> Option<String> {
        let init = r.init.as_ref()?;
        let from = self.runs.iter().find(|p| &p.dir() == init).expect(what);
        Some(run_job_id("train", from))
    }

    /// Every Table I run: train, eval, saliency (when images are sampled) and drive (when
    /// there are routes).
    fn table_runs(&mut self) {
        for r in self.runs.clone() {
            let mut deps = vec![self.drive_job(r.data, r.seed)];
            // Joint, CORAL and DANN train on the source side with the target frames too.
            if r.data == Side::Source && r.strategy.recipe().method != Method::Supervised {
                deps.push(self.drive_job(Side::Target, r.seed));
            }
            deps.extend(self.init_dep(&r, "a fine-tuned run starts from a planned run"));
            let train = self.train(&r, deps);
            self.eval(&r, &train);
            self.saliency(&r, &train);
            self.drive(&r, train);
        }
    }

    /// Every run of the budget curve: train, eval and drive (when there are routes).
    fn budget_runs(&mut self) {
        for r in budget_plan(self.cfg) {
            let mut deps = vec!["data-budget".to_string()];
            if r.data == Side::Source {
                deps.push(self.drive_job(Side::Source, r.seed));
            }
            deps.extend(self.init_dep(&r, "a budget run starts from a Table I run"));
            let train = self.train(&r, deps);
            self.eval(&r, &train);
            self.drive(&r, train);
        }
    }

    /// The train job of `r` (its id returned): its recipe, hyper-parameters, seed and
    /// precision, a budget run's budget, and a baseline's `[adapt]` settings.
    fn train(&mut self, r: &PlannedRun, deps: Vec<String>) -> String {
        let cfg = self.cfg;
        let mut inputs = serde_json::json!({
            "arch": r.arch.to_string(),
            "strategy": r.strategy.to_string(),
            "hyper": to_value(&r.hyper),
            "seed": r.seed,
            "precision": to_value(&cfg.precision),
        });
        // A Table I run reads its mirroring, a budget run its budget (its mirroring is its
        // strategy's). A JSON object is written with its keys sorted, in any order of insertion.
        match r.budget {
            None => inputs["flip"] = r.flip.into(),
            Some(b) => inputs["budget"] = b.label().into(),
        }
        // The baselines' settings are inputs of their runs only (the paper's keep their
        // hashes).
        if r.strategy.recipe().method != Method::Supervised {
            inputs["adapt"] = adapt_inputs(cfg, r);
        }
        let id = run_job_id("train", r);
        self.push(id.clone(), JobKind::Train(r.clone()), deps, inputs);
        id
    }

    /// The eval job of `r`, on the test set (and the target data's preparation).
    fn eval(&mut self, r: &PlannedRun, train: &str) {
        let id = run_job_id("eval", r);
        let target = self.drive_job(Side::Target, r.seed);
        let deps = vec![train.into(), self.test_job.into(), target];
        let inputs = serde_json::json!({"eval_batch": self.cfg.eval_batch});
        self.push(id.clone(), JobKind::Eval(r.clone()), deps, inputs);
        self.finals.push(id);
    }

    /// The saliency job of `r`, when the attention stage samples images.
    fn saliency(&mut self, r: &PlannedRun, train: &str) {
        let cfg = self.cfg;
        if cfg.attention.samples == 0 {
            return;
        }
        let id = run_job_id("saliency", r);
        let inputs = serde_json::json!({
            "attention": to_value(&cfg.attention),
            "images": saliency_images(cfg, r.arch),
        });
        let deps = vec![train.into(), self.test_job.into()];
        self.push(id.clone(), JobKind::Saliency(r.clone()), deps, inputs);
        self.finals.push(id);
    }

    /// The drive job of `r`, when the drive stage has routes.
    fn drive(&mut self, r: &PlannedRun, train: String) {
        if self.cfg.drive.routes.is_empty() {
            return;
        }
        let id = run_job_id("drive", r);
        let inputs = drive_inputs(self.cfg);
        self.push(id.clone(), JobKind::Drive(r.clone()), vec![train], inputs);
        self.finals.push(id);
    }

    /// The side × look ablation, when it is on: the held-out routes of every world, then a
    /// shift job per model of its strategies.
    fn shift(&mut self) {
        let cfg = self.cfg;
        if cfg.ablation.is_off() {
            return;
        }
        let mut data_ids = Vec::new();
        for w in World::ALL {
            let id = format!("data-shift-{}", w.id());
            let inputs = serde_json::json!({
                "world": w.id(),
                "routes": to_value(&cfg.ablation.routes),
                "data": to_value(&cfg.target),
            });
            self.push(id.clone(), JobKind::Data(DataJob::Shift(w)), vec![], inputs);
            data_ids.push(id);
        }
        let models: Vec<PlannedRun> = self
            .runs
            .iter()
            .filter(|r| cfg.ablation.strategies.contains(&r.strategy))
            .cloned()
            .collect();
        for r in &models {
            let mut deps = vec![run_job_id("train", r)];
            deps.extend(data_ids.iter().cloned());
            // The drives render frames as the target data were prepared.
            deps.push(self.drive_job(Side::Target, r.seed));
            let id = run_job_id("shift", r);
            let inputs = serde_json::json!({
                "eval_batch": cfg.eval_batch,
                "drive": cfg.ablation.drive.then(|| drive_inputs(cfg)),
            });
            self.push(id.clone(), JobKind::Shift(r.clone()), deps, inputs);
            self.finals.push(id);
        }
    }

    /// The report, after every final job; the graph.
    fn report(mut self) -> Graph {
        let finals = std::mem::take(&mut self.finals);
        let inputs = serde_json::json!({"config": to_value(self.cfg)});
        self.push("report".into(), JobKind::Report, finals, inputs);
        Graph { jobs: self.jobs }
    }
}

impl Graph {
    /// The graph of `cfg`, with its machine-dependent choices resolved
    /// ([`ExperimentConfig::resolved`]): the scheduler builds it from the config as given, the
    /// jobs from the resolved copy in `jobs/config.toml`, and both must hash alike.
    pub fn of(cfg: &ExperimentConfig) -> Self {
        let resolved = cfg.resolved();
        let mut b = Builder::new(&resolved);
        b.data();
        b.table_runs();
        b.budget_runs();
        b.shift();
        b.report()
    }
}
