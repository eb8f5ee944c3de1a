//! The epoch loop: a run's state, and per epoch the training batches, the validation pass and
//! the end of the epoch (checkpoints and CSV rows), in the order the module docs of [`super`]
//! give.

use std::path::Path;
use std::sync::atomic::Ordering;
use std::time::Instant;

use serde::{Deserialize, Serialize};
use steerlab_data::SteerDataset;
use tch::Kind;

use super::adaptation::{AdaptMethod, Classifier, TargetSide};
use super::rng::{
    PURPOSE_ORDER, PURPOSE_TORCH, RNG_SCHEME, batch_items, derived_seed, epoch_order, stream_items,
};
use super::run_files::{EpochRows, write_rows};
use super::start::{RunInputs, Splits};
use super::{
    ALIGN_HEADER, EpochMetrics, METRICS_HEADER, TIMINGS_HEADER, TrainConfig, TrainEvent,
    TrainOptions, TrainSummary, files,
};
use crate::checkpoint::{TrainState, save_checkpoint, save_checkpoint_with};
use crate::data::{BatchItem, SteeringBatcher};
use crate::error::{NnError, Result};
use crate::memory::guard;
use crate::model::SteeringModel;
use crate::optim::Adam;

/// What the checkpoint's `rng_state` holds besides the scheme: the running sums of the epoch in
/// progress and the best epoch so far (f64 as IEEE bits, so they round-trip exactly).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Progress {
    scheme: String,
    epoch_loss_sum_bits: u64,
    epoch_frames: u64,
    best_val_mse_bits: Option<u64>,
    /// The epoch with the lowest validation MSE so far, from 1.
    pub(super) best_epoch: Option<u64>,
    /// A CORAL or DANN run stopped inside an epoch: the running sum of the alignment term
    /// (weighted by source frames, like the loss). Absent at an epoch's end, so the
    /// checkpoints of every run keep their bytes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    epoch_align_sum_bits: Option<u64>,
}

impl Progress {
    fn new() -> Self {
        Self {
            scheme: RNG_SCHEME.into(),
            epoch_loss_sum_bits: 0f64.to_bits(),
            epoch_frames: 0,
            best_val_mse_bits: None,
            best_epoch: None,
            epoch_align_sum_bits: None,
        }
    }

    /// The lowest validation MSE so far, degrees².
    pub(super) fn best_val(&self) -> Option<f64> {
        self.best_val_mse_bits.map(f64::from_bits)
    }
}

/// A run being trained: what it trains on, the model and optimiser, and where it stands.
pub(super) struct Run<'a> {
    pub(super) cfg: TrainConfig,
    data: &'a SteerDataset,
    splits: Splits,
    target: Option<TargetSide<'a>>,
    pub(super) classifier: Option<Classifier>,
    run_dir: &'a Path,
    pub(super) model: SteeringModel,
    adam: Adam,
    /// `epoch`: the epoch in progress (from 0); `position`: its batches trained.
    pub(super) state: TrainState,
    progress: Progress,
    metrics_rows: Vec<String>,
    timings_rows: Vec<String>,
    /// `align.csv`'s rows (CORAL and DANN runs).
    align_rows: Vec<String>,
}

/// The batch layout of a session, the same for every epoch.
pub(super) struct EpochPlan {
    pub(super) batcher: SteeringBatcher,
    /// Frames per batch.
    bs: usize,
    /// Source frames per batch (less than `bs` for joint training).
    src_bs: usize,
    /// Batches per epoch.
    pub(super) batches: u64,
    /// Whether the batches come from the stream (adapted and fixed-step runs, module docs).
    stream: bool,
    n_train: usize,
    /// Validation frames (source and, for joint training, target); 0: no validation.
    val_frames: usize,
    /// Degrees² per unit² of network output.
    scale2: f64,
}

/// One training batch's loss.
pub(super) struct BatchLoss {
    /// The tensor to differentiate.
    pub(super) loss: tch::Tensor,
    /// The value reported as the training loss: the steering MSE (of both domains for joint
    /// training, of the source for CORAL and DANN), in the network's units.
    pub(super) value: f64,
    /// The frames `value` averages over.
    pub(super) frames: usize,
    /// CORAL's and DANN's alignment term, unweighted (`align.csv`'s `align_loss`).
    pub(super) align: Option<f64>,
}

/// The running sums of the epoch in progress.
struct EpochTotals {
    loss_sum: f64,
    frames: u64,
    /// The alignment term's sum over the epoch's batches, each weighted by its source frames
    /// (CORAL and DANN runs; 0 otherwise).
    align_sum: f64,
    /// Frames trained in this session.
    images: usize,
}

impl<'a> Run<'a> {
    /// A fresh run of `inputs` at epoch 0.
    pub(super) fn new(
        inputs: RunInputs<'a>,
        model: SteeringModel,
        adam: Adam,
        classifier: Option<Classifier>,
    ) -> Self {
        let RunInputs {
            cfg,
            data,
            splits,
            target,
            run_dir,
        } = inputs;
        let state = TrainState {
            seed: cfg.seed,
            rng_state: serde_json::to_value(Progress::new()).expect("plain struct"),
            ..TrainState::default()
        };
        Self {
            cfg,
            data,
            splits,
            target,
            classifier,
            run_dir,
            model,
            adam,
            state,
            progress: Progress::new(),
            metrics_rows: Vec::new(),
            timings_rows: Vec::new(),
            align_rows: Vec::new(),
        }
    }

    /// This run at `state` with the checkpoint's `progress`, and the rows of `metrics.csv`,
    /// `timings.csv` and `align.csv` of the epochs it completed.
    pub(super) fn at(mut self, state: TrainState, progress: Progress, rows: EpochRows) -> Self {
        self.state = state;
        self.progress = progress;
        self.metrics_rows = rows.metrics;
        self.timings_rows = rows.timings;
        self.align_rows = rows.align;
        self
    }
}

impl Run<'_> {
    fn save_last(&mut self) -> Result<()> {
        self.state.rng_state = serde_json::to_value(&self.progress).expect("plain struct");
        let extra = self
            .classifier
            .as_ref()
            .map(Classifier::variables)
            .unwrap_or_default();
        save_checkpoint_with(
            self.run_dir.join(files::LAST),
            &self.model,
            Some(&self.adam),
            &extra,
            &self.state,
        )
    }

    fn summary(&self, stopped: bool, epochs: Vec<EpochMetrics>) -> TrainSummary {
        TrainSummary {
            run_dir: self.run_dir.into(),
            stopped,
            epochs_completed: self.state.epoch,
            steps: self.state.step,
            best_epoch: self.progress.best_epoch,
            best_val_mse_deg2: self.progress.best_val(),
            epochs,
        }
    }

    /// The batch layout of this run.
    fn plan(&self) -> EpochPlan {
        let bs = self.cfg.batch_size;
        let n_train = self.splits.train.len();
        let src_bs = self
            .target
            .as_ref()
            .map_or(bs, |t| t.adapt.source_per_batch(bs));
        let val_frames = self.splits.val.len()
            + self
                .target
                .as_ref()
                .filter(|t| t.validates)
                .map_or(0, |t| t.val.len());
        EpochPlan {
            batcher: SteeringBatcher::new(self.model.device()),
            bs,
            src_bs,
            batches: self
                .cfg
                .batches_per_epoch
                .unwrap_or(n_train.div_ceil(src_bs) as u64),
            stream: self.target.is_some() || self.cfg.batches_per_epoch.is_some(),
            n_train,
            val_frames,
            scale2: self.model.target_scale_deg().powi(2),
        }
    }

    /// Trains from the state's epoch and position to the run's last epoch, or until a stop
    /// request.
    pub(super) fn train_epochs(
        &mut self,
        opts: &TrainOptions<'_>,
        progress: &mut dyn FnMut(TrainEvent),
    ) -> Result<TrainSummary> {
        let plan = self.plan();
        let mut done = Vec::new();
        if self.state.epoch >= self.cfg.epochs {
            return Ok(self.summary(false, done));
        }
        if plan.val_frames == 0 {
            tracing::warn!(
                data = %self.data.path().display(),
                "the data has no validation frames: training without validation; `best` is \
                 the latest epoch's weights (best = last)"
            );
        }
        progress(TrainEvent::Started {
            epoch: self.state.epoch + 1,
            batch: self.state.position,
            epochs: self.cfg.epochs,
            batches_per_epoch: plan.batches,
            train_frames: plan.n_train,
            val_frames: plan.val_frames,
        });
        while self.state.epoch < self.cfg.epochs {
            let epoch = self.state.epoch;
            let order = if plan.stream {
                Vec::new()
            } else {
                epoch_order(&self.splits.train, self.cfg.seed, epoch)
            };
            let started = Instant::now();
            let Some(totals) = self.train_epoch(&plan, &order, started, opts, progress)? else {
                return Ok(self.summary(true, done));
            };
            let train_secs = started.elapsed().as_secs_f64();
            let val = self.validate(&plan, progress)?;
            let m = self.end_epoch(&plan, &totals, val, started, train_secs)?;
            tracing::info!(
                epoch = m.epoch,
                train_loss_deg2 = m.train_loss_deg2,
                val_mse_deg2 = m.val_mse_deg2,
                best = m.best,
                images_per_s = m.images_per_s,
                "epoch done"
            );
            progress(TrainEvent::EpochEnd(m));
            done.push(m);
        }
        Ok(self.summary(false, done))
    }

    /// Trains the batches of the epoch in progress from its position on, in `order` (empty
    /// for a streamed run); `None` when a stop request ended it (`last` holds the position).
    fn train_epoch(
        &mut self,
        plan: &EpochPlan,
        order: &[usize],
        started: Instant,
        opts: &TrainOptions<'_>,
        progress: &mut dyn FnMut(TrainEvent),
    ) -> Result<Option<EpochTotals>> {
        let epoch = self.state.epoch;
        let mut totals = EpochTotals {
            loss_sum: f64::from_bits(self.progress.epoch_loss_sum_bits),
            frames: self.progress.epoch_frames,
            align_sum: self
                .progress
                .epoch_align_sum_bits
                .map_or(0.0, f64::from_bits),
            images: 0,
        };
        for b in self.state.position..plan.batches {
            if opts.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                self.stop_at(b, &totals, progress)?;
                return Ok(None);
            }
            let items = self.items_of(plan, order, b);
            let (value, batch_frames, align) = self.train_batch(plan, &items, b)?;
            totals.loss_sum += value * batch_frames as f64;
            totals.align_sum += align.unwrap_or(0.0) * batch_frames as f64;
            totals.frames += batch_frames as u64;
            totals.images += batch_frames;
            tracing::debug!(
                epoch = epoch + 1,
                batch = b + 1,
                step = self.state.step,
                "batch trained"
            );
            let secs = started.elapsed().as_secs_f64();
            progress(TrainEvent::Batch {
                epoch: epoch + 1,
                batch: b + 1,
                batches: plan.batches,
                step: self.state.step,
                loss_deg2: value * plan.scale2,
                epoch_loss_deg2: totals.loss_sum / totals.frames as f64 * plan.scale2,
                images_per_s: totals.images as f64 / secs.max(1e-9),
            });
        }
        Ok(Some(totals))
    }

    /// Saves `last` at batch `b` of the epoch in progress, on a stop request.
    fn stop_at(
        &mut self,
        b: u64,
        totals: &EpochTotals,
        progress: &mut dyn FnMut(TrainEvent),
    ) -> Result<()> {
        let epoch = self.state.epoch;
        self.progress.epoch_loss_sum_bits = totals.loss_sum.to_bits();
        self.progress.epoch_frames = totals.frames;
        self.progress.epoch_align_sum_bits = self.aligns().then_some(totals.align_sum.to_bits());
        self.save_last()?;
        tracing::info!(epoch = epoch + 1, batch = b, "stopped on request");
        progress(TrainEvent::Stopped {
            epoch: epoch + 1,
            batch: b,
        });
        Ok(())
    }

    /// The source items of batch `b` of the epoch in progress: from the stream, or from the
    /// epoch's `order`.
    fn items_of(&self, plan: &EpochPlan, order: &[usize], b: u64) -> Vec<BatchItem> {
        let epoch = self.state.epoch;
        let streamed;
        let chunk: &[usize] = if plan.stream {
            let start = (epoch * plan.batches + b) * plan.src_bs as u64;
            streamed = stream_items(
                &self.splits.train,
                self.cfg.seed,
                PURPOSE_ORDER,
                start,
                plan.src_bs,
            );
            &streamed
        } else {
            let lo = b as usize * plan.bs;
            &order[lo..(lo + plan.bs).min(plan.n_train)]
        };
        batch_items(chunk, &self.cfg, epoch, b)
    }

    /// One optimiser step on `items`, batch `b` of the epoch in progress: the loss reported
    /// and the frames it averages over. A non-finite loss is an error before the step.
    fn train_batch(
        &mut self,
        plan: &EpochPlan,
        items: &[BatchItem],
        b: u64,
    ) -> Result<(f64, usize, Option<f64>)> {
        let (device, bs) = (self.model.device(), plan.bs);
        self.adam.zero_grad();
        let BatchLoss {
            loss,
            value,
            frames: batch_frames,
            align,
        } = guard(device, "training step", bs, || {
            self.batch_loss(plan, items, b)
        })?;
        let value = poison(self.state.step + 1, value);
        let total = if self.target.is_some() {
            loss.double_value(&[])
        } else {
            value
        };
        let value = if total.is_finite() { value } else { total };
        if !value.is_finite() {
            return Err(NnError::NonFiniteLoss {
                what: "training loss".into(),
                value,
                epoch: self.state.epoch + 1,
                step: self.state.step + 1,
                batch: b + 1,
            });
        }
        guard(device, "training step", bs, || {
            loss.backward();
            self.adam.step();
            Ok(())
        })?;
        self.state.step += 1;
        self.state.position = b + 1;
        Ok((value, batch_frames, align))
    }

    /// The loss of one training batch (source `items`, plus the target side's batch of an
    /// adapted run).
    fn batch_loss(&self, plan: &EpochPlan, items: &[BatchItem], b: u64) -> Result<BatchLoss> {
        let epoch = self.state.epoch;
        let batch = plan.batcher.batch(self.data, items)?;
        tch::manual_seed(derived_seed(self.cfg.seed, epoch, PURPOSE_TORCH, b));
        let target = self.model.target_from_deg(&batch.steering_deg);
        let Some(t) = &self.target else {
            let loss = self
                .model
                .forward_in(&batch.images, true, self.cfg.precision)
                .mse_loss(&target, tch::Reduction::Mean);
            let value = loss.double_value(&[]);
            return Ok(BatchLoss {
                loss,
                value,
                frames: items.len(),
                align: None,
            });
        };
        self.adapted_loss(t, plan, &batch, &target, epoch * plan.batches + b)
    }

    /// The validation MSE of the epoch in progress (`None` without validation frames).
    fn validate(
        &self,
        plan: &EpochPlan,
        progress: &mut dyn FnMut(TrainEvent),
    ) -> Result<Option<f64>> {
        if plan.val_frames == 0 {
            return Ok(None);
        }
        let epoch = self.state.epoch;
        progress(TrainEvent::Validating {
            epoch: epoch + 1,
            frames: plan.val_frames,
        });
        let mut sets = vec![(self.data, self.splits.val.as_slice())];
        if let Some(t) = self.target.as_ref().filter(|t| t.validates) {
            sets.push((t.data, t.val.as_slice()));
        }
        let val = validation_mse(&self.model, &sets, plan.bs, &plan.batcher)?;
        if !val.is_finite() {
            return Err(NnError::NonFiniteLoss {
                what: "validation MSE".into(),
                value: val,
                epoch: epoch + 1,
                step: self.state.step,
                batch: plan.batches,
            });
        }
        Ok(Some(val))
    }

    /// Completes the epoch in progress: `best` (when it is the best so far), `metrics.csv`,
    /// `timings.csv`, then `last`, in this order; returns its metrics.
    fn end_epoch(
        &mut self,
        plan: &EpochPlan,
        totals: &EpochTotals,
        val: Option<f64>,
        started: Instant,
        train_secs: f64,
    ) -> Result<EpochMetrics> {
        let epoch = self.state.epoch;
        let train_loss = totals.loss_sum / totals.frames.max(1) as f64 * plan.scale2;
        let lr = self.adam.lr();
        // Without validation every epoch is the best so far.
        let best = match val {
            Some(v) => self.progress.best_val().is_none_or(|b| v < b),
            None => true,
        };
        // The state `last` and `best` hold once this epoch is complete.
        self.state.epoch = epoch + 1;
        self.state.position = 0;
        self.progress.epoch_loss_sum_bits = 0f64.to_bits();
        self.progress.epoch_frames = 0;
        self.progress.epoch_align_sum_bits = None;
        if best {
            self.save_best(val)?;
        }
        let m = EpochMetrics {
            epoch: epoch + 1,
            train_loss_deg2: train_loss,
            val_mse_deg2: val,
            lr,
            best,
            seconds: started.elapsed().as_secs_f64(),
            images_per_s: totals.images as f64 / train_secs.max(1e-9),
        };
        self.write_epoch_rows(&m)?;
        if self.aligns() {
            self.write_align_row(plan, totals)?;
        }
        self.save_last()?;
        Ok(m)
    }

    /// Whether the run has an alignment term (CORAL, DANN), logged in `align.csv`.
    fn aligns(&self) -> bool {
        self.target
            .as_ref()
            .is_some_and(|t| t.adapt.method != AdaptMethod::Joint)
    }

    /// Appends the epoch just completed (`state.epoch`) to `align.csv`: the source MSE and the
    /// alignment term in the loss's units, and the alignment's weight at the epoch's end.
    fn write_align_row(&mut self, plan: &EpochPlan, totals: &EpochTotals) -> Result<()> {
        let t = self.target.as_ref().expect("aligns() checked");
        let frames = totals.frames.max(1) as f64;
        let (task, align) = (totals.loss_sum / frames, totals.align_sum / frames);
        let weight = match t.adapt.method {
            AdaptMethod::Coral => t.adapt.lambda,
            AdaptMethod::Dann | AdaptMethod::Joint => self.reversal_coefficient(t, plan),
        };
        self.align_rows
            .push(format!("{},{task},{align},{weight}", self.state.epoch));
        write_rows(
            &self.run_dir.join(files::ALIGN),
            ALIGN_HEADER,
            &self.align_rows,
        )
    }

    /// Records the epoch just completed (`state.epoch`) as the best, and writes `best`.
    fn save_best(&mut self, val: Option<f64>) -> Result<()> {
        self.progress.best_val_mse_bits = val.map(f64::to_bits);
        self.progress.best_epoch = Some(self.state.epoch);
        self.state.rng_state = serde_json::to_value(&self.progress).expect("plain struct");
        save_checkpoint(
            self.run_dir.join(files::BEST),
            &self.model,
            None,
            &self.state,
        )
    }

    /// Appends the rows of `m` to `metrics.csv` and `timings.csv` and rewrites both.
    fn write_epoch_rows(&mut self, m: &EpochMetrics) -> Result<()> {
        let (epoch, train_loss, lr) = (m.epoch, m.train_loss_deg2, m.lr);
        let (seconds, images_per_s) = (m.seconds, m.images_per_s);
        // An empty `val_mse_deg2` cell: no validation frames.
        let val_cell = m.val_mse_deg2.map_or_else(String::new, |v| v.to_string());
        self.metrics_rows
            .push(format!("{epoch},{train_loss},{val_cell},{lr}"));
        self.timings_rows
            .push(format!("{epoch},{seconds:.3},{images_per_s:.1}"));
        write_rows(
            &self.run_dir.join(files::METRICS),
            METRICS_HEADER,
            &self.metrics_rows,
        )?;
        write_rows(
            &self.run_dir.join(files::TIMINGS),
            TIMINGS_HEADER,
            &self.timings_rows,
        )
    }
}

/// The validation MSE in degrees² of `model` on the frames `indices` of each dataset of
/// `sets`, pooled (evaluation mode, no gradients).
fn validation_mse(
    model: &SteeringModel,
    sets: &[(&SteerDataset, &[usize])],
    batch: usize,
    batcher: &SteeringBatcher,
) -> Result<f64> {
    let mut sum = 0.0;
    let mut count = 0;
    for (data, indices) in sets {
        for chunk in indices.chunks(batch) {
            let b = batcher.batch_indices(data, chunk, false)?;
            sum += guard(model.device(), "validation pass", batch, || {
                let pred = model.predict_deg(&b.images)?; // [n, 1] degrees
                Ok((pred - &b.steering_deg)
                    .square()
                    .sum(Kind::Double)
                    .double_value(&[]))
            })?;
        }
        count += indices.len();
    }
    Ok(sum / count as f64)
}

#[cfg(test)]
thread_local! {
    /// Test hook: the optimiser step (from 1) whose loss reads as NaN.
    static POISON_STEP: std::cell::Cell<Option<u64>> = const { std::cell::Cell::new(None) };
}

#[cfg(test)]
fn poison(step: u64, loss: f64) -> f64 {
    if POISON_STEP.with(|p| p.get()) == Some(step) {
        f64::NAN
    } else {
        loss
    }
}

#[cfg(not(test))]
#[inline(always)]
fn poison(_step: u64, loss: f64) -> f64 {
    loss
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::{TrainOptions, train};
    use steerlab_data::test_util::TinySteer;

    /// `n` frames at 10 FPS in 0.5 s split blocks (train, val and test all present).
    fn dataset(n: usize) -> (tempfile::TempDir, SteerDataset) {
        TinySteer::new(n)
            .split([0.6, 0.2, 0.2], 0.5)
            .source("unit test")
            .open_in_temp_dir("d.steer")
    }

    #[test]
    fn nan_loss_stops_with_epoch_and_step_and_keeps_the_last_good_state() {
        let (_d, ds) = dataset(30);
        let run = tempfile::tempdir().unwrap();
        let cfg = TrainConfig {
            batch_size: 8,
            epochs: 3,
            ..TrainConfig::default()
        };
        let batches = Splits::of(&ds).unwrap().train.len().div_ceil(8) as u64;
        // The second batch of epoch 2.
        let bad_step = batches + 2;
        POISON_STEP.with(|p| p.set(Some(bad_step)));
        let result = train(
            &cfg,
            &ds,
            run.path(),
            None,
            &TrainOptions::default(),
            &mut |_| {},
        );
        POISON_STEP.with(|p| p.set(None));
        let e = result.unwrap_err();
        match &e {
            NnError::NonFiniteLoss {
                epoch, step, batch, ..
            } => assert_eq!((*epoch, *step, *batch), (2, bad_step, 2)),
            other => panic!("{other}"),
        }
        let msg = e.to_string();
        assert!(
            msg.contains("epoch 2") && msg.contains(&format!("step {bad_step}")),
            "{msg}"
        );
        // `last` and `best` are those of epoch 1.
        let last = crate::checkpoint::read_checkpoint_meta(run.path().join(files::LAST)).unwrap();
        assert_eq!((last.state.epoch, last.state.position), (1, 0));
        assert_eq!(last.state.step, batches);
        let best = crate::checkpoint::read_checkpoint_meta(run.path().join(files::BEST)).unwrap();
        assert_eq!(best.state.epoch, 1);
        let metrics = std::fs::read_to_string(run.path().join(files::METRICS)).unwrap();
        assert_eq!(metrics.lines().count(), 2, "{metrics}");
    }
}
