//! Where a closed-loop frame's time goes: physics and bookkeeping (`next_frame`), rendering,
//! preparing the model's input, the forward pass, at batch 1 (one car: the loop before
//! lockstep) and in lockstep (K cars, forward passes of `DRIVE_BATCH` rows).
//!
//! Run: `cargo run --release -p steerlab-experiment --example drive_profile -- [THREADS]
//! [FRAMES]` (inside `. scripts/env.sh`; default 2 threads, 200 frames). Milliseconds per
//! frame; random weights.

use std::time::{Duration, Instant};

use steerlab_data::PreprocessConfig;
use steerlab_experiment::lockstep::{LockstepDrives, StepTimes};
use steerlab_nn::{Arch, BatchPredictor, DRIVE_BATCH, ModelConfig, normalize_batch};
use steerlab_sim::{ClosedLoop, Domain, DriveOptions, Pilot, SimConfig};

fn route(seed: u64) -> (SimConfig, DriveOptions) {
    let sim = SimConfig {
        domain: Domain::LeftHand,
        seed,
        fps: 26.0,
        ..SimConfig::default()
    };
    let opts = DriveOptions {
        km: 3.0,
        ..DriveOptions::default()
    };
    (sim, opts)
}

fn ms(d: Duration, n: usize) -> f64 {
    d.as_secs_f64() * 1000.0 / n as f64
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let threads = args.first().copied().unwrap_or(2);
    let frames = args.get(1).copied().unwrap_or(200);
    tch::set_num_threads(threads as i32);
    tch::manual_seed(0);
    let pre = PreprocessConfig::default();
    println!("{threads} threads, {frames} frames per figure, ms per frame");
    for arch in [Arch::PilotNet, Arch::ResNet18] {
        let model = ModelConfig::new(arch).init(tch::Device::Cpu).unwrap();
        // Batch 1, one car, as `drive` ran before lockstep.
        let (sim, opts) = route(1001);
        let mut cl = ClosedLoop::new(&sim, &pre, &opts, Pilot::Model).unwrap();
        let mut t = [Duration::ZERO; 4];
        for _ in 0..frames {
            let t0 = Instant::now();
            cl.next_frame().unwrap();
            let t1 = Instant::now();
            let f = cl.render().unwrap();
            let t2 = Instant::now();
            let x = normalize_batch(&tch::Tensor::from_slice(&f.yuv).view([1, 3, 66, 200]));
            let t3 = Instant::now();
            let deg = model.predict_deg(&x).unwrap().double_value(&[0, 0]);
            cl.command(deg);
            let t4 = Instant::now();
            for (acc, d) in t.iter_mut().zip([t1 - t0, t2 - t1, t3 - t2, t4 - t3]) {
                *acc += d;
            }
        }
        println!(
            "{arch} batch 1: physics+bookkeeping {:.2}, render {:.2}, prepare {:.3}, forward {:.2} \
             = {:.2} ms ({:.0} frames/s)",
            ms(t[0], frames),
            ms(t[1], frames),
            ms(t[2], frames),
            ms(t[3], frames),
            ms(t.iter().sum(), frames),
            frames as f64 / t.iter().sum::<Duration>().as_secs_f64()
        );
        // The forward pass alone by batch size (what the padded batch's size trades).
        for b in [1i64, 4, 8, 16, 32] {
            let x = normalize_batch(&tch::Tensor::full(
                [b, 3, 66, 200],
                128,
                (tch::Kind::Uint8, tch::Device::Cpu),
            ));
            let _ = model.predict_deg(&x).unwrap();
            let n = (64 / b as usize).max(3);
            let t0 = Instant::now();
            for _ in 0..n {
                let _ = std::hint::black_box(model.predict_deg(&x).unwrap());
            }
            println!(
                "{arch} forward at batch {b}: {:.2} ms a pass, {:.2} ms a frame",
                ms(t0.elapsed(), n),
                ms(t0.elapsed(), n * b as usize)
            );
        }
        // The padded batch's forward pass alone, full.
        let frame = vec![128u8; 3 * 66 * 200];
        let rows = vec![&frame[..]; DRIVE_BATCH];
        let mut p = BatchPredictor::new(&model, tch::Device::Cpu);
        p.predict_deg(&rows).unwrap();
        let n = (frames / DRIVE_BATCH).max(3);
        let t0 = Instant::now();
        for _ in 0..n {
            p.predict_deg(&rows).unwrap();
        }
        println!(
            "{arch} padded batch of {DRIVE_BATCH}: {:.2} ms a pass, {:.2} ms a frame",
            ms(t0.elapsed(), n),
            ms(t0.elapsed(), n * DRIVE_BATCH)
        );
        for k in [1usize, 32] {
            let routes: Vec<_> = (0..k as u64).map(|i| route(1001 + i)).collect();
            let mut d =
                LockstepDrives::new(&model, &pre, &routes, tch::Device::Cpu, threads).unwrap();
            d.step().unwrap();
            let steps = (frames / k).max(3);
            let mut sum = StepTimes::default();
            let t0 = Instant::now();
            for _ in 0..steps {
                let (_, st) = d.step().unwrap();
                sum.advance += st.advance;
                sum.infer += st.infer;
            }
            let all = t0.elapsed();
            println!(
                "{arch} lockstep K={k}: advance (physics+render, {threads} threads) {:.2}, \
                 prepare+forward+commands {:.2} = {:.2} ms a frame ({:.0} frames/s)",
                ms(sum.advance, steps * k),
                ms(sum.infer, steps * k),
                ms(all, steps * k),
                (steps * k) as f64 / all.as_secs_f64()
            );
        }
    }
}
