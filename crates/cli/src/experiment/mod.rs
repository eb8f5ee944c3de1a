//! The experiment runner: the paper's four strategies × architectures in one command.
//!
//! Stages (each skipped when its outputs are complete, so an interrupted experiment continues
//! where it stopped): (1) source and target data — simulated, or the user's `.steer` files;
//! (2) per architecture, pretraining on the source (`source`) and on the mirrored source
//! (`source-flipped`), then fine-tuning each on the target's train split (`finetuned`,
//! `finetuned-flipped`); (3) every model evaluated on the same target test split;
//! (4) the attention stage ([`stage`]): saliency of every model on one seeded sample of target
//! test images, Left / Center / Right shares with and without the ROI, Figs. 3, 4, 7, 8;
//! (5) `results.json`, `table.md`, `table.csv`. Timings go to `timings.json`, never into
//! `results.json`.

pub mod compare;
pub mod config;
mod stage;
pub mod table;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use steerlab_data::select::{SelectOptions, select_by_steering_variation};
use steerlab_data::steer::write_subset;
use steerlab_data::{PreprocessConfig, Split, SplitOptions, SteerDataset};
use steerlab_nn::Arch;
use steerlab_nn::train::{Init, TrainConfig, TrainOptions};
use steerlab_sim::Domain;

use crate::progress::Ui;
use config::{DataConfig, ExperimentConfig};
use table::{Row, STRATEGIES};

/// Provenance of one dataset in `results.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DataInfo {
    /// Path relative to the experiment folder, or as given.
    pub path: String,
    /// Checksum of the `.steer` file.
    pub checksum: String,
    /// Frames.
    pub frames: usize,
    /// Frames per split (train, val, test).
    pub splits: [usize; 3],
}

/// `results.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Results {
    /// steerlab version.
    pub steerlab_version: String,
    /// The resolved configuration.
    pub config: ExperimentConfig,
    /// Source (right-hand) data.
    pub source: DataInfo,
    /// Target (left-hand) data.
    pub target: DataInfo,
    /// MSE of always predicting the target train split's mean angle, on the target test split.
    pub constant_baseline_mse_deg2: f64,
    /// Table I rows.
    pub rows: Vec<Row>,
}

/// Runs (or continues) the experiment `cfg` in `dir`.
pub fn run(
    cfg: &ExperimentConfig,
    dir: &Path,
    device: tch::Device,
    ui: &Ui,
    stop: &'static std::sync::atomic::AtomicBool,
) -> Result<Results> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut timings: Vec<(String, f64)> = Vec::new();
    let t = Instant::now();
    let source_path = dataset(dir, "source", Domain::RightHand, &cfg.source, ui)?;
    let target_path = dataset(dir, "target", Domain::LeftHand, &cfg.target, ui)?;
    timings.push(("data".into(), t.elapsed().as_secs_f64()));
    let source = SteerDataset::open(&source_path)
        .with_context(|| format!("reading {}", source_path.display()))?;
    let target = SteerDataset::open(&target_path)
        .with_context(|| format!("reading {}", target_path.display()))?;
    if target.indices(Split::Test).is_empty() {
        bail!(
            "{}: the target test split is empty; use more frames or a smaller target.block_s",
            target_path.display()
        );
    }
    let opts = TrainOptions {
        device,
        stop: Some(stop),
    };
    let mut rows = Vec::new();
    for &arch in &cfg.archs {
        for strategy in STRATEGIES {
            let name = format!("{arch}-{strategy}");
            let run_dir = dir.join("runs").join(&name);
            let finetune = strategy.starts_with("finetuned");
            let hyper = if finetune {
                cfg.finetune.get(arch)
            } else {
                cfg.pretrain.get(arch)
            };
            let base = if finetune {
                TrainConfig::finetune_defaults()
            } else {
                TrainConfig::default()
            };
            let tc = TrainConfig {
                arch,
                lr: hyper.lr,
                l2: hyper.l2,
                batch_size: hyper.batch,
                epochs: hyper.epochs,
                seed: cfg.seed,
                flip: strategy == "source-flipped",
                precision: cfg.precision,
                ..base
            };
            let init = finetune.then(|| {
                let from = if strategy == "finetuned-flipped" {
                    "source-flipped"
                } else {
                    "source"
                };
                Init::Run(dir.join("runs").join(format!("{arch}-{from}")))
            });
            let data = if finetune { &target } else { &source };
            let t = Instant::now();
            if run_dir.join(steerlab_nn::train::files::CONFIG).exists() {
                // A run of another configuration must not be reused or resumed silently.
                let have = steerlab_nn::train::RunConfig::read(&run_dir)
                    .with_context(|| format!("reading {}", run_dir.display()))?;
                if have.train != tc {
                    bail!(
                        "{} was trained with other hyper-parameters than this experiment's \
                         ({:?} vs {:?}); remove it or use another --out",
                        run_dir.display(),
                        have.train,
                        tc
                    );
                }
            }
            if complete(&run_dir, tc.epochs) {
                if ui.verbose() {
                    eprintln!("{name}: complete, skipped");
                }
            } else {
                if ui.verbose() {
                    eprintln!(
                        "{name}: training {} epochs on {}",
                        tc.epochs,
                        if finetune { "target" } else { "source" }
                    );
                }
                let mut bar = crate::cmd::train::Progress::new(ui);
                let summary = if run_dir.join(steerlab_nn::train::files::LAST).exists() {
                    steerlab_nn::train::resume(&run_dir, data, &opts, &mut |e| bar.event(e))
                } else {
                    if run_dir.exists() {
                        std::fs::remove_dir_all(&run_dir).with_context(|| {
                            format!("clearing the unfinished {}", run_dir.display())
                        })?;
                    }
                    steerlab_nn::train::train(&tc, data, &run_dir, init, &opts, &mut |e| {
                        bar.event(e)
                    })
                }
                .with_context(|| format!("training {}", run_dir.display()))?;
                if summary.stopped {
                    bail!("interrupted during {name}; run the same command again to continue");
                }
            }
            timings.push((format!("train {name}"), t.elapsed().as_secs_f64()));
            let t = Instant::now();
            let (model, _) =
                steerlab_nn::load_model(run_dir.join(steerlab_nn::train::files::BEST), device)
                    .with_context(|| format!("loading {}", run_dir.display()))?;
            let rep = steerlab_nn::eval::evaluate(&model, &target, Split::Test, cfg.eval_batch)
                .with_context(|| format!("evaluating {name}"))?;
            rep.write_json(run_dir.join("eval.json"))?;
            rep.write_predictions_csv(run_dir.join("predictions.csv"))?;
            timings.push((format!("eval {name}"), t.elapsed().as_secs_f64()));
            rows.push(Row {
                arch: arch.to_string(),
                strategy: strategy.to_string(),
                run: format!("runs/{name}"),
                count: rep.count,
                slope: rep.slope,
                pearson_r: rep.pearson_r,
                bias_deg: rep.bias_deg,
                mse_deg2: rep.mse_deg2,
                rmse_deg: rep.rmse_deg,
                mae_deg: rep.mae_deg,
                collapsed: rep.collapsed,
                saliency: None,
                saliency_roi: None,
                saliency_sd: None,
                saliency_roi_sd: None,
                saliency_images: None,
            });
        }
    }
    if cfg.attention.samples > 0 {
        stage::run(cfg, dir, &target, &mut rows, device, ui, &mut timings)?;
    }
    let results = Results {
        steerlab_version: env!("CARGO_PKG_VERSION").into(),
        config: cfg.clone(),
        source: info(dir, &source),
        target: info(dir, &target),
        constant_baseline_mse_deg2: constant_baseline(&target),
        rows,
    };
    write_atomic(
        &dir.join("results.json"),
        &(serde_json::to_string_pretty(&results)? + "\n"),
    )?;
    write_atomic(&dir.join("table.md"), &table::markdown(&results.rows))?;
    write_atomic(&dir.join("table.csv"), &table::csv(&results.rows))?;
    let timings_json: Vec<serde_json::Value> = timings
        .iter()
        .map(|(s, t)| serde_json::json!({"stage": s, "seconds": t}))
        .collect();
    write_atomic(
        &dir.join("timings.json"),
        &(serde_json::to_string_pretty(&timings_json)? + "\n"),
    )?;
    if ui.verbose() {
        for (s, t) in &timings {
            eprintln!("  {s:<40} {t:>8.1} s");
        }
    }
    Ok(results)
}

/// Whether a run finished all `epochs` (metrics.csv has them and `best` exists).
fn complete(run_dir: &Path, epochs: u64) -> bool {
    let m = run_dir.join(steerlab_nn::train::files::METRICS);
    let rows = std::fs::read_to_string(m).map_or(0, |s| s.lines().count().saturating_sub(1));
    rows as u64 >= epochs && run_dir.join(steerlab_nn::train::files::BEST).exists()
}

/// The `.steer` file of one side: the user's, or simulated (and selected) once.
fn dataset(dir: &Path, name: &str, domain: Domain, c: &DataConfig, ui: &Ui) -> Result<PathBuf> {
    if let Some(p) = &c.steer {
        return Ok(p.clone());
    }
    let data_dir = dir.join("data");
    std::fs::create_dir_all(&data_dir)?;
    let out = data_dir.join(format!("{name}.steer"));
    let spec_path = data_dir.join(format!("{name}.spec.json"));
    let spec = serde_json::to_string_pretty(
        &serde_json::json!({ "domain": domain.to_string(), "data": c }),
    )? + "\n";
    if out.exists()
        && std::fs::read_to_string(&spec_path).is_ok_and(|s| s == spec)
        && SteerDataset::open_unverified(&out).is_ok()
    {
        if ui.verbose() {
            eprintln!("{name} data: {} (exists)", out.display());
        }
        return Ok(out);
    }
    // `c.steer` is None here (returned above), so the side is simulated.
    let sim = c
        .sim_config(domain)
        .context("no simulator settings for a simulated side")?;
    let split = SplitOptions {
        fractions: c.split,
        block_s: c.block_s,
    };
    let bar = ui.bar(c.frames as u64, &format!("{name} sim"));
    let raw = if c.select.is_some() {
        data_dir.join(format!("{name}-all.steer"))
    } else {
        out.clone()
    };
    steerlab_sim::synth_to_steer(&sim, &raw, &PreprocessConfig::default(), &split, &|n| {
        bar.set_position(n as u64)
    })
    .with_context(|| format!("simulating {}", raw.display()))?;
    bar.finish_and_clear();
    if let Some(count) = c.select {
        let all = SteerDataset::open(&raw)?;
        let sel = select_by_steering_variation(
            all.steering_deg(),
            all.timestamps_s(),
            all.sequence_ids(),
            &SelectOptions {
                count,
                min_gap_s: c.min_gap_s,
                ..SelectOptions::default()
            },
        )
        .with_context(|| format!("selecting frames of {}", raw.display()))?;
        write_subset(
            &all,
            &sel.indices,
            &out,
            &split,
            format!(
                "{} ({count} frames selected by steering variation)",
                all.meta().source
            ),
        )?;
        drop(all);
        std::fs::remove_file(&raw).ok();
    }
    write_atomic(&spec_path, &spec)?;
    if ui.verbose() {
        eprintln!("{name} data: {}", out.display());
    }
    Ok(out)
}

fn info(dir: &Path, ds: &SteerDataset) -> DataInfo {
    let mut splits = [0usize; 3];
    for s in ds.splits() {
        splits[*s as usize] += 1;
    }
    DataInfo {
        path: ds
            .path()
            .strip_prefix(dir)
            .unwrap_or(ds.path())
            .display()
            .to_string(),
        checksum: ds.checksum(),
        frames: ds.len(),
        splits,
    }
}

fn constant_baseline(target: &SteerDataset) -> f64 {
    let st = target.steering_deg();
    let train = target.indices(Split::Train);
    let test = target.indices(Split::Test);
    let mean = train.iter().map(|&i| st[i] as f64).sum::<f64>() / train.len().max(1) as f64;
    test.iter()
        .map(|&i| (st[i] as f64 - mean).powi(2))
        .sum::<f64>()
        / test.len().max(1) as f64
}

/// Writes `text` to `path` through a temporary file and a rename ([`write_atomic_bytes`]).
pub fn write_atomic(path: &Path, text: &str) -> Result<()> {
    write_atomic_bytes(path, text.as_bytes())
}

/// Writes `bytes` to `path` through a temporary file beside it (a hidden `.tmp…` name),
/// synced to disk, then renamed over `path`: a reader, or a later run after a crash, sees the
/// old file or the new one, never a part.
pub fn write_atomic_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let ctx = || format!("writing {}", path.display());
    let mut tmp = tempfile::NamedTempFile::new_in(dir).with_context(ctx)?;
    std::io::Write::write_all(&mut tmp, bytes).with_context(ctx)?;
    tmp.as_file().sync_all().with_context(ctx)?;
    tmp.persist(path).with_context(ctx)?;
    Ok(())
}

/// Sizes, image passes and an ETA from a measured warm-up (`--dry-run`).
pub fn dry_run(cfg: &ExperimentConfig, device: tch::Device) -> Result<()> {
    let train_frames =
        |c: &DataConfig| (c.select.unwrap_or(c.frames) as f64 * c.split[0]).round() as u64;
    let val_frames =
        |c: &DataConfig| (c.select.unwrap_or(c.frames) as f64 * c.split[1]).round() as u64;
    println!(
        "source: {} right-hand frames at {} FPS ({:.1} min){}",
        cfg.source.frames,
        cfg.source.fps,
        cfg.source.frames as f64 / cfg.source.fps / 60.0,
        cfg.source
            .steer
            .as_ref()
            .map_or(String::new(), |p| format!(" from {}", p.display()))
    );
    println!(
        "target: {} left-hand frames at {} FPS ({:.1} min), {} selected",
        cfg.target.frames,
        cfg.target.fps,
        cfg.target.frames as f64 / cfg.target.fps / 60.0,
        cfg.target
            .select
            .map_or("all".to_string(), |n| n.to_string())
    );
    let mut total = 0.0;
    for &arch in &cfg.archs {
        let (pre, fine) = (cfg.pretrain.get(arch), cfg.finetune.get(arch));
        let s_per_img = measure(arch, pre.batch, device)?;
        for (stage, h, c, runs) in [
            ("pretrain", pre, &cfg.source, 2u64),
            ("finetune", fine, &cfg.target, 2),
        ] {
            let passes = runs * h.epochs * train_frames(c);
            let val = runs * h.epochs * val_frames(c);
            // Validation is forward only: about a third of a training pass.
            let secs = s_per_img * (passes as f64 + val as f64 / 3.0);
            total += secs;
            println!(
                "{arch} {stage}: {runs} runs × {} epochs × {} frames = {passes} training image passes (+{val} validation); ETA {:.1} h",
                h.epochs,
                train_frames(c),
                secs / 3600.0
            );
        }
    }
    println!(
        "total training ETA on {}: {:.1} h (from a {}-step warm-up per architecture)",
        crate::cmd::device::device_name(device),
        total / 3600.0,
        WARMUP_STEPS
    );
    Ok(())
}

const WARMUP_STEPS: usize = 3;

/// Seconds per training image (forward + backward + Adam) at `batch`, measured.
fn measure(arch: Arch, batch: usize, device: tch::Device) -> Result<f64> {
    tch::manual_seed(0);
    let model = steerlab_nn::ModelConfig::new(arch).init(device)?;
    let mut adam = steerlab_nn::Adam::new(model.var_store(), steerlab_nn::AdamConfig::default())?;
    let x = tch::Tensor::rand([batch as i64, 3, 66, 200], (tch::Kind::Float, device)) * 2.0 - 1.0;
    let y = tch::Tensor::zeros([batch as i64, 1], (tch::Kind::Float, device));
    let mut step = || {
        adam.zero_grad();
        let loss = (model.forward_t(&x, true) - &y)
            .square()
            .mean(tch::Kind::Float);
        loss.backward();
        adam.step();
    };
    step();
    let t = Instant::now();
    for _ in 0..WARMUP_STEPS {
        step();
    }
    Ok(t.elapsed().as_secs_f64() / (WARMUP_STEPS * batch) as f64)
}
