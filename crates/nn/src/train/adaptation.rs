//! The adaptation side of a run with a target dataset: the method and its settings
//! ([`AdaptMethod`], [`AdaptConfig`]), the target's splits, the target batches and the
//! alignment losses, and DANN's domain classifier (see the module docs of [`super`]).

use serde::{Deserialize, Serialize};
use steerlab_data::{Split, SteerDataset};
pub use steerlab_spec::adapt::AdaptMethod;
use steerlab_spec::adapt::{DEFAULT_LAMBDA, DEFAULT_TARGET_SHARE};
use tch::{Device, Tensor};

use super::TrainConfig;
use super::epoch::{BatchLoss, EpochPlan, Run};
use super::rng::{PURPOSE_CLASSIFIER, PURPOSE_TARGET_ORDER, derived_seed, stream_items};
use crate::adapt::{DomainClassifier, coral_loss, dann_lambda, domain_loss, grad_reverse};
use crate::checkpoint::TRAINING_ONLY_PREFIX;
use crate::data::{SteeringBatch, SteeringBatcher};
use crate::error::{NnError, Result};
use crate::model::SteeringModel;

/// Settings of [`TrainConfig::adapt`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptConfig {
    /// The method.
    pub method: AdaptMethod,
    /// CORAL's weight, or DANN's largest reversal coefficient; finite, ≥ 0 (joint: unused).
    pub lambda: f64,
    /// Hidden width of DANN's domain classifier (≥ 1).
    pub hidden: i64,
    /// Joint: the share of each batch drawn from the target train split, in (0, 1); the batch
    /// takes `round(batch_size · share)` target frames (at least 1, and at least 1 source).
    pub target_share: f64,
}

impl AdaptConfig {
    /// `method` with the references' defaults of [`steerlab_spec::adapt`]: λ = 1 (Deep
    /// CORAL's and TLlib's trade-off), a 256-wide classifier
    /// ([`crate::adapt::DomainClassifier::DEFAULT_HIDDEN`]), half of each joint batch from
    /// the target side.
    pub fn new(method: AdaptMethod) -> Self {
        Self {
            method,
            lambda: DEFAULT_LAMBDA,
            hidden: DomainClassifier::DEFAULT_HIDDEN,
            target_share: DEFAULT_TARGET_SHARE,
        }
    }

    /// Target frames in a batch of `batch_size`: the whole batch size for CORAL and DANN
    /// (equal batches per domain), `round(batch_size · target_share)` in `1..batch_size` for
    /// joint training.
    pub fn target_per_batch(&self, batch_size: usize) -> usize {
        match self.method {
            AdaptMethod::Joint => ((batch_size as f64 * self.target_share).round() as usize)
                .clamp(1, batch_size.saturating_sub(1).max(1)),
            AdaptMethod::Coral | AdaptMethod::Dann => batch_size,
        }
    }

    /// Source frames in a batch of `batch_size`.
    pub fn source_per_batch(&self, batch_size: usize) -> usize {
        match self.method {
            AdaptMethod::Joint => batch_size - self.target_per_batch(batch_size),
            AdaptMethod::Coral | AdaptMethod::Dann => batch_size,
        }
    }
}

/// The target dataset of an adapted run and its train (and, for joint training, val) indices.
pub(super) struct TargetSide<'a> {
    pub(super) data: &'a SteerDataset,
    pub(super) adapt: AdaptConfig,
    train: Vec<usize>,
    pub(super) val: Vec<usize>,
    /// Whether its val frames count in the validation MSE (joint training only: the
    /// unsupervised methods select on the source's).
    pub(super) validates: bool,
}

impl<'a> TargetSide<'a> {
    /// The target side of `cfg.adapt` with `target`; `None` for a run with one dataset.
    pub(super) fn of(cfg: &TrainConfig, target: Option<&'a SteerDataset>) -> Result<Option<Self>> {
        let bad = |value: &str, reason: &str| NnError::InvalidConfig {
            key: "adapt".into(),
            value: value.into(),
            reason: reason.into(),
        };
        match (cfg.adapt, target) {
            (None, None) => Ok(None),
            (None, Some(t)) => Err(bad(
                "none",
                &format!(
                    "a target dataset ({}) was given but the run has no adaptation method",
                    t.path().display()
                ),
            )),
            (Some(a), None) => Err(bad(
                a.method.as_str(),
                "this method trains with a target dataset, and none was given",
            )),
            (Some(adapt), Some(data)) => {
                SteeringBatcher::check_dataset(data)?;
                let train = data.indices(Split::Train);
                if train.len() < 2 {
                    return Err(NnError::EmptySplit {
                        path: data.path().into(),
                        split: Split::Train.name().into(),
                        frames: data.len(),
                    });
                }
                let validates = adapt.method.uses_target_labels();
                Ok(Some(Self {
                    data,
                    adapt,
                    train,
                    val: if validates {
                        data.indices(Split::Val)
                    } else {
                        Vec::new()
                    },
                    validates,
                }))
            }
        }
    }
}

/// DANN's domain classifier, in its own variable store (names `domain.*`), trained by the
/// run's Adam.
pub(super) struct Classifier {
    pub(super) vs: tch::nn::VarStore,
    net: DomainClassifier,
}

impl Classifier {
    /// The classifier of a DANN run (`None` otherwise), initialised from the seed.
    pub(super) fn new(
        cfg: &TrainConfig,
        model: &SteeringModel,
        device: Device,
    ) -> Result<Option<Self>> {
        let Some(a) = cfg.adapt.filter(|a| a.method == AdaptMethod::Dann) else {
            return Ok(None);
        };
        tch::manual_seed(derived_seed(cfg.seed, 0, PURPOSE_CLASSIFIER, 0));
        let vs = tch::nn::VarStore::new(device);
        let net = DomainClassifier::new(
            &(vs.root() / TRAINING_ONLY_PREFIX.trim_end_matches('.')),
            model.feature_dim(),
            a.hidden,
        )?;
        Ok(Some(Self { vs, net }))
    }

    /// Its variables by name, sorted.
    pub(super) fn variables(&self) -> Vec<(String, tch::Tensor)> {
        let mut v: Vec<(String, tch::Tensor)> = self.vs.variables().into_iter().collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }
}

impl Run<'_> {
    /// DANN's gradient-reversal coefficient at the run's current step: λ times the schedule
    /// 2/(1 + e^(−10p)) − 1 of the training progress p.
    pub(super) fn reversal_coefficient(&self, t: &TargetSide<'_>, plan: &EpochPlan) -> f64 {
        let total_steps = (self.cfg.epochs * plan.batches) as f64;
        t.adapt.lambda * dann_lambda(self.state.step as f64 / total_steps)
    }

    /// The loss of a training step of an adapted run on the source `batch` (steering targets
    /// `target`) and the target side's batch at position `stream_batch` of its stream (epoch ·
    /// batches + batch); returns what `Run::batch_loss` does.
    pub(super) fn adapted_loss(
        &self,
        t: &TargetSide<'_>,
        plan: &EpochPlan,
        batch: &SteeringBatch,
        target: &Tensor,
        stream_batch: u64,
    ) -> Result<BatchLoss> {
        let mean = tch::Reduction::Mean;
        let n_source = batch.len();
        let k = t.adapt.target_per_batch(self.cfg.batch_size);
        let start = stream_batch * k as u64;
        let t_idx = stream_items(&t.train, self.cfg.seed, PURPOSE_TARGET_ORDER, start, k);
        let t_batch = plan.batcher.batch_indices(t.data, &t_idx, false)?;
        let xs = Tensor::cat(&[&batch.images, &t_batch.images], 0);
        let (features, out) = self
            .model
            .forward_features_in(&xs, true, self.cfg.precision);
        let (ns, nt) = (n_source as i64, k as i64);
        if t.adapt.method == AdaptMethod::Joint {
            let t_target = self.model.target_from_deg(&t_batch.steering_deg);
            let loss = out.mse_loss(&Tensor::cat(&[target, &t_target], 0), mean);
            let value = loss.double_value(&[]);
            return Ok(BatchLoss {
                loss,
                value,
                frames: n_source + k,
                align: None,
            });
        }
        // CORAL and DANN: the target batch's labels are never read.
        let task = out.narrow(0, 0, ns).mse_loss(target, mean);
        let value = task.double_value(&[]);
        let (f_s, f_t) = (features.narrow(0, 0, ns), features.narrow(0, ns, nt));
        let (align, weight) = match t.adapt.method {
            AdaptMethod::Coral => (coral_loss(&f_s, &f_t)?, t.adapt.lambda),
            AdaptMethod::Dann | AdaptMethod::Joint => {
                let coeff = self.reversal_coefficient(t, plan);
                let c = self
                    .classifier
                    .as_ref()
                    .expect("a DANN run builds its classifier");
                let logits = c.net.logits(&grad_reverse(&features, coeff)?)?;
                let domain = domain_loss(&logits.narrow(0, 0, ns), &logits.narrow(0, ns, nt))?;
                // The reversal layer weights the gradient, not the loss.
                (domain, 1.0)
            }
        };
        let align_value = align.double_value(&[]);
        Ok(BatchLoss {
            loss: task + align * weight,
            value,
            frames: n_source,
            align: Some(align_value),
        })
    }
}
