//! A run folder's `config.toml` ([`RunConfig`]): the resolved configuration, the data it was
//! trained on ([`DataRecord`]), where its weights started ([`Init`]) and how `best` is chosen
//! ([`BestCheckpoint`]).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use steerlab_data::SteerDataset;

use super::{TrainConfig, files};
use crate::error::{NnError, Result};
use crate::safetensors::write_bytes_atomic;

// What the docs link to.
#[cfg(doc)]
use super::train_adapted;
#[cfg(doc)]
use crate::checkpoint::import_safetensors;

/// Where the weights of a new run come from (the architecture must match).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "path", rename_all = "lowercase")]
pub enum Init {
    /// Another run folder's `best` checkpoint (fine-tuning), or a checkpoint file itself.
    /// The model takes its target scale. A run of the other architecture is an
    /// [`NnError::ArchMismatch`].
    Run(PathBuf),
    /// A PyTorch-named safetensors weights file ([`import_safetensors`]); a head of another
    /// shape is re-initialised. A target scale recorded in the file by steerlab is adopted.
    Weights(PathBuf),
}

/// The dataset a run was trained on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataRecord {
    /// The `.steer` file (absolute when it could be resolved).
    pub path: PathBuf,
    /// Its checksum ([`SteerDataset::checksum`]).
    pub checksum: String,
    /// Its number of frames.
    pub frames: u64,
}

/// Which epoch's weights a run's `best.safetensors` holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BestCheckpoint {
    /// The epoch with the lowest validation MSE (the data has validation frames).
    #[default]
    LowestValMse,
    /// The latest completed epoch: the data has no validation frames, so every epoch's
    /// checkpoint is also the best (see the module docs).
    LastEpoch,
}

impl BestCheckpoint {
    fn is_lowest_val_mse(&self) -> bool {
        *self == BestCheckpoint::LowestValMse
    }
}

/// What `config.toml` holds: everything needed to reproduce the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The steerlab version that started the run.
    pub steerlab_version: String,
    /// How `best` is chosen; written only when it is not the default (`best = "last-epoch"`
    /// for data without validation frames), so runs with validation keep their files.
    #[serde(default, skip_serializing_if = "BestCheckpoint::is_lowest_val_mse")]
    pub best: BestCheckpoint,
    /// The training data.
    pub data: DataRecord,
    /// The target-domain data of an adapted run ([`train_adapted`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<DataRecord>,
    /// Where the initial weights came from (absent: freshly initialised from the seed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<Init>,
    /// The resolved hyper-parameters.
    pub train: TrainConfig,
}

impl RunConfig {
    /// Reads `config.toml` of the run folder `run_dir`. An unknown key or a bad value is an
    /// [`NnError::ConfigFile`] naming the file, the line and the key.
    pub fn read(run_dir: impl AsRef<Path>) -> Result<Self> {
        let path = run_dir.as_ref().join(files::CONFIG);
        let text = std::fs::read_to_string(&path).map_err(|e| NnError::io(&path, e))?;
        let cfg: RunConfig = toml::from_str(&text).map_err(|e| NnError::ConfigFile {
            path: path.clone(),
            message: e.to_string(),
        })?;
        cfg.train.validate()?;
        Ok(cfg)
    }

    /// Writes `config.toml` into the run folder `run_dir`, atomically.
    pub(super) fn write(&self, run_dir: &Path) -> Result<()> {
        let path = run_dir.join(files::CONFIG);
        let text = toml::to_string(self).map_err(|e| NnError::ConfigFile {
            path: path.clone(),
            message: e.to_string(),
        })?;
        write_bytes_atomic(&path, text.as_bytes())
    }
}

impl DataRecord {
    /// The record of `data` (its path made absolute when it can be).
    pub(super) fn of(data: &SteerDataset) -> Self {
        let path = std::fs::canonicalize(data.path()).unwrap_or_else(|_| data.path().into());
        Self {
            path,
            checksum: data.checksum(),
            frames: data.len() as u64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Arch;

    #[test]
    fn run_config_round_trips_through_toml_and_refuses_unknown_keys() {
        let cfg = RunConfig {
            steerlab_version: "0.1.0".into(),
            best: BestCheckpoint::LowestValMse,
            data: DataRecord {
                path: "/data/a.steer".into(),
                checksum: "deadbeef".into(),
                frames: 12,
            },
            target: None,
            init: Some(Init::Run("/runs/src".into())),
            train: TrainConfig {
                lr: 3.3e-5,
                ..TrainConfig::new(Arch::ResNet18)
            },
        };
        let text = toml::to_string(&cfg).unwrap();
        assert!(text.contains("kind = \"run\""), "{text}");
        assert_eq!(toml::from_str::<RunConfig>(&text).unwrap(), cfg);
        let none = RunConfig { init: None, ..cfg };
        let text = toml::to_string(&none).unwrap();
        assert_eq!(toml::from_str::<RunConfig>(&text).unwrap(), none);
        // The default rule for `best` is not written (runs with validation keep their files).
        assert!(!text.contains("best ="), "{text}");
        let no_val = RunConfig {
            best: BestCheckpoint::LastEpoch,
            ..none.clone()
        };
        let t = toml::to_string(&no_val).unwrap();
        assert!(t.contains("best = \"last-epoch\""), "{t}");
        assert_eq!(toml::from_str::<RunConfig>(&t).unwrap(), no_val);
        let bad = text.replace("batch_size", "batchsize");
        let e = toml::from_str::<RunConfig>(&bad).unwrap_err().to_string();
        assert!(e.contains("batchsize") && e.contains("line"), "{e}");
    }
}
