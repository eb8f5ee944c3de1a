//! `steerlab-bench`: the steerlab side of `bench/compare` (steerlab against PyTorch, Captum and OpenCV).
//!
//! `bench/compare` (Python, in the peer environment) drives this binary:
//!
//! - `fixtures` writes the inputs both sides read: a simulated `.steer` dataset and the same
//!   frames as raw bytes, simulated 1920×1200 JPEGs, their luma planes, and the initial weights
//!   of PilotNet and ResNet-18 exported with [`steerlab_nn::export_safetensors`] (PyTorch names,
//!   loaded by the peer with `load_state_dict(strict=True)`);
//! - `check` computes steerlab's correctness outputs (model outputs, losses and weights after
//!   N Adam steps, Integrated Gradients attributions, Canny edges, prepared YUV) for the peer
//!   to compare with its own;
//! - `serve` answers JSON lines on stdin: `{"cmd": "setup", "workload": …, "threads": N,
//!   "params": {…}}` prepares a workload, `{"cmd": "run"}` runs one fixed amount of its work and
//!   answers the seconds it took, so the driver can alternate steerlab and peer measurements
//!   (`"params": {"device": "cuda"}` runs the model workloads on a GPU);
//! - `train-epoch` runs one epoch of [`steerlab_nn::train::train`] (what `steerlab train`
//!   runs), for the scaling figures (the driver samples its memory);
//! - `synth` writes a simulated `.steer` dataset of N frames.
//!
//! Every file is little-endian raw data or `.npy`/safetensors/JSON; the layouts are written in
//! `fixtures.json` and in the functions that write them.

mod check;
mod fixtures;
mod workloads;

use std::io::{BufRead, Write};
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use serde_json::{Value, json};

#[derive(Parser)]
#[command(name = "steerlab-bench", about = "The steerlab side of bench/compare")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Writes the shared inputs of both sides into WORK.
    Fixtures {
        /// Output folder.
        #[arg(long)]
        work: PathBuf,
        /// Frames of the simulated dataset (frames.steer, frames.u8).
        #[arg(long, default_value_t = 256)]
        frames: usize,
        /// Simulated 1920×1200 JPEG frames.
        #[arg(long, default_value_t = 4)]
        jpegs: usize,
        /// Simulator and weight seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Writes steerlab's correctness outputs into WORK/check.
    Check {
        /// Folder written by `fixtures`.
        #[arg(long)]
        work: PathBuf,
        /// Adam steps for the loss comparison.
        #[arg(long, default_value_t = 5)]
        steps: usize,
        /// Batch size of those steps.
        #[arg(long, default_value_t = 8)]
        batch: usize,
        /// Images explained with Integrated Gradients (per architecture).
        #[arg(long, default_value_t = 4)]
        ig_images: usize,
        /// libtorch intra-op threads.
        #[arg(long, default_value_t = 1)]
        threads: usize,
    },
    /// Serves timed workloads over JSON lines on stdin / stdout.
    Serve {
        /// Folder written by `fixtures`.
        #[arg(long)]
        work: PathBuf,
    },
    /// Trains one epoch with `steerlab_nn::train::train` (as `steerlab train --epochs 1`).
    TrainEpoch {
        /// The dataset.
        #[arg(long)]
        data: PathBuf,
        /// The run folder (must not hold a run).
        #[arg(long)]
        out: PathBuf,
        /// Architecture.
        #[arg(long, default_value = "pilotnet")]
        arch: String,
        /// Batch size.
        #[arg(long, default_value_t = 128)]
        batch: usize,
    },
    /// Writes a simulated right-hand `.steer` dataset.
    Synth {
        /// Frames.
        #[arg(long)]
        frames: usize,
        /// Output file.
        #[arg(long)]
        out: PathBuf,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

fn main() -> Result<()> {
    // As the steerlab CLI does (see its docs for the measured effect).
    steerlab_nn::keep_freed_memory();
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Fixtures {
            work,
            frames,
            jpegs,
            seed,
        } => fixtures::write(&work, frames, jpegs, seed),
        Cmd::Check {
            work,
            steps,
            batch,
            ig_images,
            threads,
        } => {
            tch::set_num_threads(threads as i32);
            check::run(&work, steps, batch, ig_images)
        }
        Cmd::Serve { work } => serve(&work),
        Cmd::TrainEpoch {
            data,
            out,
            arch,
            batch,
        } => train_epoch(&data, &out, &arch, batch),
        Cmd::Synth { frames, out, seed } => {
            steerlab_sim::synth_steer(steerlab_sim::Domain::RightHand, seed, frames, &out)
                .with_context(|| format!("simulating {frames} frames into {}", out.display()))?;
            Ok(())
        }
    }
}

/// The JSON-lines server: one workload at a time, set up once, run many times.
fn serve(work: &std::path::Path) -> Result<()> {
    let stdin = std::io::stdin();
    let mut stdout = std::io::stdout().lock();
    let mut current: Option<Box<dyn workloads::Workload>> = None;
    for line in stdin.lock().lines() {
        let line = line.context("reading a command from stdin")?;
        if line.trim().is_empty() {
            continue;
        }
        let reply = match handle(work, &line, &mut current) {
            Ok(Some(v)) => v,
            Ok(None) => break,
            Err(e) => json!({"ok": false, "error": format!("{e:#}")}),
        };
        writeln!(stdout, "{reply}").context("writing a reply")?;
        stdout.flush().context("writing a reply")?;
    }
    Ok(())
}

fn handle(
    work: &std::path::Path,
    line: &str,
    current: &mut Option<Box<dyn workloads::Workload>>,
) -> Result<Option<Value>> {
    let cmd: Value = serde_json::from_str(line).with_context(|| format!("bad command {line:?}"))?;
    match cmd["cmd"].as_str() {
        Some("setup") => {
            *current = None; // free the previous workload's memory first
            let name = cmd["workload"]
                .as_str()
                .context("setup needs \"workload\"")?;
            let threads = cmd["threads"].as_u64().context("setup needs \"threads\"")? as usize;
            tch::set_num_threads(threads as i32);
            let w = workloads::setup(work, name, threads, &cmd["params"])
                .with_context(|| format!("setting up {name}"))?;
            let items = w.items();
            *current = Some(w);
            Ok(Some(
                json!({"ok": true, "items": items, "torch_threads": tch::get_num_threads()}),
            ))
        }
        Some("run") => {
            let w = current.as_mut().context("run before setup")?;
            let t = std::time::Instant::now();
            w.run()?;
            if let tch::Device::Cuda(n) = w.device() {
                tch::Cuda::synchronize(n as i64);
            }
            Ok(Some(
                json!({"ok": true, "seconds": t.elapsed().as_secs_f64()}),
            ))
        }
        Some("quit") => Ok(None),
        other => anyhow::bail!("unknown command {other:?}"),
    }
}

fn train_epoch(
    data: &std::path::Path,
    out: &std::path::Path,
    arch: &str,
    batch: usize,
) -> Result<()> {
    use steerlab_nn::train::{TrainConfig, TrainOptions, train};
    let arch: steerlab_nn::Arch = arch.parse()?;
    let ds = steerlab_data::SteerDataset::open(data)
        .with_context(|| format!("opening {}", data.display()))?;
    let cfg = TrainConfig {
        epochs: 1,
        batch_size: batch,
        ..TrainConfig::new(arch)
    };
    let t = std::time::Instant::now();
    let summary = train(
        &cfg,
        &ds,
        out,
        None,
        &TrainOptions::new(tch::Device::Cpu),
        &mut |_| {},
    )
    .with_context(|| format!("training one epoch on {}", data.display()))?;
    println!(
        "{}",
        json!({"seconds": t.elapsed().as_secs_f64(), "frames": ds.len(), "summary": format!("{summary:?}")})
    );
    Ok(())
}
