//! The experiment definition (a TOML file, `steerlab experiment CONFIG.toml`): data sizes, architectures and the
//! hyper-parameters of pretraining and fine-tuning. Every field has a default; an unknown key
//! is an error naming the key, file and line.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use steerlab_lanes::{LaneDetectorConfig, TrustPolicy};
use steerlab_spec::{Arch, PrecisionChoice, SaliencyConfig};

use crate::error::StudyError;
use crate::shift::AblationConfig;
use crate::strategy::{Stage, Strategy};

/// Which strategies beyond the paper's four a study runs (`--suite`), applied over a
/// configuration by [`ExperimentConfig::with_overrides`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Suite {
    /// The paper's four strategies only ([`ExperimentConfig::without_extras`]).
    Paper,
    /// Every baseline, the whole budget curve and the ablation
    /// ([`ExperimentConfig::with_every_extra`]).
    Full,
    /// The study as configured, plus the side × look ablation
    /// ([`ExperimentConfig::with_shift`]).
    Shift,
}

impl Suite {
    /// Applies the suite to `cfg`.
    pub fn apply(self, cfg: &mut ExperimentConfig) {
        match self {
            Suite::Paper => cfg.without_extras(),
            Suite::Full => cfg.with_every_extra(),
            Suite::Shift => cfg.with_shift(),
        }
    }
}

impl std::str::FromStr for Suite {
    type Err = ConfigError;

    /// `paper`, `full` or `shift`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "paper" => Ok(Suite::Paper),
            "full" => Ok(Suite::Full),
            "shift" => Ok(Suite::Shift),
            _ => Err(ConfigError {
                key: "suite".into(),
                value: format!("{s:?}"),
                reason: "expected paper, full or shift".into(),
            }),
        }
    }
}

/// What the command line overrides in an experiment's configuration (each `None`: the
/// configuration's own).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    /// `--precision`: the training arithmetic.
    pub precision: Option<PrecisionChoice>,
    /// `--seeds`: the training seeds.
    pub seeds: Option<Vec<u64>>,
    /// `--suite`: the strategies beyond the paper's.
    pub suite: Option<Suite>,
    /// `--budget`: the budget curve's sizes (applied after the suite, so it wins over a
    /// suite's sizes).
    pub budget: Option<Vec<BudgetSize>>,
}

/// The whole experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Training seeds: every (architecture, strategy) cell is trained once per seed (a seed
    /// sets model initialisation and batch order; the data stay the same). The old key
    /// `seed = N` reads as `seeds = [N]`.
    #[serde(alias = "seed", deserialize_with = "seeds::one_or_many")]
    pub seeds: Vec<u64>,
    /// libtorch threads of every job (training, evaluation, saliency). Results depend on it
    /// (float sums are split per thread), never on how many jobs run at once.
    pub threads_per_job: usize,
    /// Architectures to run (the four strategies each).
    pub archs: Vec<Arch>,
    /// Right-hand (source) data.
    pub source: DataConfig,
    /// Left-hand (target) data.
    pub target: DataConfig,
    /// Pretraining hyper-parameters per architecture (strategies `source`, `source-flipped`).
    pub pretrain: PerArch,
    /// Fine-tuning hyper-parameters per architecture (`finetuned`, `finetuned-flipped`).
    pub finetune: PerArch,
    /// Frames per inference batch in evaluation.
    pub eval_batch: usize,
    /// Saliency and lane regions on the target test split (Table I's attention columns).
    pub attention: AttentionConfig,
    /// Arithmetic of every training step: `auto` (the default: bf16-mixed on CPUs with
    /// native bfloat16, else fp32; [`PrecisionChoice::resolve`]), `fp32` or `bf16-mixed`.
    /// Evaluation and saliency are fp32. A study folder records the resolved value in
    /// `jobs/config.toml`, so its jobs (on any node) train alike.
    pub precision: PrecisionChoice,
    /// Closed-loop driving of every model on held-out left-hand routes (Table I's Autonomy and
    /// Interventions/km columns).
    pub drive: DriveConfig,
    /// Domain-adaptation baselines beyond the paper's four strategies (`[adapt]`).
    pub adapt: AdaptConfig,
    /// The label-budget curve (`[budget]`): the label-using strategies trained on N labelled
    /// target frames.
    pub budget: BudgetConfig,
    /// The side × look ablation (`[ablation]`, `--suite shift`): models evaluated in the four
    /// simulator worlds of (driving side, look). Off by default, and then omitted from the
    /// printed configuration.
    #[serde(skip_serializing_if = "AblationConfig::is_off")]
    pub ablation: AblationConfig,
}

/// One label budget: a number of labelled target train frames, or all of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(untagged)]
pub enum BudgetSize {
    /// N frames.
    Frames(usize),
    /// The whole target train split (`"all"`).
    All(AllFrames),
}

/// The keyword `"all"` of [`BudgetSize::All`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum AllFrames {
    /// `"all"`.
    #[serde(rename = "all")]
    All,
}

impl BudgetSize {
    /// The whole target train split.
    pub const ALL: BudgetSize = BudgetSize::All(AllFrames::All);

    /// `50` or `all`: the suffix of its run folders (`-b50`, `-ball`) and its label.
    pub fn label(self) -> String {
        match self {
            BudgetSize::Frames(n) => n.to_string(),
            BudgetSize::All(_) => "all".into(),
        }
    }

    /// Its frames of a target train split of `train_frames`, or an error naming both
    /// numbers when it asks for more.
    pub fn frames(self, train_frames: usize) -> Result<usize, String> {
        match self {
            BudgetSize::All(_) => Ok(train_frames),
            BudgetSize::Frames(n) if n <= train_frames => Ok(n),
            BudgetSize::Frames(n) => Err(format!(
                "a label budget of {n} frames is more than the {train_frames} frames of the target train split"
            )),
        }
    }
}

/// Parses `--budget`: comma-separated frame counts and `all`, e.g. `50,150,500,all`.
pub fn parse_budget(s: &str) -> Result<Vec<BudgetSize>, ConfigError> {
    let bad = |reason: String| ConfigError {
        key: "budget.sizes".into(),
        value: format!("{s:?}"),
        reason,
    };
    let mut out = Vec::new();
    for t in s.split(',').map(str::trim) {
        let size = if t == "all" {
            BudgetSize::ALL
        } else {
            BudgetSize::Frames(
                t.parse::<usize>()
                    .map_err(|_| bad(format!("{t:?} is neither a number of frames nor `all`")))?,
            )
        };
        out.push(size);
    }
    check_budget(&out).map_err(bad)?;
    Ok(out)
}

/// Budgets must be at least 2 frames, distinct.
fn check_budget(sizes: &[BudgetSize]) -> Result<(), String> {
    for (i, s) in sizes.iter().enumerate() {
        if let BudgetSize::Frames(n) = s
            && *n < 2
        {
            return Err(format!("a budget of {n} frames is too small (at least 2)"));
        }
        if sizes[..i].contains(s) {
            return Err(format!("the budget {} is repeated", s.label()));
        }
    }
    Ok(())
}

/// The label-budget curve (`[budget]`): every label-using strategy of `strategies` is trained,
/// for every seed and architecture of `archs`, on N labelled frames of the target train
/// split for each N of `sizes`. N counts every target label the run reads: the subsets have no
/// validation frames, so the runs keep their last epoch (`best` = `last`). Every budget trains
/// for the same number of optimiser steps: those of the fine-tuning stage on the whole target
/// train split (⌈train frames / batch⌉ × epochs; joint training: its own, which do not depend
/// on N). The subsets are contiguous time blocks of the target train split (the split's
/// blocks), drawn in an order seeded per training seed, nested (N = 50 ⊂ 150 ⊂ …), the last
/// block truncated to reach N. N = 0 is the source model: plotted from Table I, not trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BudgetConfig {
    /// The budgets (frames, or `"all"`); empty: no budget curve.
    pub sizes: Vec<BudgetSize>,
    /// The label-using strategies trained at every budget (finetuned, finetuned-flipped,
    /// l2-sp, joint).
    pub strategies: Vec<Strategy>,
    /// Architectures of the curve (those also in the study's `archs`).
    pub archs: Vec<Arch>,
    /// The budget finding's comparison, named before any result: the smallest N at which
    /// `compare[0]` (a budget strategy) has a significantly lower test MSE than `compare[1]`
    /// (a Table I strategy of the study, typically a label-free one), seed-paired.
    pub compare: [Strategy; 2],
}

impl Default for BudgetConfig {
    /// No budget curve.
    fn default() -> Self {
        Self {
            sizes: Vec::new(),
            strategies: vec![Strategy::Finetuned, Strategy::FinetunedFlipped],
            archs: vec![Arch::PilotNet],
            compare: [Strategy::FinetunedFlipped, Strategy::SourceFlipped],
        }
    }
}

/// The domain-adaptation baselines of the study (`[adapt]`): which strategies beyond the
/// paper's four each architecture runs, and their hyper-parameters, chosen once from the
/// references and recorded here. They train with the stage tables' learning rate, L2, batch
/// and epochs (`joint`, `coral`, `dann` those of `pretrain`, `l2-sp` those of `finetune`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdaptConfig {
    /// Strategies beyond the paper's for PilotNet (`adabn` is refused: no batch norm).
    pub pilotnet: Vec<Strategy>,
    /// Strategies beyond the paper's for ResNet-18.
    pub resnet18: Vec<Strategy>,
    /// Weight λ of the CORAL loss (Sun & Saenko: 1, CORAL and task losses of a similar size).
    pub coral_lambda: f64,
    /// Largest coefficient λ of DANN's gradient reversal, reached by the schedule
    /// 2/(1 + e^(−10p)) − 1 (Ganin et al.: 1).
    pub dann_lambda: f64,
    /// Hidden width of DANN's domain classifier (two hidden layers; TLlib's design, 256 wide
    /// for PilotNet's 1,152 and ResNet-18's 512 features).
    pub dann_hidden: i64,
    /// Share of every `joint` batch drawn from the labelled target train split (TLlib's equal
    /// batches per domain: 0.5).
    pub joint_target_share: f64,
    /// L2-SP's coefficient α in the Keras form α·Σ(w − w₀)²; absent: the architecture's
    /// fine-tuning `l2` (the paper's 1e-4), so `l2-sp` differs from `finetuned` only in
    /// where the penalty pulls.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub l2_sp_alpha: Option<f64>,
}

impl Default for AdaptConfig {
    /// No baselines (the paper's study); the references' hyper-parameters.
    fn default() -> Self {
        Self {
            pilotnet: Vec::new(),
            resnet18: Vec::new(),
            coral_lambda: 1.0,
            dann_lambda: 1.0,
            dann_hidden: 256,
            joint_target_share: 0.5,
            l2_sp_alpha: None,
        }
    }
}

impl AdaptConfig {
    /// The baselines of `arch`.
    pub fn strategies(&self, arch: Arch) -> &[Strategy] {
        match arch {
            Arch::PilotNet => &self.pilotnet,
            Arch::ResNet18 => &self.resnet18,
        }
    }

    /// Every baseline for both architectures (`--suite full`): joint, CORAL, DANN and L2-SP
    /// for each, AdaBN for ResNet-18.
    pub fn full() -> Self {
        let all: Vec<Strategy> = Strategy::BEYOND_PAPER
            .into_iter()
            .filter(|s| *s != Strategy::AdaBn)
            .collect();
        let mut resnet18 = all.clone();
        resnet18.insert(3, Strategy::AdaBn);
        Self {
            pilotnet: all,
            resnet18,
            ..Self::default()
        }
    }
}

/// The drive stage: every model (every seed) drives the same held-out left-hand routes in
/// closed loop ([`steerlab_sim::closed_loop`]): NVIDIA's autonomy and interventions per km.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveConfig {
    /// Road seeds of the routes (none: no drive jobs). A route is the test unit of the
    /// driving figures.
    pub routes: Vec<u64>,
    /// Length of every route, km.
    pub km_per_route: f64,
    /// Camera frame rate of the drives, Hz (the left-hand data's 26 by default).
    pub fps: f64,
    /// Recovery trials per route (±0.5 m, ±3° starts; 0: none).
    pub recovery_trials: usize,
}

impl Default for DriveConfig {
    /// Four held-out routes of 150 m (0.6 km per model, about 21 s of driving; the road seeds
    /// of the test set's first four routes), no recovery trials: what the 4-minute share of
    /// the default study's time budget affords on 2 cores (measured: PilotNet drives 89
    /// camera frames/s per thread, ResNet-18 19; `steerlab drive` runs 20 recovery trials).
    fn default() -> Self {
        Self {
            routes: (1001..1005).collect(),
            km_per_route: 0.15,
            fps: 26.0,
            recovery_trials: 0,
        }
    }
}

/// The attention stage: which test images, how saliency is computed, how lanes are found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AttentionConfig {
    /// Test images sampled (seeded) for every PilotNet model, per seed (all of them if the
    /// test set is smaller); 0 skips saliency. Every seed draws its own sample; all strategies
    /// of one seed see the same images, so their shares are paired.
    pub samples: usize,
    /// Images for every ResNet-18 model, per seed: the first of the same seed's PilotNet sample
    /// (at most `samples`). ResNet-18's Integrated Gradients cost ~10× more per image, so the
    /// default, 34, spreads about 100 images per cell over the default 3 seeds: a seed's mean
    /// share then has a standard error of about sd/√34 (≈ 1–2 points for the 5–10-point
    /// image-to-image sd of the quick and default studies), below the seed-to-seed spread the
    /// intervals count.
    pub resnet18_samples: usize,
    /// Seed of the samples.
    pub seed: u64,
    /// Saliency method and its parameters (default: Integrated Gradients, 50 Gauss–Legendre
    /// steps, black baseline).
    pub saliency: SaliencyConfig,
    /// Lane detection: Canny thresholds, ROI, line fitting.
    pub lanes: LaneDetectorConfig,
    /// Which images' region shares count: by default only those whose two lane lines were
    /// both detected in the image and are both trusted (confidence ≥ 0.35); the others are
    /// excluded and counted in `saliency.json`, and a share comparison is drawn only where
    /// every model has at least `min_frames` (30) used images. `use_fallbacks = true` uses
    /// every image with two lines, fallbacks (previous frame, dataset median) included.
    pub trust: TrustPolicy,
}

impl Default for AttentionConfig {
    fn default() -> Self {
        Self {
            samples: 100,
            resnet18_samples: 34,
            seed: 0,
            saliency: SaliencyConfig::default(),
            lanes: LaneDetectorConfig::default(),
            trust: TrustPolicy::default(),
        }
    }
}

/// One side's data: a prepared `.steer` file of the user's, or a simulated recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DataConfig {
    /// A prepared `.steer` file to use instead of the simulator (its stored splits are used).
    pub steer: Option<PathBuf>,
    /// Driving side of a simulated side's world (`right-hand`, `left-hand`); absent: the
    /// side's own (the source right-hand, the target left-hand).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub side: Option<steerlab_sim::Domain>,
    /// Look of a simulated side's world (`us`, `au`); absent: its driving side's own (us for
    /// right-hand, au for left-hand).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub look: Option<steerlab_sim::Look>,
    /// Simulated frames before selection.
    pub frames: usize,
    /// Frame rate of the simulated recording.
    pub fps: f64,
    /// Simulator seed.
    pub sim_seed: u64,
    /// Frames kept by selection by steering variation (none: keep all).
    pub select: Option<usize>,
    /// Smallest gap between selected frames, seconds.
    pub min_gap_s: f64,
    /// Train / val / test shares.
    pub split: [f64; 3],
    /// Split block length, seconds.
    pub block_s: f64,
    /// Harder road and light conditions of a simulated side (grain, cracks, patches, faded
    /// markings, shadows, glare, wet road, dusk; each 0–1, 0 = off, the default).
    pub conditions: steerlab_sim::Conditions,
    /// Held-out simulated routes that form the test set of a simulated side (then its own
    /// drive should be split train / val only). `None`: the test set is the drive's test split.
    pub test_routes: Option<TestRoutes>,
    /// Recovery views of a simulated side's drive (NVIDIA's viewpoint augmentation, rendered
    /// exactly; `steerlab_sim::recovery`): off by default, the paper's method, and then
    /// omitted from the printed configuration. Never added to the held-out test routes; not
    /// combinable with `select` (selection by steering variation would favour the views).
    #[serde(skip_serializing_if = "steerlab_sim::RecoveryViews::is_off")]
    pub recovery: steerlab_sim::RecoveryViews,
}

/// Held-out simulated routes: one short drive per road seed, each selected by steering
/// variation at the density of the side's own drive (`select` / `frames`). A route is the
/// test set's resampling unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestRoutes {
    /// Simulator seed of every route (its road, scenery and driver).
    pub road_seeds: Vec<u64>,
    /// Length of every route, seconds.
    pub seconds: f64,
}

impl TestRoutes {
    /// `count` routes of `seconds` with road seeds `first, first + 1, …`.
    pub fn consecutive(first: u64, count: u64, seconds: f64) -> Self {
        Self {
            road_seeds: (first..first + count).collect(),
            seconds,
        }
    }
}

/// The `seeds` key: a list, or (the one-seed format) a single integer.
mod seeds {
    use serde::{Deserialize, Deserializer};

    #[derive(Deserialize)]
    #[serde(untagged)]
    enum OneOrMany {
        One(u64),
        Many(Vec<u64>),
    }

    pub(super) fn one_or_many<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u64>, D::Error> {
        Ok(match OneOrMany::deserialize(d)? {
            OneOrMany::One(s) => vec![s],
            OneOrMany::Many(v) => v,
        })
    }
}

/// Parses a `--seeds` value: a comma list (`1,2,3`) or an inclusive range (`1..=5`, also
/// `1..5` for 1–4 and `1-5` for 1–5); seeds must be distinct.
pub fn parse_seeds(s: &str) -> Result<Vec<u64>, ConfigError> {
    let bad = |reason: &str| ConfigError {
        key: "seeds".into(),
        value: format!("{s:?}"),
        reason: reason.into(),
    };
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
fn check_seeds(seeds: &[u64]) -> Result<(), String> {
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

/// Hyper-parameters of one training stage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hyper {
    /// Adam learning rate.
    pub lr: f64,
    /// L2 regularisation of conv/linear weights.
    pub l2: f64,
    /// Batch size.
    pub batch: usize,
    /// Epochs.
    pub epochs: u64,
}

/// [`Hyper`] for each architecture.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerArch {
    /// PilotNet.
    pub pilotnet: Hyper,
    /// ResNet-18.
    pub resnet18: Hyper,
}

impl PerArch {
    /// The hyper-parameters of `arch`.
    pub fn get(&self, arch: Arch) -> Hyper {
        match arch {
            Arch::PilotNet => self.pilotnet,
            Arch::ResNet18 => self.resnet18,
        }
    }

    fn with_epochs(mut self, pilotnet: u64, resnet18: u64) -> Self {
        self.pilotnet.epochs = pilotnet;
        self.resnet18.epochs = resnet18;
        self
    }

    fn with_batch(mut self, pilotnet: usize, resnet18: usize) -> Self {
        self.pilotnet.batch = pilotnet;
        self.resnet18.batch = resnet18;
        self
    }
}

impl DataConfig {
    /// The simulator settings of this side (its `side`, or `domain` when it sets none, and
    /// its `look`), or `None` when it is the user's `.steer` file: what `steerlab experiment`
    /// simulates, and what the report re-simulates.
    pub fn sim_config(&self, domain: steerlab_sim::Domain) -> Option<steerlab_sim::SimConfig> {
        self.steer.is_none().then(|| {
            let side = self.side.unwrap_or(domain);
            steerlab_sim::SimConfig {
                domain: side,
                frames: self.frames,
                fps: self.fps,
                seed: self.sim_seed,
                conditions: self.conditions.clone(),
                recovery: self.recovery.clone(),
                ..steerlab_sim::SimConfig::default()
            }
            .with_look(self.look.unwrap_or(side.default_look()))
        })
    }
}

impl Default for DataConfig {
    fn default() -> Self {
        Self {
            steer: None,
            side: None,
            look: None,
            frames: 3000,
            fps: 10.0,
            sim_seed: 1,
            select: None,
            min_gap_s: 0.1,
            split: [0.7, 0.15, 0.15],
            block_s: 15.0,
            conditions: steerlab_sim::Conditions::default(),
            test_routes: None,
            recovery: steerlab_sim::RecoveryViews::default(),
        }
    }
}

const PRETRAIN: Hyper = Hyper {
    lr: 1e-4,
    l2: 1e-3,
    batch: 128,
    epochs: 50,
};
const FINETUNE: Hyper = Hyper {
    lr: 1e-4,
    l2: 1e-4,
    batch: 128,
    epochs: 15,
};

impl Default for ExperimentConfig {
    /// The default scale: a 5-minute right-hand drive at 10 FPS, a 5-minute left-hand drive at
    /// 26 FPS with 1,500 frames selected; the paper's learning rates and L2, batch 32 (our data
    /// are 15–30× smaller than the paper's, so batch 128 would leave too few optimiser steps)
    /// and fewer epochs (PilotNet 15 + 15, ResNet-18 3 + 4); 3 seeds, trained in bf16-mixed
    /// where the CPU has native bfloat16 (`precision = "auto"`): the whole study takes 26
    /// minutes on a 2-core AMX Xeon (41 at fp32).
    fn default() -> Self {
        Self {
            seeds: vec![1, 2, 3],
            threads_per_job: 1,
            archs: vec![Arch::PilotNet, Arch::ResNet18],
            source: DataConfig::default(),
            target: DataConfig {
                frames: 7800,
                fps: 26.0,
                sim_seed: 2,
                select: Some(1500),
                block_s: 10.0,
                split: [0.85, 0.15, 0.0],
                test_routes: Some(TestRoutes::consecutive(1001, 20, 20.0)),
                ..DataConfig::default()
            },
            pretrain: PerArch {
                pilotnet: PRETRAIN,
                resnet18: PRETRAIN,
            }
            .with_epochs(15, 3)
            .with_batch(32, 32),
            finetune: PerArch {
                pilotnet: FINETUNE,
                resnet18: FINETUNE,
            }
            .with_epochs(15, 4)
            .with_batch(32, 32),
            eval_batch: 256,
            attention: AttentionConfig::default(),
            precision: PrecisionChoice::Auto,
            drive: DriveConfig::default(),
            // What the default study's 6-minute share affords on a 2-core CPU at fp32: AdaBN
            // for ResNet-18 (no training; a label-free adaptation against mirroring), about 4
            // minutes. The from-scratch baselines cost 1.7–1.8 source pretrainings each and
            // every budget run a fine-tuning, per seed (measured): `--suite full` runs them.
            adapt: AdaptConfig {
                resnet18: vec![Strategy::AdaBn],
                ..AdaptConfig::default()
            },
            budget: BudgetConfig::default(),
            ablation: AblationConfig::default(),
        }
    }
}

impl ExperimentConfig {
    /// `--quick`: the same path on tiny data, two seeds, one epoch per stage (a smoke test,
    /// and the one fixture of every test that compares runs).
    pub fn quick() -> Self {
        let d = Self::default();
        Self {
            seeds: vec![1, 2],
            source: DataConfig {
                frames: 160,
                block_s: 4.0,
                ..d.source.clone()
            },
            target: DataConfig {
                frames: 400,
                select: Some(100),
                block_s: 1.5,
                test_routes: Some(TestRoutes::consecutive(1001, 5, 4.0)),
                ..d.target.clone()
            },
            pretrain: d.pretrain.with_epochs(1, 1).with_batch(32, 16),
            finetune: d.finetune.with_epochs(1, 1).with_batch(32, 16),
            attention: AttentionConfig {
                samples: 6,
                resnet18_samples: 2,
                // A smoke test of the share comparisons on 2–6 images per model (the default
                // draws no finding from fewer than 30): its numbers are not findings.
                trust: TrustPolicy {
                    min_frames: 2,
                    ..TrustPolicy::default()
                },
                ..AttentionConfig::default()
            },
            drive: DriveConfig {
                routes: vec![1001, 1002],
                km_per_route: 0.05,
                ..DriveConfig::default()
            },
            adapt: AdaptConfig {
                pilotnet: vec![
                    Strategy::Joint,
                    Strategy::Coral,
                    Strategy::Dann,
                    Strategy::L2Sp,
                ],
                resnet18: vec![Strategy::AdaBn],
                ..d.adapt.clone()
            },
            budget: BudgetConfig {
                sizes: vec![BudgetSize::Frames(20), BudgetSize::Frames(60)],
                strategies: vec![Strategy::FinetunedFlipped],
                ..d.budget.clone()
            },
            ..d
        }
    }

    /// `--paper`: the paper's sizes (45,000 right-hand frames at 10 FPS; 5 h 05 min of
    /// left-hand driving at 26 FPS with 30,000 selected; 50 + 15 epochs, batch 128).
    pub fn paper() -> Self {
        let d = Self::default();
        Self {
            source: DataConfig {
                frames: 45_000,
                block_s: 30.0,
                ..d.source.clone()
            },
            target: DataConfig {
                frames: (5 * 3600 + 5 * 60) * 26,
                select: Some(30_000),
                block_s: 30.0,
                test_routes: Some(TestRoutes::consecutive(1001, 30, 60.0)),
                ..d.target.clone()
            },
            pretrain: PerArch {
                pilotnet: PRETRAIN,
                resnet18: PRETRAIN,
            },
            finetune: PerArch {
                pilotnet: FINETUNE,
                resnet18: FINETUNE,
            },
            ..d
        }
    }

    /// `--suite paper`: the paper's four strategies only (no baselines, no budget curve, no
    /// ablation).
    pub fn without_extras(&mut self) {
        self.adapt.pilotnet.clear();
        self.adapt.resnet18.clear();
        self.budget.sizes.clear();
        self.ablation.strategies.clear();
    }

    /// `--suite shift`: the side × look ablation of the plain, mirrored and mirrored
    /// fine-tuned models ([`AblationConfig::SHIFT`]), on top of the study as configured.
    pub fn with_shift(&mut self) {
        self.ablation.strategies = AblationConfig::SHIFT.to_vec();
    }

    /// `--suite full`: every domain-adaptation baseline for both architectures
    /// ([`AdaptConfig::full`]) and the budget curve of the four label-using strategies
    /// (fine-tuned, fine-tuned flipped, joint, L2-SP) for both architectures at 50, 150, 500
    /// and all frames, compared as fine-tuned flipped against CORAL; and the side × look
    /// ablation ([`ExperimentConfig::with_shift`]).
    pub fn with_every_extra(&mut self) {
        self.with_shift();
        let full = AdaptConfig::full();
        self.adapt.pilotnet = full.pilotnet;
        self.adapt.resnet18 = full.resnet18;
        self.budget.sizes = vec![
            BudgetSize::Frames(50),
            BudgetSize::Frames(150),
            BudgetSize::Frames(500),
            BudgetSize::ALL,
        ];
        self.budget.strategies = vec![
            Strategy::Finetuned,
            Strategy::FinetunedFlipped,
            Strategy::Joint,
            Strategy::L2Sp,
        ];
        self.budget.archs = Arch::ALL.to_vec();
        self.budget.compare = [Strategy::FinetunedFlipped, Strategy::Coral];
    }

    /// This configuration with the command line's overrides applied (precision, seeds, then
    /// the suite, then the budget sizes), validated: a bad combination (a suite's ablation on a
    /// user's `.steer`, a budget of the wrong size) names the key.
    pub fn with_overrides(mut self, o: &Overrides) -> std::result::Result<Self, ConfigError> {
        if let Some(p) = o.precision {
            self.precision = p;
        }
        if let Some(s) = &o.seeds {
            self.seeds = s.clone();
        }
        if let Some(suite) = o.suite {
            suite.apply(&mut self);
        }
        if let Some(b) = &o.budget {
            self.budget.sizes = b.clone();
        }
        self.validate()?;
        Ok(self)
    }

    /// Reads a TOML file over the defaults and validates it ([`ExperimentConfig::parse`]).
    pub fn read(path: &Path) -> Result<Self, StudyError> {
        let text = std::fs::read_to_string(path).map_err(|source| StudyError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses `text` (the content of `path`, named in errors) over the defaults and validates
    /// it: a TOML error names the line, column and key; a bad value names the key, the line
    /// where it is set (when the file sets it) and the value.
    pub fn parse(text: &str, path: &Path) -> Result<Self, StudyError> {
        let cfg: Self = toml::from_str(text).map_err(|e| StudyError::Toml {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        cfg.validate().map_err(|error| StudyError::Invalid {
            path: path.to_path_buf(),
            line: line_of_key(text, &error.key),
            error,
        })?;
        Ok(cfg)
    }

    /// This configuration with its machine-dependent choices made for this machine
    /// (`precision = "auto"` → `fp32` or `bf16-mixed`): what a study folder records in
    /// `jobs/config.toml` and `results.json`.
    pub fn resolved(&self) -> Self {
        Self {
            precision: self.precision.resolve().into(),
            ..self.clone()
        }
    }

    /// The hyper-parameters of `arch` in `stage`.
    pub fn hyper(&self, stage: Stage, arch: Arch) -> Hyper {
        match stage {
            Stage::Pretrain => self.pretrain.get(arch),
            Stage::Finetune => self.finetune.get(arch),
        }
    }

    /// Checks every size and hyper-parameter (the first bad one is returned).
    pub fn validate(&self) -> std::result::Result<(), ConfigError> {
        let bad = |key: String, value: String, reason: &str| {
            Err(ConfigError {
                key,
                value,
                reason: reason.into(),
            })
        };
        if let Err(reason) = check_seeds(&self.seeds) {
            return bad("seeds".into(), format!("{:?}", self.seeds), &reason);
        }
        if self.threads_per_job == 0 || self.threads_per_job > 1024 {
            return bad(
                "threads_per_job".into(),
                self.threads_per_job.to_string(),
                "must be between 1 and 1024",
            );
        }
        let dr = &self.drive;
        if !(dr.km_per_route.is_finite() && dr.km_per_route > 0.0 && dr.km_per_route <= 100.0) {
            return bad(
                "drive.km_per_route".into(),
                dr.km_per_route.to_string(),
                "must be in (0, 100] km",
            );
        }
        if !(dr.fps.is_finite() && dr.fps > 0.0 && dr.fps <= 100.0) {
            return bad(
                "drive.fps".into(),
                dr.fps.to_string(),
                "must be in (0, 100] Hz (at most one frame per physics step)",
            );
        }
        if !dr.routes.is_empty()
            && let Err(reason) = check_seeds(&dr.routes)
        {
            return bad("drive.routes".into(), format!("{:?}", dr.routes), &reason);
        }
        let b = &self.budget;
        if let Err(reason) = check_budget(&b.sizes) {
            return bad("budget.sizes".into(), format!("{:?}", b.sizes), &reason);
        }
        for s in &b.strategies {
            if !s.uses_target_labels() || !(s.finetunes() || *s == Strategy::Joint) {
                return bad(
                    "budget.strategies".into(),
                    s.to_string(),
                    "is not a label-using strategy: list finetuned, finetuned-flipped, l2-sp or joint",
                );
            }
        }
        if !b.sizes.is_empty() && !b.strategies.contains(&b.compare[0]) {
            return bad(
                "budget.compare".into(),
                b.compare[0].to_string(),
                "the first strategy of the comparison must be one of budget.strategies",
            );
        }
        let a = &self.adapt;
        for arch in Arch::ALL {
            let list = a.strategies(arch);
            let key = format!("adapt.{arch}");
            for (i, s) in list.iter().enumerate() {
                if s.is_papers() {
                    return bad(
                        key,
                        s.to_string(),
                        "is one of the paper's four strategies, which every study runs; list only joint, coral, dann, adabn, l2-sp",
                    );
                }
                if list[..i].contains(s) {
                    return bad(key, s.to_string(), "is listed twice");
                }
                if let Err(reason) = s.check_arch(arch) {
                    return bad(key, s.to_string(), &reason);
                }
            }
        }
        for (key, v) in [
            ("adapt.coral_lambda", a.coral_lambda),
            ("adapt.dann_lambda", a.dann_lambda),
            ("adapt.l2_sp_alpha", a.l2_sp_alpha.unwrap_or(0.0)),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(key.into(), v.to_string(), "must be a finite number ≥ 0");
            }
        }
        if !(1..=65_536).contains(&a.dann_hidden) {
            return bad(
                "adapt.dann_hidden".into(),
                a.dann_hidden.to_string(),
                "must be between 1 and 65536",
            );
        }
        if !(a.joint_target_share > 0.0 && a.joint_target_share < 1.0) {
            return bad(
                "adapt.joint_target_share".into(),
                a.joint_target_share.to_string(),
                "must lie strictly between 0 and 1",
            );
        }
        let ab = &self.ablation;
        for (i, s) in ab.strategies.iter().enumerate() {
            if ab.strategies[..i].contains(s) {
                return bad(
                    "ablation.strategies".into(),
                    s.to_string(),
                    "is listed twice",
                );
            }
            if !self
                .archs
                .iter()
                .any(|&arch| crate::plan::strategies(self, arch).contains(s))
            {
                return bad(
                    "ablation.strategies".into(),
                    s.to_string(),
                    "is not a strategy this study runs (the paper's four, or a baseline of [adapt])",
                );
            }
        }
        if !ab.is_off() {
            if let Some(side) = [("source", &self.source), ("target", &self.target)]
                .into_iter()
                .find_map(|(k, d)| d.steer.as_ref().map(|_| k))
            {
                return bad(
                    format!("{side}.steer"),
                    "(path)".into(),
                    "the side × look ablation simulates its worlds from the simulator settings of a simulated study; with a user's .steer file, remove [ablation] (or the suite shift)",
                );
            }
            if ab.routes.road_seeds.is_empty() {
                return bad(
                    "ablation.routes.road_seeds".into(),
                    "[]".into(),
                    "list at least one route seed",
                );
            }
            if let Err(reason) = check_seeds(&ab.routes.road_seeds) {
                return bad(
                    "ablation.routes.road_seeds".into(),
                    format!("{:?}", ab.routes.road_seeds),
                    &reason,
                );
            }
            let s = ab.routes.seconds;
            if !(s.is_finite() && s * self.target.fps >= 2.0 && s <= 36_000.0) {
                return bad(
                    "ablation.routes.seconds".into(),
                    s.to_string(),
                    "must give every route at least 2 frames at the target's fps (and at most 10 h)",
                );
            }
        }
        if self.archs.is_empty() {
            return bad(
                "archs".into(),
                "[]".into(),
                "name at least one architecture",
            );
        }
        for (side, d) in [("source", &self.source), ("target", &self.target)] {
            let key = |k: &str| format!("{side}.{k}");
            if d.steer.is_none() && d.frames < 2 {
                return bad(
                    key("frames"),
                    d.frames.to_string(),
                    "must be at least 2 frames",
                );
            }
            if !(d.fps.is_finite() && d.fps > 0.0 && d.fps <= 1000.0) {
                return bad(key("fps"), d.fps.to_string(), "must be in (0, 1000]");
            }
            if let Some(n) = d.select {
                if n == 0 {
                    return bad(key("select"), "0".into(), "must be at least 1 frame");
                }
                if d.steer.is_none() && n > d.frames {
                    return bad(
                        key("select"),
                        n.to_string(),
                        &format!("is more than the {} simulated frames", d.frames),
                    );
                }
            }
            if let Err(e) = d.conditions.validate() {
                return bad(
                    key(&format!("conditions.{}", e.key)),
                    e.value.to_string(),
                    e.reason,
                );
            }
            if let Err((field, value, reason)) = d.recovery.check() {
                return bad(key(field), value.to_string(), reason);
            }
            if !d.recovery.is_off() {
                if d.steer.is_some() {
                    return bad(
                        key("recovery.share"),
                        d.recovery.share.to_string(),
                        "recovery views are rendered by the simulator: a user's .steer has none to add; remove recovery or steer",
                    );
                }
                if let Some(n) = d.select {
                    return bad(
                        key("recovery.share"),
                        d.recovery.share.to_string(),
                        &format!(
                            "is not combinable with select = {n}: selection by steering variation would favour the recovery views; remove one"
                        ),
                    );
                }
            }
            if let Some(r) = &d.test_routes {
                if d.steer.is_some() {
                    return bad(
                        key("test_routes"),
                        "(table)".into(),
                        "a user's .steer keeps its own test split; remove test_routes",
                    );
                }
                if d.split[2] > 0.0 {
                    return bad(
                        key("split"),
                        format!("{:?}", d.split),
                        "with test_routes the drive is split train / val only: give a test share of 0, e.g. [0.85, 0.15, 0.0]",
                    );
                }
                if r.road_seeds.is_empty() {
                    return bad(
                        key("test_routes.road_seeds"),
                        "[]".into(),
                        "list at least one route seed",
                    );
                }
                if let Err(reason) = check_seeds(&r.road_seeds) {
                    return bad(
                        key("test_routes.road_seeds"),
                        format!("{:?}", r.road_seeds),
                        &reason,
                    );
                }
                if !(r.seconds.is_finite() && r.seconds * d.fps >= 2.0 && r.seconds <= 36_000.0) {
                    return bad(
                        key("test_routes.seconds"),
                        r.seconds.to_string(),
                        "must give every route at least 2 frames (and at most 10 h)",
                    );
                }
            }
            if !(d.min_gap_s.is_finite() && d.min_gap_s >= 0.0) {
                return bad(
                    key("min_gap_s"),
                    d.min_gap_s.to_string(),
                    "must be a non-negative number of seconds",
                );
            }
            let split = steerlab_data::SplitOptions {
                fractions: d.split,
                block_s: d.block_s,
            };
            if let Err(e) = split.validate() {
                let (k, v) = if d.block_s.is_finite() && d.block_s > 0.0 {
                    (key("split"), format!("{:?}", d.split))
                } else {
                    (key("block_s"), d.block_s.to_string())
                };
                return bad(k, v, &e.to_string());
            }
        }
        for (stage, per) in [("pretrain", &self.pretrain), ("finetune", &self.finetune)] {
            for arch in [Arch::PilotNet, Arch::ResNet18] {
                let h = per.get(arch);
                let key = |k: &str| format!("{stage}.{arch}.{k}");
                if !(h.lr.is_finite() && h.lr > 0.0) {
                    return bad(key("lr"), h.lr.to_string(), "must be a positive number");
                }
                if !(h.l2.is_finite() && h.l2 >= 0.0) {
                    return bad(key("l2"), h.l2.to_string(), "must be a non-negative number");
                }
                if h.batch == 0 {
                    return bad(key("batch"), "0".into(), "must be at least 1 frame");
                }
                if h.epochs == 0 {
                    return bad(key("epochs"), "0".into(), "must be at least 1");
                }
            }
        }
        if self.eval_batch == 0 {
            return bad("eval_batch".into(), "0".into(), "must be at least 1 frame");
        }
        if let Err(e) = self.attention.saliency.validate() {
            return bad(
                "attention.saliency".into(),
                "(table)".into(),
                &e.to_string(),
            );
        }
        if let Err(e) = self.attention.lanes.validate() {
            return bad("attention.lanes".into(), "(table)".into(), &e.to_string());
        }
        let t = &self.attention.trust;
        if !(0.0..=1.0).contains(&t.min_confidence) {
            return bad(
                "attention.trust.min_confidence".into(),
                t.min_confidence.to_string(),
                "must be a score from 0 to 1",
            );
        }
        if t.min_frames == 0 {
            return bad(
                "attention.trust.min_frames".into(),
                "0".into(),
                "must be at least 1 image",
            );
        }
        Ok(())
    }

    /// The full configuration as TOML (`--print-config`).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serialises")
    }
}

/// A configuration value out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{key}` = {value}: {reason}")]
pub struct ConfigError {
    /// The dotted key, e.g. `pretrain.pilotnet.lr`.
    pub key: String,
    /// The value, as written back.
    pub value: String,
    /// What is wrong with it.
    pub reason: String,
}

/// The 1-based line of `text` that sets the last component of the dotted `key` inside its
/// table (`[pretrain.pilotnet]` then `lr = …`, or a dotted `pretrain.pilotnet.lr = …`), if any.
fn line_of_key(text: &str, key: &str) -> Option<usize> {
    let (table, leaf) = match key.rsplit_once('.') {
        Some((t, l)) => (t, l),
        None => ("", key),
    };
    let mut current = String::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.split(']').next()) {
            current = name.trim().trim_matches('[').to_string();
            continue;
        }
        let Some((k, _)) = line.split_once('=') else {
            continue;
        };
        let k = k.trim();
        let full = if current.is_empty() {
            k.to_string()
        } else {
            format!("{current}.{k}")
        };
        if full == key || (current == table && k == leaf) {
            return Some(i + 1);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid() {
        for c in [
            ExperimentConfig::default(),
            ExperimentConfig::quick(),
            ExperimentConfig::paper(),
        ] {
            c.validate().unwrap();
            let back = ExperimentConfig::parse(&c.to_toml(), Path::new("x.toml")).unwrap();
            assert_eq!(back, c);
        }
    }

    #[test]
    fn suite_names_parse() {
        assert_eq!("paper".parse::<Suite>().unwrap(), Suite::Paper);
        assert_eq!("full".parse::<Suite>().unwrap(), Suite::Full);
        assert_eq!("shift".parse::<Suite>().unwrap(), Suite::Shift);
        let e = "all".parse::<Suite>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "`suite` = \"all\": expected paper, full or shift"
        );
    }

    #[test]
    fn suites_add_every_extra_or_none() {
        let mut full = ExperimentConfig::default();
        full.with_every_extra();
        full.validate().unwrap();
        let paper_runs = 2 * 4 * full.seeds.len();
        // Four baselines for PilotNet, five (AdaBN too) for ResNet-18.
        assert_eq!(
            crate::plan(&full).len(),
            paper_runs + (4 + 5) * full.seeds.len()
        );
        // 4 strategies × 2 architectures × 4 budgets, all of them trained.
        assert_eq!(
            crate::budget_plan(&full).len(),
            4 * 2 * 4 * full.seeds.len()
        );
        let mut paper = full.clone();
        paper.without_extras();
        paper.validate().unwrap();
        assert_eq!(crate::plan(&paper).len(), paper_runs);
        assert!(crate::budget_plan(&paper).is_empty());
        assert!(!full.ablation.is_off() && paper.ablation.is_off());
    }

    #[test]
    fn overrides_apply_in_order_and_are_validated() {
        let o = Overrides {
            precision: Some(PrecisionChoice::Fp32),
            seeds: Some(vec![4, 5]),
            suite: Some(Suite::Full),
            budget: Some(vec![BudgetSize::Frames(40)]),
        };
        let c = ExperimentConfig::default().with_overrides(&o).unwrap();
        assert_eq!(c.precision, PrecisionChoice::Fp32);
        assert_eq!(c.seeds, [4, 5]);
        // The suite's baselines and ablation, the explicit budget over the suite's sizes.
        assert!(!c.adapt.pilotnet.is_empty() && !c.ablation.is_off());
        assert_eq!(c.budget.sizes, [BudgetSize::Frames(40)]);
        let none = ExperimentConfig::default()
            .with_overrides(&Overrides::default())
            .unwrap();
        assert_eq!(none, ExperimentConfig::default());
        let e = ExperimentConfig::default()
            .with_overrides(&Overrides {
                seeds: Some(vec![]),
                ..Overrides::default()
            })
            .unwrap_err();
        assert_eq!(e.key, "seeds");
    }

    #[test]
    fn the_ablation_round_trips_and_bad_settings_name_the_key() {
        let mut c = ExperimentConfig::default();
        c.with_shift();
        let toml = c.to_toml();
        assert!(toml.contains("[ablation]"), "{toml}");
        assert_eq!(
            ExperimentConfig::parse(&toml, Path::new("a.toml")).unwrap(),
            c
        );
        // Off, it is not printed (and the default study's configuration reads as before).
        assert!(!ExperimentConfig::default().to_toml().contains("ablation"));
        let err = |extra: &str| {
            ExperimentConfig::parse(extra, Path::new("a.toml"))
                .unwrap_err()
                .to_string()
        };
        let e = err("archs = [\"pilotnet\"]\n[ablation]\nstrategies = [\"adabn\"]\n");
        assert!(
            e.contains("ablation.strategies") && e.contains("adabn"),
            "{e}"
        );
        let e = err("[ablation]\nstrategies = [\"source\", \"source\"]\n");
        assert!(e.contains("listed twice"), "{e}");
        let e = err(
            "[ablation]\nstrategies = [\"source\"]\n[ablation.routes]\nroad_seeds = []\nseconds = 20.0\n",
        );
        assert!(e.contains("ablation.routes.road_seeds"), "{e}");
        let e = err(
            "[ablation]\nstrategies = [\"source\"]\n[ablation.routes]\nroad_seeds = [1]\nseconds = 0.01\n",
        );
        assert!(
            e.contains("ablation.routes.seconds") && e.contains("0.01"),
            "{e}"
        );
        let e = err("[ablation]\nstrategies = [\"source\"]\n[source]\nsteer = \"us.steer\"\n");
        assert!(e.contains("source.steer") && e.contains("ablation"), "{e}");
        let e = err("[target]\nlook = \"uk\"\n");
        assert!(e.contains("uk"), "{e}");
    }

    #[test]
    fn a_sides_world_is_its_own_unless_side_or_look_is_set() {
        use steerlab_sim::{Domain, Look};
        let d = ExperimentConfig::default();
        let sim = d.target.sim_config(Domain::LeftHand).unwrap();
        assert_eq!((sim.domain, sim.look), (Domain::LeftHand, None));
        let c = ExperimentConfig::parse("[target]\nlook = \"us\"\n", Path::new("t.toml")).unwrap();
        let sim = c.target.sim_config(Domain::LeftHand).unwrap();
        assert_eq!((sim.domain, sim.look()), (Domain::LeftHand, Look::Us));
        assert_eq!(sim.world_label(), "left-hand, us look");
        // The look of a side's own is kept implicit: the same simulator settings as none.
        let c = ExperimentConfig::parse(
            "[target]\nside = \"left-hand\"\nlook = \"au\"\n",
            Path::new("t.toml"),
        )
        .unwrap();
        let plain = DataConfig {
            side: None,
            look: None,
            ..c.target.clone()
        };
        assert_eq!(
            c.target.sim_config(Domain::LeftHand),
            plain.sim_config(Domain::LeftHand)
        );
        let c = ExperimentConfig::parse("[source]\nside = \"left-hand\"\n", Path::new("t.toml"))
            .unwrap();
        let sim = c.source.sim_config(Domain::RightHand).unwrap();
        assert_eq!((sim.domain, sim.look()), (Domain::LeftHand, Look::Au));
    }

    #[test]
    fn bad_values_name_file_line_key_and_value() {
        let p = Path::new("exp.toml");
        let e = ExperimentConfig::parse("seed = 3\n[pretrain.pilotnet]\nlr = -1.0\nl2 = 0.0\nbatch = 4\nepochs = 1\n[pretrain.resnet18]\nlr = 1.0\nl2 = 0.0\nbatch = 4\nepochs = 1\n", p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("exp.toml:3") && e.contains("pretrain.pilotnet.lr") && e.contains("-1"),
            "{e}"
        );
        let e = ExperimentConfig::parse("target.block_s = 0.0\n", p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("exp.toml:1") && e.contains("target.block_s"),
            "{e}"
        );
        let e = ExperimentConfig::parse("[source]\nsplit = [0.5, 0.5, 0.5]\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains(":2") && e.contains("source.split"), "{e}");
        let e = ExperimentConfig::parse("eval_batch = 0", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains(":1") && e.contains("eval_batch"), "{e}");
        let e = ExperimentConfig::parse("archs = []", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("archs"), "{e}");
        let e = ExperimentConfig::parse("[source.conditions]\nwet = 1.5\n", p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("exp.toml:2") && e.contains("source.conditions.wet") && e.contains("1.5"),
            "{e}"
        );
        let ok = ExperimentConfig::parse("[target.conditions]\nshadows = 0.5\n", p).unwrap();
        assert_eq!(ok.target.conditions.shadows, 0.5);
        assert_eq!(
            ok.target
                .sim_config(steerlab_sim::Domain::LeftHand)
                .unwrap()
                .conditions
                .shadows,
            0.5
        );
        // Recovery views: on the source side (no selection) they reach the simulator; with
        // the target's selection, or out of range, they are refused naming the key.
        let ok = ExperimentConfig::parse("[source.recovery]\nshare = 0.3\n", p).unwrap();
        let sim = ok
            .source
            .sim_config(steerlab_sim::Domain::RightHand)
            .unwrap();
        assert_eq!(sim.recovery.share, 0.3);
        assert!(ok.to_toml().contains("[source.recovery]"));
        assert!(!ExperimentConfig::default().to_toml().contains(".recovery]"));
        let e = ExperimentConfig::parse(
            "[target]\nselect = 100\n[target.recovery]\nshare = 0.3\n",
            p,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("target.recovery.share") && e.contains("select = 100"),
            "{e}"
        );
        let e = ExperimentConfig::parse("[source.recovery]\nshare = 0.3\nmax_yaw_deg = 20.0\n", p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("source.recovery.max_yaw_deg") && e.contains("20"),
            "{e}"
        );
        let e = ExperimentConfig::parse("[target]\nfps = nan\n", p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(":2") && e.contains("target.fps") && e.contains("NaN"),
            "{e}"
        );
    }
}
