//! Training checkpoints, and export / import of PyTorch `state_dict` weights, as safetensors.
//!
//! # Checkpoints
//!
//! [`save_checkpoint`] writes one safetensors file holding
//! - the model's variables under their PyTorch names (parameters and batch-norm running
//!   statistics),
//! - the Adam state when given: `adam.step`, `adam.m.<name>`, `adam.v.<name>`
//!   ([`crate::optim::Adam::export_state`]),
//! - in the header's `__metadata__`: `steerlab.checkpoint`, the JSON of [`CheckpointMeta`]
//!   (model configuration with the architecture and the target scale, Adam hyper-parameters,
//!   step, epoch, position in the epoch's data order, seed and RNG state), plus
//!   `steerlab.arch` and `steerlab.target_scale_deg` for tools that read only the header.
//!
//! The file is written atomically (temporary file in the same folder, synced, renamed), so an
//! interruption leaves the previous checkpoint intact. Everything in it is deterministic (no
//! dates or host names). [`load_checkpoint`] validates the whole file before changing
//! anything: wrong architecture, truncated or corrupt files, and missing, extra or mis-shaped
//! tensors are [`NnError`]s naming the file, the tensor and the expected and found shapes.
//!
//! # Weight files for PyTorch
//!
//! [`export_safetensors`] writes what `model.load_state_dict(safetensors.torch.load_file(f),
//! strict=True)` expects: PyTorch names and layouts (conv `[out, in, kh, kw]`, linear
//! `[out, in]`, float32), plus, for ResNet-18, torchvision's `bnX.num_batches_tracked` int64
//! scalars that tch does not keep (written as 0; PyTorch only uses them when batch norm's
//! momentum is `None`). [`import_safetensors`] reads such a file, e.g. torchvision ImageNet
//! weights converted by a user, ignoring `num_batches_tracked` and `adam.*` tensors (so a
//! checkpoint is accepted too), and re-initialises the regression head when its shape differs
//! (ImageNet's 1000-class `fc`), saying so in the [`ImportReport`].

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

use crate::error::{NnError, Result};
use crate::model::{Arch, ModelConfig, PYTORCH_KAIMING_UNIFORM, SteeringModel, pytorch_bias_init};
use crate::optim::{Adam, AdamConfig};
use crate::safetensors::{SafeTensorsFile, dtype_name, write_atomic};

/// Metadata key of the checkpoint JSON.
pub const META_CHECKPOINT: &str = "steerlab.checkpoint";
/// Metadata key of the architecture (`pilotnet` / `resnet18`).
pub const META_ARCH: &str = "steerlab.arch";
/// Metadata key of the target scale (degrees per unit of network output).
pub const META_TARGET_SCALE: &str = "steerlab.target_scale_deg";
/// Version of the checkpoint layout written by this build.
pub const CHECKPOINT_FORMAT: u32 = 1;

/// Where training stands; saved in a checkpoint so a resumed run continues exactly.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainState {
    /// Optimiser steps taken (batches trained).
    pub step: u64,
    /// The epoch in progress, from 0.
    pub epoch: u64,
    /// Batches of this epoch's data order already trained (0 at an epoch boundary).
    pub position: u64,
    /// The run's seed.
    pub seed: u64,
    /// The trainer's RNG state, opaque here (e.g. a serialised ChaCha state; `null` if none).
    pub rng_state: serde_json::Value,
}

/// What a checkpoint's metadata holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointMeta {
    /// Layout version ([`CHECKPOINT_FORMAT`]).
    pub format: u32,
    /// The model configuration (architecture, PilotNet options, target scale).
    pub model: ModelConfig,
    /// Adam's hyper-parameters, when the optimiser state is saved.
    pub adam: Option<AdamConfig>,
    /// Training progress.
    pub state: TrainState,
    /// The steerlab version that wrote the checkpoint.
    pub steerlab_version: String,
}

fn model_metadata(model: &SteeringModel) -> BTreeMap<String, String> {
    BTreeMap::from([
        (META_ARCH.to_string(), model.arch().to_string()),
        (
            META_TARGET_SCALE.to_string(),
            model.target_scale_deg().to_string(),
        ),
    ])
}

/// Name prefix of the training-only variables a checkpoint may hold besides the model's
/// (DANN's domain classifier, `domain.fc1.weight` …): restored on resume, skipped when only
/// the model is loaded.
pub const TRAINING_ONLY_PREFIX: &str = "domain.";

/// Writes a checkpoint of `model`, `adam` (if any) and `state` to `path`, atomically.
pub fn save_checkpoint(
    path: impl AsRef<Path>,
    model: &SteeringModel,
    adam: Option<&Adam>,
    state: &TrainState,
) -> Result<()> {
    save_checkpoint_with(path, model, adam, &[], state)
}

/// [`save_checkpoint`] with training-only variables `extra` (names starting with
/// [`TRAINING_ONLY_PREFIX`]) stored beside the model's.
pub fn save_checkpoint_with(
    path: impl AsRef<Path>,
    model: &SteeringModel,
    adam: Option<&Adam>,
    extra: &[(String, Tensor)],
    state: &TrainState,
) -> Result<()> {
    let meta = CheckpointMeta {
        format: CHECKPOINT_FORMAT,
        model: *model.config(),
        adam: adam.map(|a| *a.config()),
        state: state.clone(),
        steerlab_version: env!("CARGO_PKG_VERSION").into(),
    };
    let mut metadata = model_metadata(model);
    metadata.insert(
        META_CHECKPOINT.into(),
        serde_json::to_string(&meta).expect("plain struct"),
    );
    let mut tensors = model.named_variables();
    for (name, t) in extra {
        debug_assert!(name.starts_with(TRAINING_ONLY_PREFIX), "{name}");
        tensors.push((name.clone(), t.shallow_clone()));
    }
    if let Some(adam) = adam {
        tensors.extend(adam.export_state());
    }
    write_atomic(path, &tensors, &metadata)
}

fn parse_meta(file: &SafeTensorsFile) -> Result<CheckpointMeta> {
    let bad = |reason: String| NnError::BadMetadata {
        path: file.path().into(),
        key: META_CHECKPOINT.into(),
        reason,
    };
    let json = file.metadata().get(META_CHECKPOINT).ok_or_else(|| {
        bad("absent: not a steerlab checkpoint (a weights file? use import_safetensors)".into())
    })?;
    let meta: CheckpointMeta =
        serde_json::from_str(json).map_err(|e| bad(format!("not valid: {e}")))?;
    if meta.format != CHECKPOINT_FORMAT {
        return Err(bad(format!(
            "layout version {} is not supported (this build reads {CHECKPOINT_FORMAT})",
            meta.format
        )));
    }
    meta.model.validate()?;
    Ok(meta)
}

/// Reads only the metadata of a checkpoint (cheap; e.g. to build the right model first).
pub fn read_checkpoint_meta(path: impl AsRef<Path>) -> Result<CheckpointMeta> {
    parse_meta(&SafeTensorsFile::read_header(path)?)
}

/// Checks that `file` has tensor `name` with `shape` and `kind`.
fn check_tensor(file: &SafeTensorsFile, name: &str, shape: &[i64], kind: Kind) -> Result<()> {
    let path = || PathBuf::from(file.path());
    let info = file.info(name).ok_or_else(|| NnError::MissingTensor {
        path: path(),
        name: name.into(),
        expected: shape.to_vec(),
    })?;
    if info.shape != shape {
        return Err(NnError::ShapeMismatch {
            path: path(),
            name: name.into(),
            expected: shape.to_vec(),
            found: info.shape.clone(),
        });
    }
    if info.kind != kind {
        return Err(NnError::DtypeMismatch {
            path: path(),
            name: name.into(),
            expected: dtype_name(kind).unwrap_or("?").into(),
            found: dtype_name(info.kind).unwrap_or("?").into(),
        });
    }
    Ok(())
}

fn copy_into(var: &Tensor, value: &Tensor) {
    let value = value.to_device(var.device()).to_kind(var.kind());
    tch::no_grad(|| {
        let mut var = var.shallow_clone();
        var.copy_(&value);
    });
}

/// Restores `model` (and `adam`, when given) from the checkpoint at `path` and returns its
/// metadata. The model takes the checkpoint's target scale.
///
/// Errors, before anything is changed: [`NnError::ArchMismatch`] for a checkpoint of the other
/// architecture, [`NnError::ConfigMismatch`] for other PilotNet options, [`NnError::Truncated`]
/// / [`NnError::Corrupt`] for a damaged file, [`NnError::MissingTensor`],
/// [`NnError::ShapeMismatch`], [`NnError::DtypeMismatch`] and [`NnError::UnexpectedTensor`]
/// for tensors that do not fit (Adam's included, when `adam` is given).
pub fn load_checkpoint(
    path: impl AsRef<Path>,
    model: &mut SteeringModel,
    adam: Option<&mut Adam>,
) -> Result<CheckpointMeta> {
    load_checkpoint_with(path, model, adam, None)
}

/// [`load_checkpoint`] that also restores the training-only variables `extra` (by name, e.g.
/// DANN's domain classifier) saved by [`save_checkpoint_with`]. Without `extra`, such
/// tensors in the file are skipped.
pub fn load_checkpoint_with(
    path: impl AsRef<Path>,
    model: &mut SteeringModel,
    adam: Option<&mut Adam>,
    extra: Option<&[(String, Tensor)]>,
) -> Result<CheckpointMeta> {
    let path = path.as_ref();
    let file = SafeTensorsFile::read(path)?;
    let meta = parse_meta(&file)?;
    check_model_config(path, &meta.model, model)?;
    let vars = model.named_variables();
    let adam_spec = adam.as_ref().map(|a| a.state_spec()).unwrap_or_default();
    let wanted = Wanted {
        vars: &vars,
        extra,
        adam: adam.is_some().then_some(adam_spec.as_slice()),
    };
    wanted.check(&file, model.arch())?;
    // Everything fits: read the tensors, then change the model and the optimiser.
    let values = read_tensors(&file, &vars)?;
    let extra_values = read_tensors(&file, extra.unwrap_or_default())?;
    if let Some(adam) = adam {
        let mut state = BTreeMap::new();
        for (name, _, _) in &adam_spec {
            state.insert(name.clone(), file.tensor(name)?);
        }
        adam.import_state(&state)?;
        if let Some(cfg) = meta.adam {
            adam.set_lr(cfg.lr);
        }
    }
    for ((_, var), value) in vars.iter().zip(&values) {
        copy_into(var, value);
    }
    for ((_, var), value) in extra.unwrap_or_default().iter().zip(&extra_values) {
        copy_into(var, value);
    }
    model.set_target_scale_deg(meta.model.target_scale_deg);
    Ok(meta)
}

/// Checks that the checkpoint `path`'s model configuration `found` is `model`'s: the same
/// architecture and, for PilotNet, the same options.
fn check_model_config(path: &Path, found: &ModelConfig, model: &SteeringModel) -> Result<()> {
    if found.arch != model.arch() {
        return Err(NnError::ArchMismatch {
            path: path.into(),
            expected: model.arch(),
            found: found.arch,
        });
    }
    if model.arch() == Arch::PilotNet && found.pilotnet != model.config().pilotnet {
        let (a, b) = (found.pilotnet, model.config().pilotnet);
        let (key, expected, found) = if a.activation != b.activation {
            (
                "pilotnet.activation",
                b.activation.to_string(),
                a.activation.to_string(),
            )
        } else {
            (
                "pilotnet.dropout",
                b.dropout.to_string(),
                a.dropout.to_string(),
            )
        };
        return Err(NnError::ConfigMismatch {
            path: path.into(),
            key: key.into(),
            expected,
            found,
        });
    }
    Ok(())
}

/// The tensors a checkpoint load restores: the model's variables, the training-only `extra`
/// ones (when restored) and Adam's state (`name`, shape, kind; when restored).
struct Wanted<'a> {
    vars: &'a [(String, Tensor)],
    extra: Option<&'a [(String, Tensor)]>,
    adam: Option<&'a [(String, Vec<i64>, Kind)]>,
}

impl Wanted<'_> {
    /// Checks that `file` has every wanted tensor, of its shape and kind, and nothing else but
    /// the Adam and training-only tensors that are not restored (a model of `arch`).
    fn check(&self, file: &SafeTensorsFile, arch: Arch) -> Result<()> {
        let mut known: HashSet<String> = HashSet::new();
        for (name, var) in self.vars.iter().chain(self.extra.unwrap_or_default()) {
            check_tensor(file, name, &var.size(), var.kind())?;
            known.insert(name.clone());
        }
        for (name, shape, kind) in self.adam.unwrap_or_default() {
            check_tensor(file, name, shape, *kind)?;
            known.insert(name.clone());
        }
        for (name, info) in file.tensors() {
            // Adam tensors are skipped (not rejected) when no optimiser is restored (evaluation).
            let skipped = (self.adam.is_none() && name.starts_with("adam."))
                || (self.extra.is_none() && name.starts_with(TRAINING_ONLY_PREFIX));
            if !known.contains(name) && !skipped {
                return Err(NnError::UnexpectedTensor {
                    path: file.path().into(),
                    name: name.clone(),
                    found: info.shape.clone(),
                    arch,
                });
            }
        }
        Ok(())
    }
}

/// The tensors of `file` named as `vars`, in their order.
fn read_tensors(file: &SafeTensorsFile, vars: &[(String, Tensor)]) -> Result<Vec<Tensor>> {
    vars.iter().map(|(name, _)| file.tensor(name)).collect()
}

/// Builds the model a checkpoint describes on `device` and loads its weights (no optimiser):
/// what evaluation, prediction and export use.
pub fn load_model(
    path: impl AsRef<Path>,
    device: Device,
) -> Result<(SteeringModel, CheckpointMeta)> {
    let path = path.as_ref();
    let meta = read_checkpoint_meta(path)?;
    let mut model = meta.model.init(device)?;
    let meta = load_checkpoint(path, &mut model, None)?;
    Ok((model, meta))
}

/// Suffix of torchvision's batch-norm counters.
const NUM_BATCHES_TRACKED: &str = "num_batches_tracked";

/// Writes the model's weights to `path` (atomically) as PyTorch expects them for
/// `load_state_dict(strict=True)`: see the module docs. Returns the tensor names written.
pub fn export_safetensors(model: &SteeringModel, path: impl AsRef<Path>) -> Result<Vec<String>> {
    let mut tensors = model.named_variables();
    let counters: Vec<(String, Tensor)> = tensors
        .iter()
        .filter_map(|(name, _)| name.strip_suffix(".running_mean"))
        .map(|bn| (format!("{bn}.{NUM_BATCHES_TRACKED}"), Tensor::from(0i64)))
        .collect();
    tensors.extend(counters);
    tensors.sort_by(|a, b| a.0.cmp(&b.0));
    let mut metadata = model_metadata(model);
    // safetensors.torch writes {"format": "pt"}; some loaders look for it.
    metadata.insert("format".into(), "pt".into());
    write_atomic(path, &tensors, &metadata)?;
    Ok(tensors.into_iter().map(|t| t.0).collect())
}

/// What [`import_safetensors`] did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ImportReport {
    /// Variables loaded from the file.
    pub loaded: Vec<String>,
    /// Head variables re-initialised because their shape in the file differs (e.g. an
    /// ImageNet classifier's `fc`), with PyTorch's default initialisation.
    pub reinitialised: Vec<String>,
    /// Tensors of the file ignored (`*.num_batches_tracked`, `adam.*`).
    pub ignored: Vec<String>,
    /// The target scale recorded in the file by steerlab, if any (the model keeps its own).
    pub target_scale_deg: Option<f64>,
}

/// Loads PyTorch-named weights from the safetensors file at `path` into `model` (see the
/// module docs) and says what was loaded, re-initialised and ignored.
///
/// Errors, before anything is changed: a file that steerlab marked as the other architecture
/// ([`NnError::ArchMismatch`]); a missing tensor, a mis-shaped tensor other than the head, a
/// non-float tensor, or a tensor the model does not have ([`NnError::MissingTensor`],
/// [`NnError::ShapeMismatch`], [`NnError::DtypeMismatch`], [`NnError::UnexpectedTensor`]);
/// a truncated or corrupt file.
pub fn import_safetensors(
    model: &mut SteeringModel,
    path: impl AsRef<Path>,
) -> Result<ImportReport> {
    let path = path.as_ref();
    let file = SafeTensorsFile::read(path)?;
    if let Some(found) = file
        .metadata()
        .get(META_ARCH)
        .and_then(|a| a.parse::<Arch>().ok())
    {
        if found != model.arch() {
            return Err(NnError::ArchMismatch {
                path: path.into(),
                expected: model.arch(),
                found,
            });
        }
    }
    let head = model.arch().head_names();
    let vars = model.named_variables();
    let mut report = ImportReport {
        target_scale_deg: recorded_target_scale(&file)?,
        ..Default::default()
    };
    let reinit_head = check_weights(&file, &vars, head)?;
    report.ignored = ignored_tensors(&file, &vars, model.arch())?;
    let mut values = Vec::new();
    for (name, var) in &vars {
        if reinit_head && head.contains(&name.as_str()) {
            continue;
        }
        values.push((var, file.tensor(name)?));
        report.loaded.push(name.clone());
    }
    for (var, value) in values {
        copy_into(var, &value);
    }
    if reinit_head {
        reinitialise_linear(model, head)?;
        report.reinitialised = head.iter().map(|s| s.to_string()).collect();
        tracing::info!(
            path = %path.display(),
            head = ?head,
            "the file's regression head has another shape: re-initialised"
        );
    }
    Ok(report)
}

/// The target scale steerlab recorded in `file`, if any. It is adopted by
/// `train --init-weights`: it must be a usable one.
fn recorded_target_scale(file: &SafeTensorsFile) -> Result<Option<f64>> {
    let Some(s) = file.metadata().get(META_TARGET_SCALE) else {
        return Ok(None);
    };
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(Some(v)),
        _ => Err(NnError::BadMetadata {
            path: file.path().into(),
            key: META_TARGET_SCALE.into(),
            reason: format!("{s:?} is not a positive number of degrees"),
        }),
    }
}

/// Checks the weights `file` holds for the variables `vars`: each present, of a float type,
/// of its variable's shape, except the `head`'s; returns whether the head has another shape
/// (and is to be re-initialised).
fn check_weights(
    file: &SafeTensorsFile,
    vars: &[(String, Tensor)],
    head: [&str; 2],
) -> Result<bool> {
    let path = || PathBuf::from(file.path());
    let mut reinit_head = false;
    for (name, var) in vars {
        let expected = var.size();
        // Mis-shaped tensors are reported before missing ones: they say more about the file.
        let Some(info) = file.info(name) else {
            continue;
        };
        if !matches!(
            info.kind,
            Kind::Float | Kind::Double | Kind::Half | Kind::BFloat16
        ) {
            return Err(NnError::DtypeMismatch {
                path: path(),
                name: name.clone(),
                expected: "F32 (or another float type)".into(),
                found: dtype_name(info.kind).unwrap_or("?").into(),
            });
        }
        if info.shape != expected {
            if head.contains(&name.as_str()) {
                reinit_head = true;
            } else {
                return Err(NnError::ShapeMismatch {
                    path: path(),
                    name: name.clone(),
                    expected,
                    found: info.shape.clone(),
                });
            }
        }
    }
    if let Some((name, var)) = vars.iter().find(|(n, _)| file.info(n).is_none()) {
        return Err(NnError::MissingTensor {
            path: path(),
            name: name.clone(),
            expected: var.size(),
        });
    }
    Ok(reinit_head)
}

/// The tensors of `file` that are not variables of `vars` (a model of `arch`) and are ignored
/// (`*.num_batches_tracked`, `adam.*`); any other is an error.
fn ignored_tensors(
    file: &SafeTensorsFile,
    vars: &[(String, Tensor)],
    arch: Arch,
) -> Result<Vec<String>> {
    let names: HashSet<&str> = vars.iter().map(|(n, _)| n.as_str()).collect();
    let mut ignored = Vec::new();
    for (name, info) in file.tensors() {
        if names.contains(name.as_str()) {
            continue;
        }
        if name.ends_with(NUM_BATCHES_TRACKED) || name.starts_with("adam.") {
            ignored.push(name.clone());
        } else {
            return Err(NnError::UnexpectedTensor {
                path: file.path().into(),
                name: name.clone(),
                found: info.shape.clone(),
                arch,
            });
        }
    }
    Ok(ignored)
}

/// PyTorch's `nn.Linear.reset_parameters`: Kaiming-uniform weight (bound 1/√fan_in) and
/// uniform bias in ±1/√fan_in — what tch's `nn::linear` does at creation.
fn reinitialise_linear(model: &SteeringModel, [weight, bias]: [&str; 2]) -> Result<()> {
    let vars = model.var_store().variables();
    let get = |n: &str| {
        vars.get(n)
            .map(Tensor::shallow_clone)
            .ok_or_else(|| NnError::MissingTensor {
                path: PathBuf::new(),
                name: n.into(),
                expected: Vec::new(),
            })
    };
    let (mut w, mut b) = (get(weight)?, get(bias)?);
    let fan_in = w.size()[1];
    tch::no_grad(|| {
        PYTORCH_KAIMING_UNIFORM.set(&mut w);
        pytorch_bias_init(fan_in).set(&mut b);
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Activation, PilotNetConfig, normalize_batch};
    use crate::optim::AdamConfig;
    use crate::safetensors::SafeTensorsFile;

    fn model(arch: Arch, seed: i64) -> SteeringModel {
        tch::manual_seed(seed);
        ModelConfig::new(arch).init(Device::Cpu).unwrap()
    }

    fn inputs(n: i64) -> Tensor {
        tch::manual_seed(99);
        normalize_batch(&Tensor::randint(
            256,
            [n, 3, 66, 200],
            (Kind::Uint8, Device::Cpu),
        ))
    }

    /// One training step on a random batch.
    fn train_step(model: &SteeringModel, adam: &mut Adam, xs: &Tensor) {
        adam.zero_grad();
        let y = Tensor::ones([xs.size()[0], 1], (Kind::Float, Device::Cpu));
        model
            .forward_t(xs, true)
            .mse_loss(&y, tch::Reduction::Mean)
            .backward();
        adam.step();
    }

    fn same_variables(a: &SteeringModel, b: &SteeringModel) -> bool {
        a.named_variables()
            .iter()
            .zip(b.named_variables())
            .all(|(x, y)| x.0 == y.0 && x.1.equal(&y.1))
    }

    fn state() -> TrainState {
        TrainState {
            step: 1,
            epoch: 2,
            position: 3,
            seed: 42,
            rng_state: serde_json::json!({"word_pos": 17}),
        }
    }

    #[test]
    fn checkpoint_round_trip_restores_weights_optimiser_and_state() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("last.safetensors");
        let xs = inputs(2);
        let cfg = ModelConfig::default().with_target_scale_deg(7.5);
        tch::manual_seed(3);
        let a = cfg.init(Device::Cpu).unwrap();
        let mut adam_a = Adam::new(a.var_store(), AdamConfig::default().with_lr(1e-3)).unwrap();
        train_step(&a, &mut adam_a, &xs);
        save_checkpoint(&path, &a, Some(&adam_a), &state()).unwrap();
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            1,
            "no temporary left"
        );

        let meta = read_checkpoint_meta(&path).unwrap();
        assert_eq!(meta.state, state());
        assert_eq!(meta.model.arch, Arch::PilotNet);
        assert_eq!(meta.model.target_scale_deg, 7.5);

        let mut b = model(Arch::PilotNet, 4);
        let mut adam_b = Adam::new(b.var_store(), AdamConfig::default().with_lr(1e-3)).unwrap();
        assert!(!same_variables(&a, &b));
        let meta_b = load_checkpoint(&path, &mut b, Some(&mut adam_b)).unwrap();
        assert_eq!(meta_b, meta);
        assert!(same_variables(&a, &b));
        assert_eq!(b.target_scale_deg(), 7.5);
        assert_eq!(adam_b.step_count(), 1);
        let (c, _) = load_model(&path, Device::Cpu).unwrap();
        assert!(same_variables(&a, &c));
        // Resuming gives the same next step as not stopping.
        train_step(&a, &mut adam_a, &xs);
        train_step(&b, &mut adam_b, &xs);
        assert!(same_variables(&a, &b));

        let names: Vec<String> = SafeTensorsFile::read_header(&path)
            .unwrap()
            .tensors()
            .keys()
            .cloned()
            .collect();
        assert!(
            names.contains(&"adam.m.conv1.weight".to_string()),
            "{names:?}"
        );
        assert!(names.contains(&"adam.v.fc4.bias".to_string()), "{names:?}");
    }

    #[test]
    fn resnet_checkpoint_keeps_running_statistics() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("best.safetensors");
        let a = model(Arch::ResNet18, 5);
        let _ = tch::no_grad(|| a.forward_t(&inputs(2), true)); // moves the running statistics
        save_checkpoint(&path, &a, None, &TrainState::default()).unwrap();
        let (b, _) = load_model(&path, Device::Cpu).unwrap();
        assert!(same_variables(&a, &b));
        let xs = inputs(2);
        assert!(
            a.predict_deg(&xs)
                .unwrap()
                .equal(&b.predict_deg(&xs).unwrap())
        );
    }

    #[test]
    fn checkpoint_of_the_other_architecture_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.safetensors");
        save_checkpoint(
            &path,
            &model(Arch::PilotNet, 1),
            None,
            &TrainState::default(),
        )
        .unwrap();
        let mut r = model(Arch::ResNet18, 1);
        let e = load_checkpoint(&path, &mut r, None).unwrap_err();
        assert!(
            matches!(
                e,
                NnError::ArchMismatch {
                    expected: Arch::ResNet18,
                    found: Arch::PilotNet,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("p.safetensors"), "{e}");
        let cfg = ModelConfig::default()
            .with_pilotnet(PilotNetConfig::default().with_activation(Activation::Relu));
        let mut relu = cfg.init(Device::Cpu).unwrap();
        let e = load_checkpoint(&path, &mut relu, None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("pilotnet.activation") && e.contains("elu"),
            "{e}"
        );
    }

    #[test]
    fn truncated_or_corrupt_checkpoint_is_an_error_never_a_panic() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.safetensors");
        let m = model(Arch::PilotNet, 1);
        let adam = Adam::new(m.var_store(), AdamConfig::default()).unwrap();
        save_checkpoint(&path, &m, Some(&adam), &TrainState::default()).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let cut = dir.path().join("cut.safetensors");
        for len in [0, 4, 8, 100, bytes.len() / 2, bytes.len() - 1] {
            std::fs::write(&cut, &bytes[..len]).unwrap();
            let mut m2 = model(Arch::PilotNet, 2);
            let e = load_checkpoint(&cut, &mut m2, None).unwrap_err();
            assert!(matches!(e, NnError::Truncated { .. }), "{len}: {e}");
            assert!(e.to_string().contains("cut.safetensors"), "{e}");
        }
        // Flipped header bytes: corrupt JSON.
        let mut bad = bytes.clone();
        bad[9] = b'#';
        std::fs::write(&cut, &bad).unwrap();
        let mut m2 = model(Arch::PilotNet, 2);
        let e = load_checkpoint(&cut, &mut m2, None).unwrap_err();
        assert!(matches!(e, NnError::Corrupt { .. }), "{e}");
        // A weights export is not a checkpoint.
        export_safetensors(&m, &cut).unwrap();
        let e = load_checkpoint(&cut, &mut m2, None).unwrap_err();
        assert!(matches!(e, NnError::BadMetadata { .. }), "{e}");
    }

    #[test]
    fn checkpoint_with_a_misshaped_or_missing_tensor_names_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.safetensors");
        let m = model(Arch::PilotNet, 1);
        save_checkpoint(&path, &m, None, &TrainState::default()).unwrap();
        let file = SafeTensorsFile::read(&path).unwrap();
        let mut tensors: Vec<(String, Tensor)> = file
            .tensors()
            .keys()
            .filter(|n| *n != "fc2.bias")
            .map(|n| (n.clone(), file.tensor(n).unwrap()))
            .collect();
        let bad = dir.path().join("bad.safetensors");
        write_atomic(&bad, &tensors, file.metadata()).unwrap();
        let mut m2 = model(Arch::PilotNet, 2);
        let e = load_checkpoint(&bad, &mut m2, None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("missing tensor `fc2.bias`") && e.contains("[50]"),
            "{e}"
        );
        for (name, t) in &mut tensors {
            if name == "fc1.weight" {
                *t = Tensor::zeros([100, 1000], (Kind::Float, Device::Cpu));
            }
        }
        tensors.push((
            "fc2.bias".into(),
            Tensor::zeros([50], (Kind::Float, Device::Cpu)),
        ));
        write_atomic(&bad, &tensors, file.metadata()).unwrap();
        let before = m2.named_variables()[0].1.copy();
        let e = load_checkpoint(&bad, &mut m2, None).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "{}: tensor `fc1.weight` has shape [100, 1000], expected [100, 1152]",
                bad.display()
            )
        );
        assert!(m2.named_variables()[0].1.equal(&before), "nothing changed");
        // Optimiser state asked for but absent.
        let mut adam = Adam::new(m2.var_store(), AdamConfig::default()).unwrap();
        let e = load_checkpoint(&path, &mut m2, Some(&mut adam))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing tensor `adam.step`"), "{e}");
    }

    #[test]
    fn export_then_import_gives_identical_predictions() {
        let dir = tempfile::tempdir().unwrap();
        let xs = inputs(2);
        for arch in Arch::ALL {
            let path = dir.path().join(format!("{arch}.safetensors"));
            let a = model(arch, 10);
            let _ = tch::no_grad(|| a.forward_t(&xs, true)); // non-default running statistics
            export_safetensors(&a, &path).unwrap();
            let mut b = model(arch, 11);
            assert!(
                !a.predict_deg(&xs)
                    .unwrap()
                    .equal(&b.predict_deg(&xs).unwrap())
            );
            let report = import_safetensors(&mut b, &path).unwrap();
            assert!(report.reinitialised.is_empty());
            assert_eq!(report.target_scale_deg, Some(10.0));
            assert!(same_variables(&a, &b), "{arch}");
            assert!(
                a.predict_deg(&xs)
                    .unwrap()
                    .equal(&b.predict_deg(&xs).unwrap()),
                "{arch}"
            );
        }
    }

    #[test]
    fn export_writes_the_pytorch_state_dict() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.safetensors");
        let names = export_safetensors(&model(Arch::ResNet18, 1), &path).unwrap();
        // torchvision.models.resnet18(num_classes=1).state_dict() has 122 entries.
        assert_eq!(names.len(), 122);
        let file = SafeTensorsFile::read(&path).unwrap();
        let nbt = file
            .info("layer3.0.downsample.1.num_batches_tracked")
            .unwrap();
        assert_eq!((nbt.kind, nbt.shape.as_slice()), (Kind::Int64, &[][..]));
        assert_eq!(
            file.info("bn1.num_batches_tracked").unwrap().kind,
            Kind::Int64
        );
        assert_eq!(file.info("fc.weight").unwrap().shape, [1, 512]);
        assert_eq!(file.info("conv1.weight").unwrap().kind, Kind::Float);
        assert_eq!(file.metadata()["format"], "pt");
        let p = dir.path().join("p.safetensors");
        let names = export_safetensors(&model(Arch::PilotNet, 1), &p).unwrap();
        assert_eq!(names.len(), 18);
        assert!(names.iter().all(|n| !n.contains("num_batches")));
    }

    #[test]
    fn import_reinitialises_a_head_of_another_shape() {
        // An ImageNet-style file: 1000-class fc, no steerlab metadata.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("imagenet.safetensors");
        let src = model(Arch::ResNet18, 20);
        let mut tensors: Vec<(String, Tensor)> = src
            .named_variables()
            .into_iter()
            .filter(|(n, _)| !n.starts_with("fc."))
            .collect();
        tensors.push((
            "fc.weight".into(),
            Tensor::zeros([1000, 512], (Kind::Float, Device::Cpu)),
        ));
        tensors.push((
            "fc.bias".into(),
            Tensor::zeros([1000], (Kind::Float, Device::Cpu)),
        ));
        tensors.push(("bn1.num_batches_tracked".into(), Tensor::from(5i64)));
        write_atomic(&path, &tensors, &BTreeMap::new()).unwrap();
        let mut m = model(Arch::ResNet18, 21);
        let report = import_safetensors(&mut m, &path).unwrap();
        assert_eq!(report.reinitialised, ["fc.weight", "fc.bias"]);
        assert_eq!(report.ignored, ["bn1.num_batches_tracked"]);
        assert_eq!(report.target_scale_deg, None);
        let vars = m.var_store().variables();
        assert!(vars["conv1.weight"].equal(&src.var_store().variables()["conv1.weight"]));
        let fc = &vars["fc.weight"];
        assert_eq!(fc.size(), [1, 512]);
        let bound = 1.0 / 512f64.sqrt();
        assert!(fc.abs().max().double_value(&[]) <= bound + 1e-6);
        assert!(fc.abs().sum(Kind::Double).double_value(&[]) > 0.0);
    }

    #[test]
    fn import_of_misfitting_files_names_the_tensor() {
        let dir = tempfile::tempdir().unwrap();
        // A PilotNet export into a ResNet: refused by its metadata.
        let p = dir.path().join("p.safetensors");
        export_safetensors(&model(Arch::PilotNet, 1), &p).unwrap();
        let mut r = model(Arch::ResNet18, 1);
        let e = import_safetensors(&mut r, &p).unwrap_err();
        assert!(matches!(e, NnError::ArchMismatch { .. }), "{e}");
        // Without metadata: the first mis-shaped tensor is named with both shapes.
        let tensors = model(Arch::PilotNet, 1).named_variables();
        write_atomic(&p, &tensors, &BTreeMap::new()).unwrap();
        let e = import_safetensors(&mut r, &p).unwrap_err().to_string();
        assert!(
            e.contains("`conv1.weight` has shape [24, 3, 5, 5], expected [64, 3, 7, 7]"),
            "{e}"
        );
        // A missing tensor.
        let mut m = model(Arch::PilotNet, 2);
        let fewer: Vec<_> = tensors
            .iter()
            .filter(|t| t.0 != "conv3.bias")
            .map(|(n, t)| (n.clone(), t.shallow_clone()))
            .collect();
        write_atomic(&p, &fewer, &BTreeMap::new()).unwrap();
        let e = import_safetensors(&mut m, &p).unwrap_err().to_string();
        assert!(
            e.contains("missing tensor `conv3.bias`") && e.contains("[48]"),
            "{e}"
        );
        // An extra tensor.
        let mut more = fewer;
        more.push((
            "conv3.bias".into(),
            Tensor::zeros([48], (Kind::Float, Device::Cpu)),
        ));
        more.push((
            "conv6.weight".into(),
            Tensor::zeros([2], (Kind::Float, Device::Cpu)),
        ));
        write_atomic(&p, &more, &BTreeMap::new()).unwrap();
        let e = import_safetensors(&mut m, &p).unwrap_err().to_string();
        assert!(e.contains("unexpected tensor `conv6.weight`"), "{e}");
    }
}
