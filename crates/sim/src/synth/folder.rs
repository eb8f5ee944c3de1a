//! Output to a generic-CSV dataset folder ([`synth_to_folder`]).

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use steerlab_data::atomic::{AtomicFile, remove_if_exists, write_atomic};
use steerlab_data::lanes::LanesCsvWriter;
use steerlab_data::sidecars::{CONDITIONS_CSV, ConditionsCsv};

use super::CHUNK;
use crate::error::io_err;
use crate::render::View;
use crate::sim::{Sim, SimFrameInfo, SynthSummary};
use crate::{SimConfig, SimError};

/// Writes a generic-CSV dataset folder: `frames/000000.jpg` …, `labels.csv`
/// (`frame,timestamp_s,steering_deg,speed_mps`), `lanes.csv` (native-frame pixels) and
/// `conditions.csv` (each frame's conditions, see [`CONDITIONS_CSV`]), plus `sim_config.json`
/// (the resolved configuration). `progress(frames_done)` is called after
/// each chunk.
///
/// Every file is written with [`steerlab_data::atomic`] (a temporary file beside it, synced,
/// renamed into place); `labels.csv` and `lanes.csv` are committed at the end (old ones are
/// removed first), so an interrupted run never leaves a `labels.csv` that lists missing frames.
pub fn synth_to_folder(
    cfg: &SimConfig,
    out_dir: &Path,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<SynthSummary, SimError> {
    if !cfg.recovery.is_off() {
        return Err(SimError::InvalidConfig {
            field: "recovery.share",
            value: cfg.recovery.share.to_string(),
            reason: "recovery views are written to .steer output only (give a .steer path)".into(),
        });
    }
    let sim = Sim::new(cfg)?;
    let frames_dir = out_dir.join("frames");
    fs::create_dir_all(&frames_dir).map_err(io_err(&frames_dir))?;
    let mut files = FolderFiles::create(out_dir)?;
    let view = View::full(&sim.cam);
    let digits = 6.max(cfg.frames.saturating_sub(1).to_string().len());
    let mut done = 0;
    while done < cfg.frames {
        let end = (done + CHUNK).min(cfg.frames);
        let infos: Vec<(String, SimFrameInfo)> = (done..end)
            .into_par_iter()
            .map(|i| {
                let name = format!("frames/{i:0digits$}.jpg");
                write_jpeg(&sim, i, &view, &out_dir.join(&name))?;
                Ok((name, sim.info(i)))
            })
            .collect::<Result<_, SimError>>()?;
        for (name, info) in &infos {
            files.row(name, info, cfg)?;
        }
        done = end;
        progress(done);
    }
    let json = serde_json::to_vec_pretty(cfg).expect("config serialises");
    write_atomic(&out_dir.join("sim_config.json"), &json)?;
    files.commit()?;
    let summary = sim.summary();
    tracing::info!(frames = summary.frames, out = %out_dir.display(), "wrote simulator folder");
    Ok(summary)
}

/// Renders frame `i` of `sim` in `view` and writes it to `path` as a JPEG (4:2:0, the run's
/// quality), atomically: a killed run leaves whole frames or none (`labels.csv`, which lists
/// them, is committed last).
fn write_jpeg(sim: &Sim, i: usize, view: &View, path: &Path) -> Result<(), SimError> {
    let cfg = &sim.cfg;
    let rgb = sim.render(i, view);
    let mut jpg = Vec::with_capacity(rgb.len() / 8);
    let mut enc = jpeg_encoder::Encoder::new(&mut jpg, cfg.jpeg_quality);
    // 4:2:0 chroma subsampling, as dash-camera JPEGs and video frames have.
    enc.set_sampling_factor(jpeg_encoder::SamplingFactor::F_2_2);
    enc.encode(
        &rgb,
        cfg.width as u16,
        cfg.height as u16,
        jpeg_encoder::ColorType::Rgb,
    )
    .map_err(|e| SimError::Jpeg {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    write_atomic(path, &jpg)?;
    Ok(())
}

/// The label files of a folder being written: `labels.csv`, `lanes.csv` and `conditions.csv`,
/// each committed into place at the end.
struct FolderFiles {
    labels: AtomicFile,
    labels_path: PathBuf,
    lanes: LanesCsvWriter<AtomicFile>,
    lanes_path: PathBuf,
    conds: ConditionsCsv,
}

impl FolderFiles {
    /// Removes the old `labels.csv` and `lanes.csv` of `out_dir` and starts the new files.
    fn create(out_dir: &Path) -> Result<Self, SimError> {
        let labels_path = out_dir.join("labels.csv");
        let lanes_path = out_dir.join("lanes.csv");
        for p in [&labels_path, &lanes_path] {
            remove_if_exists(p).map_err(io_err(p))?;
        }
        let mut labels = AtomicFile::create(&labels_path)?;
        writeln!(labels, "frame,timestamp_s,steering_deg,speed_mps")
            .map_err(io_err(&labels_path))?;
        let lanes =
            LanesCsvWriter::new(AtomicFile::create(&lanes_path)?).map_err(io_err(&lanes_path))?;
        let conds = ConditionsCsv::create(&out_dir.join(CONDITIONS_CSV))?;
        Ok(Self {
            labels,
            labels_path,
            lanes,
            lanes_path,
            conds,
        })
    }

    /// The rows of frame `name` in the three files.
    fn row(&mut self, name: &str, info: &SimFrameInfo, cfg: &SimConfig) -> Result<(), SimError> {
        writeln!(
            self.labels,
            "{name},{:.6},{:.4},{:.3}",
            info.timestamp_s, info.steering_deg, info.speed_mps
        )
        .map_err(io_err(&self.labels_path))?;
        self.lanes
            .write(name, &info.lanes)
            .map_err(io_err(&self.lanes_path))?;
        self.conds.row(name, &cfg.conditions)?;
        Ok(())
    }

    /// Commits the conditions, the lanes and, last, the labels.
    fn commit(self) -> Result<(), SimError> {
        self.conds.commit()?;
        self.lanes
            .finish()
            .map_err(io_err(&self.lanes_path))?
            .commit()?;
        self.labels.commit()?;
        Ok(())
    }
}
