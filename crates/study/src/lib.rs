//! The steerlab study, without libtorch: what an experiment is and what it writes.
//!
//! - [`config`]: the experiment definition (TOML): data of both sides, architectures,
//!   hyper-parameters of pretraining and fine-tuning, the attention stage; defaults
//!   (`default`, `--quick`, `--paper`) and validation that names the file, line, key and value.
//! - [`budget`]: the label budget's sizes, its `[budget]` table and its subsets of the
//!   target train split.
//! - [`strategy`]: the training strategies as one type, each with its recipe.
//! - [`plan`](mod@plan): the runs an experiment trains, in order.
//! - [`layout`]: the experiment folder's schema (`results.json`, Table I rows, file names).
//! - [`attention`]: the schema of a model's `saliency.json`.
//! - [`shift`]: the side × look ablation's worlds and settings.
//!
//! The crate that runs a study is `steerlab-experiment` (it links libtorch); the report
//! (`steerlab-report`) reads what it wrote through this crate's types.
//!
//! The study follows "Saliency-Guided Domain Adaptation for Left-Hand Driving in Autonomous
//! Steering" (arXiv:2511.01223): models trained on right-hand (U.S.) driving, plain or
//! mirrored, then fine-tuned on left-hand (Australian) driving.
#![deny(missing_docs)]

pub mod attention;
pub mod budget;
pub mod config;
pub mod error;
pub mod jobs;
pub mod layout;
pub mod markers;
pub mod plan;
pub mod shift;
pub mod strategy;
#[cfg(test)]
mod testdata;

pub use budget::{BudgetConfig, BudgetList, BudgetSize, parse_budget};
pub use config::{
    AdaptConfig, AttentionConfig, DataConfig, DriveConfig, ExperimentConfig, FindingMetric,
    FindingsConfig, Hyper, Overrides, PerArch, PrimaryDrive, PrimaryQuestion, ReplicateCounts,
    ReplicateWorld, Replicates, SeedList, Suite, TestRoutes, Vary, parse_replicates, parse_seeds,
};
pub use error::StudyError;
pub use layout::{
    BudgetRow, DataInfo, Results, RouteDrive, Row, SeedRow, ShiftData, ShiftRow, Summary, WorldInfo,
};
pub use plan::{PlannedRun, budget_plan, plan};
pub use shift::{AblationConfig, World};
pub use strategy::{Method, Side, Stage, Strategy};
