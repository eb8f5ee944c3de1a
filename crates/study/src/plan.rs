//! The plan of an experiment: every training run it needs, in an order where each run comes
//! after the run it starts from.

use steerlab_spec::Arch;

use crate::config::{ExperimentConfig, Hyper};
use crate::layout;
use crate::strategy::{Side, Stage, Strategy};

/// One training run of the plan.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedRun {
    /// The architecture.
    pub arch: Arch,
    /// The strategy.
    pub strategy: Strategy,
    /// Pretraining or fine-tuning.
    pub stage: Stage,
    /// The data it trains on.
    pub data: Side,
    /// Whether its training frames are mirrored.
    pub flip: bool,
    /// Its hyper-parameters (the config's `pretrain` or `finetune` table for `arch`).
    pub hyper: Hyper,
    /// The run folder it starts from, relative to the experiment folder.
    pub init: Option<String>,
    /// The training seed.
    pub seed: u64,
}

impl PlannedRun {
    /// `<arch>-<strategy>`, the run's name in logs and figures.
    pub fn name(&self) -> String {
        layout::run_name(self.arch, self.strategy)
    }

    /// The run folder relative to the experiment folder ([`layout::run_dir`]).
    pub fn dir(&self) -> String {
        layout::run_dir(self.arch, self.strategy)
    }
}

/// Every run of `cfg`: per architecture (in the config's order), the strategies in
/// [`Strategy::ALL`]'s order.
pub fn plan(cfg: &ExperimentConfig) -> Vec<PlannedRun> {
    let mut runs = Vec::new();
    for &arch in &cfg.archs {
        for strategy in Strategy::ALL {
            let r = strategy.recipe();
            runs.push(PlannedRun {
                arch,
                strategy,
                stage: r.stage,
                data: r.data,
                flip: r.mirror,
                hyper: cfg.hyper(r.stage, arch),
                init: r.init.map(|from| layout::run_dir(arch, from)),
                seed: cfg.seed,
            });
        }
    }
    runs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_plan_is_four_strategies_per_architecture_in_order() {
        let cfg = ExperimentConfig::default();
        let p = plan(&cfg);
        let names: Vec<String> = p.iter().map(PlannedRun::name).collect();
        assert_eq!(
            names,
            [
                "pilotnet-source",
                "pilotnet-source-flipped",
                "pilotnet-finetuned",
                "pilotnet-finetuned-flipped",
                "resnet18-source",
                "resnet18-source-flipped",
                "resnet18-finetuned",
                "resnet18-finetuned-flipped",
            ]
        );
        let ff = &p[3];
        assert_eq!(ff.init.as_deref(), Some("runs/pilotnet-source-flipped"));
        assert_eq!(ff.hyper, cfg.finetune.pilotnet);
        assert!(p[1].flip && !ff.flip && ff.data == Side::Target);
    }
}
