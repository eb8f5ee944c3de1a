//! The experiment definition (a TOML file, `steerlab experiment CONFIG.toml`): data sizes, architectures and the
//! hyper-parameters of pretraining and fine-tuning. Every field has a default; an unknown key
//! is an error naming the key, file and line.
//!
//! Each section is its own type in its own file and checks its own values (`validate`) with
//! one range check (`check.rs`); [`ExperimentConfig::validate`] checks the study's own keys,
//! calls the sections in a fixed order (the first bad value is reported) and keeps the rules
//! that tie sections together. The presets and suites are in `presets.rs`; the budget's types
//! in [`crate::budget`].

use std::path::Path;

use serde::{Deserialize, Serialize};
use steerlab_spec::{Arch, PrecisionChoice};

use crate::error::StudyError;
use crate::shift::AblationConfig;
use crate::strategy::Stage;

mod adapt;
mod attention;
pub(crate) mod check;
mod data;
mod drive;
mod findings;
mod hyper;
mod presets;
mod replicates;
mod seeds;

pub use crate::budget::{AllFrames, BudgetConfig, BudgetSize, parse_budget};
pub use adapt::AdaptConfig;
pub use attention::AttentionConfig;
pub use check::ConfigError;
pub use data::{DataConfig, TestRoutes};
pub use drive::{DriveConfig, PrimaryDrive};
pub use findings::{FindingsConfig, Metric as FindingMetric, PrimaryQuestion};
pub use hyper::{Hyper, PerArch};
pub use replicates::{
    MAX_REPLICATES, ReplicateCounts, ReplicateWorld, Replicates, Vary, WORLD_STRIDE,
    parse_replicates,
};
pub use seeds::{SeedList, parse_seeds};

use check::{ensure, in_range, line_of_key};
use seeds::validate_seeds;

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
    /// The names of `--suite`, each with its help.
    pub const CHOICES: &'static [(&'static str, &'static str)] = &[
        ("paper", "The paper's four strategies only"),
        (
            "full",
            "Every baseline for both architectures, the whole budget curve and the ablation",
        ),
        (
            "shift",
            "The study as configured, plus the side × look ablation",
        ),
    ];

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
            _ => Err(ConfigError::new(
                "suite",
                format!("{s:?}"),
                "expected paper, full or shift",
            )),
        }
    }
}

/// What the command line overrides in an experiment's configuration (each `None`: the
/// configuration's own).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    /// `--precision`: the training arithmetic.
    pub precision: Option<PrecisionChoice>,
    /// `--seeds`: the training seeds (replacing `replicates`: every seed trains on the same
    /// data).
    pub seeds: Option<Vec<u64>>,
    /// `--replicates`: replicates per architecture (replacing `seeds`).
    pub replicates: Option<Replicates>,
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
    /// sets model initialisation and batch order; the data stay the same, `vary = "init"`).
    /// Used when `replicates` is not set; a file that lists `seeds` and not `replicates`
    /// keeps this meaning. The old key `seed = N` reads as `seeds = [N]`.
    #[serde(alias = "seed", deserialize_with = "seeds::one_or_many")]
    pub seeds: Vec<u64>,
    /// Replicates per architecture: `N`, or `{ pilotnet = N, resnet18 = M }`; replicate `r`
    /// is trained with seed `r` (and, with `vary = "world"`, on its own simulated world).
    /// Replaces `seeds`; omitted from the printed configuration when unset. A file (or an
    /// old study's record) without the key has none: its `seeds` keep their meaning.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replicates: Option<Replicates>,
    /// What a replicate varies: `auto` (a new world per replicate on the simulator, the
    /// initialisation only for a user's `.steer` or a `seeds` list), `world` or `init`.
    pub vary: Vary,
    /// libtorch threads of every job (training, evaluation, saliency). Results depend on it
    /// (float sums are split per thread), never on how many jobs run at once.
    pub threads_per_job: usize,
    /// Architectures to run (the four strategies each).
    pub archs: Vec<Arch>,
    /// Right-hand (source) data.
    pub source: DataConfig,
    /// Left-hand (target) data.
    pub target: DataConfig,
    /// Pretraining hyper-parameters per architecture (strategies `source`, `source-flipped`);
    /// a key left out of `[pretrain.<arch>]` keeps the default study's value.
    #[serde(deserialize_with = "hyper::partial_pretrain")]
    pub pretrain: PerArch,
    /// Fine-tuning hyper-parameters per architecture (`finetuned`, `finetuned-flipped`); a key
    /// left out of `[finetune.<arch>]` keeps the default study's value.
    #[serde(deserialize_with = "hyper::partial_finetune")]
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
    /// The findings' pre-registered primary questions (`[findings]`); omitted from the printed
    /// configuration when it is the default (the paper's question for every architecture).
    #[serde(skip_serializing_if = "FindingsConfig::is_default")]
    pub findings: FindingsConfig,
}

impl ExperimentConfig {
    /// This configuration with the command line's overrides applied (precision, seeds, then
    /// the suite, then the budget sizes), validated: a bad combination (a suite's ablation on a
    /// user's `.steer`, a budget of the wrong size) names the key.
    pub fn with_overrides(mut self, o: &Overrides) -> std::result::Result<Self, ConfigError> {
        if let Some(p) = o.precision {
            self.precision = p;
        }
        if let Some(s) = &o.seeds {
            self.seeds = s.clone();
            self.replicates = None;
        }
        if let Some(r) = o.replicates {
            self.replicates = Some(r);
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

    /// Reads a TOML file over the defaults and validates it ([`ExperimentConfig::parse`]). A
    /// relative `steer` path is taken relative to the file's folder (and made absolute, so
    /// every job finds it from the experiment folder).
    pub fn read(path: &Path) -> Result<Self, StudyError> {
        let text = std::fs::read_to_string(path).map_err(|source| StudyError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut cfg = Self::parse(&text, path)?;
        let folder = path.parent().unwrap_or(Path::new(""));
        let folder = std::path::absolute(folder).unwrap_or_else(|_| folder.to_path_buf());
        for side in [&mut cfg.source, &mut cfg.target] {
            if let Some(p) = side.steer.as_mut().filter(|p| p.is_relative()) {
                *p = folder.join(&*p);
            }
        }
        Ok(cfg)
    }

    /// Parses `text` (the content of `path`, named in errors) over the defaults and validates
    /// it: a TOML error names the line, column and key; a bad value names the key, the line
    /// where it is set (when the file sets it) and the value.
    ///
    /// A study whose target is the user's `.steer` file (`target.steer`) finds lanes in the
    /// adaptive mode unless the file sets `attention.lanes.mode`: it is not simulator data,
    /// for which the paper's fixed Canny is made.
    pub fn parse(text: &str, path: &Path) -> Result<Self, StudyError> {
        let toml_error = |e: toml::de::Error| StudyError::Toml {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let mut cfg: Self = toml::from_str(text).map_err(toml_error)?;
        let table: toml::Table = text.parse().map_err(toml_error)?;
        let lists_seeds = table.contains_key("seeds") || table.contains_key("seed");
        if lists_seeds && table.contains_key("replicates") {
            return Err(StudyError::Invalid {
                path: path.to_path_buf(),
                line: line_of_key(text, "replicates"),
                error: ConfigError::new(
                    "replicates",
                    "(with seeds)",
                    "give seeds (the same data for every seed) or replicates, not both",
                ),
            });
        }
        let sets_mode = table
            .get("attention")
            .and_then(|a| a.get("lanes"))
            .is_some_and(|l| l.get("mode").is_some());
        if cfg.target.steer.is_some() && !sets_mode {
            cfg.attention.lanes.mode = steerlab_lanes::DetectionMode::Adaptive;
        }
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
            vary: self.vary_resolved(),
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

    /// Checks every size and hyper-parameter (the first bad one is returned): the study's own
    /// keys, each section by its own rules, and the rules that tie sections together (the
    /// ablation against the study's strategies and data), in a fixed order.
    pub fn validate(&self) -> std::result::Result<(), ConfigError> {
        validate_seeds("seeds", &self.seeds)?;
        self.validate_replicates()?;
        let threads = "must be between 1 and 1024";
        in_range("threads_per_job", self.threads_per_job, 1..=1024, threads)?;
        self.drive.validate()?;
        self.budget.validate()?;
        self.adapt.validate()?;
        self.validate_ablation()?;
        findings::validate(self)?;
        let arch = "name at least one architecture";
        ensure(!self.archs.is_empty(), "archs", "[]", arch)?;
        self.source.validate("source")?;
        self.target.validate("target")?;
        self.pretrain.validate("pretrain")?;
        self.finetune.validate("finetune")?;
        in_range(
            "eval_batch",
            self.eval_batch,
            1..,
            "must be at least 1 frame",
        )?;
        self.attention.validate()
    }

    /// The ablation against the study: its strategies listed once and run by the study (the
    /// paper's four or a baseline of `[adapt]`), and, when it is on, both sides simulated and
    /// routes of at least 2 frames at the target's frame rate.
    fn validate_ablation(&self) -> std::result::Result<(), ConfigError> {
        let ab = &self.ablation;
        let key = "ablation.strategies";
        for (i, s) in ab.strategies.iter().enumerate() {
            ensure(!ab.strategies[..i].contains(s), key, s, "is listed twice")?;
            let runs = self
                .archs
                .iter()
                .any(|&arch| crate::plan::strategies(self, arch).contains(s));
            ensure(
                runs,
                key,
                s,
                "is not a strategy this study runs (the paper's four, or a baseline of [adapt])",
            )?;
        }
        if ab.is_off() {
            return Ok(());
        }
        if let Some(side) = [("source", &self.source), ("target", &self.target)]
            .into_iter()
            .find_map(|(k, d)| d.steer.as_ref().map(|_| k))
        {
            return Err(ConfigError::new(
                format!("{side}.steer"),
                "(path)",
                "the side × look ablation simulates its worlds from the simulator settings of a simulated study; with a user's .steer file, remove [ablation] (or the suite shift)",
            ));
        }
        ab.routes.validate(
            "ablation.routes",
            self.target.fps,
            "must give every route at least 2 frames at the target's fps (and at most 10 h)",
        )
    }

    /// The full configuration as TOML (`--print-config`).
    /// With `replicates` set, `seeds` (then unused) is left out.
    pub fn to_toml(&self) -> String {
        let text = toml::to_string(self).expect("config serialises");
        if self.replicates.is_none() {
            return text;
        }
        // The top-level `seeds = [...]` line (top-level keys come before every table).
        text.lines()
            .filter(|l| !l.starts_with("seeds = "))
            .map(|l| format!("{l}\n"))
            .collect()
    }
}

#[cfg(test)]
mod golden;

#[cfg(test)]
mod tests {
    #[test]
    fn a_relative_steer_path_is_the_config_files_neighbour() {
        let dir = tempfile::tempdir().unwrap();
        let toml = dir.path().join("study.toml");
        std::fs::write(&toml, "[source]\nsteer = \"us.steer\"\n").unwrap();
        let cfg = ExperimentConfig::read(&toml).unwrap();
        let p = cfg.source.steer.unwrap();
        assert!(p.is_absolute(), "{}", p.display());
        assert_eq!(p, std::path::absolute(dir.path()).unwrap().join("us.steer"));
    }

    #[test]
    fn a_study_on_user_data_finds_lanes_adaptively_unless_told() {
        let p = Path::new("u.toml");
        let user = ExperimentConfig::parse("[target]\nsteer = \"au.steer\"\n", p).unwrap();
        assert_eq!(
            user.attention.lanes.mode,
            steerlab_lanes::DetectionMode::Adaptive
        );
        let fixed = "[target]\nsteer = \"au.steer\"\n[attention.lanes]\nmode = \"fixed\"\n";
        let told = ExperimentConfig::parse(fixed, p).unwrap();
        assert_eq!(
            told.attention.lanes.mode,
            steerlab_lanes::DetectionMode::Fixed
        );
        let sim = ExperimentConfig::parse("seeds = [1]\n", p).unwrap();
        assert_eq!(
            sim.attention.lanes.mode,
            steerlab_lanes::DetectionMode::Fixed
        );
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
            replicates: None,
        };
        let c = ExperimentConfig::default().with_overrides(&o).unwrap();
        assert_eq!(c.precision, PrecisionChoice::Fp32);
        // `--seeds` keeps its meaning: those seeds, on the same world.
        assert_eq!(c.seeds, [4, 5]);
        assert_eq!((c.replicates, c.varies_world()), (None, false));
        let r = ExperimentConfig::default()
            .with_overrides(&Overrides {
                replicates: Some(Replicates::All(5)),
                ..Overrides::default()
            })
            .unwrap();
        assert_eq!(r.all_seeds(), [1, 2, 3, 4, 5]);
        assert!(r.varies_world());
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
