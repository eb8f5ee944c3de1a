//! Training runs end to end on tiny datasets: run folder contents, exact resumption,
//! fine-tuning and bad input.

mod common;

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use steerlab_data::Split;
use steerlab_data::test_util::TinySteer;
use steerlab_nn::safetensors::SafeTensorsFile;
use steerlab_nn::train::{
    BestCheckpoint, Init, RunConfig, TrainConfig, TrainEvent, TrainOptions, files, resume, train,
};
use steerlab_nn::{Arch, NnError, load_model};

/// 40 frames, batch 8, 3 epochs, PilotNet.
fn tiny_cfg() -> TrainConfig {
    TrainConfig {
        batch_size: 8,
        epochs: 3,
        lr: 1e-3,
        ..TrainConfig::default()
    }
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Every tensor of two safetensors files, compared exactly.
fn assert_same_tensors(a: &Path, b: &Path) {
    let (fa, fb) = (
        SafeTensorsFile::read(a).unwrap(),
        SafeTensorsFile::read(b).unwrap(),
    );
    let names: Vec<&String> = fa.tensors().keys().collect();
    assert_eq!(names, fb.tensors().keys().collect::<Vec<_>>());
    for n in names {
        assert!(
            fa.tensor(n).unwrap().equal(&fb.tensor(n).unwrap()),
            "tensor {n} differs"
        );
    }
}

#[test]
fn stopped_and_resumed_run_matches_an_uninterrupted_run() {
    let _serial = common::serial();
    // Bit-exactness holds for a fixed thread count. The tests of this binary run in parallel
    // threads of one process, and with OMP_WAIT_POLICY=PASSIVE (as `make test` sets it) two
    // identical runs here came out different in the last bits while other tests used
    // libtorch at the same time (reductions split over another number of threads). One
    // intra-op thread makes every op's arithmetic fixed.
    tch::set_num_threads(1);
    let (dir, ds) = common::tiny(40, 1);
    let cfg = tiny_cfg();
    let opts = TrainOptions::default();

    // A: uninterrupted.
    let a = dir.path().join("a");
    let mut events = Vec::new();
    let sa = train(&cfg, &ds, &a, None, &opts, &mut |e| events.push(e)).unwrap();
    assert!(!sa.stopped);
    assert_eq!(sa.epochs_completed, 3);
    assert_eq!(sa.epochs.len(), 3);
    let batches = ds.indices(Split::Train).len().div_ceil(8) as u64;
    assert_eq!(sa.steps, 3 * batches);
    assert!(matches!(
        events[0],
        TrainEvent::Started {
            epoch: 1,
            batch: 0,
            epochs: 3,
            ..
        }
    ));
    let n_batch_events = events
        .iter()
        .filter(|e| matches!(e, TrainEvent::Batch { .. }))
        .count();
    assert_eq!(n_batch_events as u64, 3 * batches);

    // The run folder.
    for f in [
        files::CONFIG,
        files::METRICS,
        files::TIMINGS,
        files::BEST,
        files::LAST,
        files::PROVENANCE,
    ] {
        assert!(a.join(f).is_file(), "{f} missing");
    }
    let leftovers: Vec<_> = std::fs::read_dir(&a)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    let run_cfg = RunConfig::read(&a).unwrap();
    assert_eq!(run_cfg.train, cfg);
    assert_eq!(run_cfg.data.checksum, ds.checksum());
    assert_eq!(run_cfg.data.frames, 40);
    assert_eq!(run_cfg.init, None);
    let metrics = String::from_utf8(read(&a.join(files::METRICS))).unwrap();
    let lines: Vec<&str> = metrics.lines().collect();
    assert_eq!(lines[0], "epoch,train_loss_deg2,val_mse_deg2,lr");
    assert_eq!(lines.len(), 4, "{metrics}");
    for (i, l) in lines[1..].iter().enumerate() {
        let cells: Vec<f64> = l.split(',').map(|c| c.parse().unwrap()).collect();
        assert_eq!(cells[0], (i + 1) as f64);
        assert!(cells[1].is_finite() && cells[2].is_finite());
        assert_eq!(cells[3], 1e-3);
    }
    let timings = String::from_utf8(read(&a.join(files::TIMINGS))).unwrap();
    assert!(
        timings.starts_with("epoch,seconds,images_per_s\n"),
        "{timings}"
    );
    assert_eq!(timings.lines().count(), 4);
    let prov: serde_json::Value =
        serde_json::from_slice(&read(&a.join(files::PROVENANCE))).unwrap();
    let s0 = &prov["sessions"][0];
    assert_eq!(s0["kind"], "train");
    assert_eq!(s0["device"], "cpu");
    assert!(s0["torch_threads"].as_i64().unwrap() >= 1);
    assert!(s0["unix_time_s"].as_u64().unwrap() > 1_600_000_000);
    // `best` is the epoch with the lowest validation MSE.
    let best_epoch = sa.best_epoch.unwrap();
    let min = sa
        .epochs
        .iter()
        .map(|m| m.val_mse_deg2.unwrap())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(sa.epochs[best_epoch as usize - 1].val_mse_deg2, Some(min));
    assert_eq!(sa.best_val_mse_deg2, Some(min));
    let (_, best_meta) = load_model(a.join(files::BEST), tch::Device::Cpu).unwrap();
    assert_eq!(best_meta.state.epoch, best_epoch);

    // B: stopped after 3 batches (mid-epoch 1), resumed, stopped again mid-epoch 2, resumed.
    let b = dir.path().join("b");
    let stop = AtomicBool::new(false);
    let opts_b = TrainOptions::default().with_stop(&stop);
    let mut seen = 0;
    let sb = train(&cfg, &ds, &b, None, &opts_b, &mut |e| {
        if let TrainEvent::Batch { .. } = e {
            seen += 1;
            if seen == 3 {
                stop.store(true, Ordering::Relaxed);
            }
        }
    })
    .unwrap();
    assert!(sb.stopped);
    assert_eq!((sb.epochs_completed, sb.steps), (0, 3));
    let meta = steerlab_nn::read_checkpoint_meta(b.join(files::LAST)).unwrap();
    assert_eq!(
        (meta.state.epoch, meta.state.position, meta.state.step),
        (0, 3, 3)
    );

    stop.store(false, Ordering::Relaxed);
    let mut seen = 0;
    let target = batches + 1; // one batch into epoch 2 after finishing epoch 1
    let sb = resume(&b, &ds, &opts_b, &mut |e| {
        if let TrainEvent::Batch { .. } = e {
            seen += 1;
            if seen == target - 3 + 1 {
                stop.store(true, Ordering::Relaxed);
            }
        }
    })
    .unwrap();
    assert!(sb.stopped);
    assert_eq!(sb.epochs_completed, 1);
    stop.store(false, Ordering::Relaxed);
    let mut started = None;
    let sb = resume(&b, &ds, &opts_b, &mut |e| {
        if let TrainEvent::Started { epoch, batch, .. } = e {
            started = Some((epoch, batch));
        }
    })
    .unwrap();
    assert_eq!(started, Some((2, 2)));
    assert!(!sb.stopped);
    assert_eq!((sb.epochs_completed, sb.steps), (3, sa.steps));
    assert_eq!(sb.best_epoch, sa.best_epoch);

    // Identical weights, optimiser state, checkpoints and metrics.
    assert_same_tensors(&a.join(files::LAST), &b.join(files::LAST));
    assert_eq!(read(&a.join(files::LAST)), read(&b.join(files::LAST)));
    assert_eq!(read(&a.join(files::BEST)), read(&b.join(files::BEST)));
    assert_eq!(read(&a.join(files::METRICS)), read(&b.join(files::METRICS)));
    let prov: serde_json::Value =
        serde_json::from_slice(&read(&b.join(files::PROVENANCE))).unwrap();
    assert_eq!(prov["sessions"].as_array().unwrap().len(), 3);

    // A finished run resumes to nothing; a second `train` into it is refused.
    let again = resume(&a, &ds, &opts, &mut |_| {}).unwrap();
    assert!(!again.stopped && again.epochs.is_empty());
    let e = train(&cfg, &ds, &a, None, &opts, &mut |_| {}).unwrap_err();
    assert!(matches!(e, NnError::RunFolder { .. }), "{e}");

    // Fine-tuning from A's best: recorded in config.toml; another architecture is refused.
    let ft = dir.path().join("ft");
    let ft_cfg = TrainConfig {
        epochs: 1,
        ..TrainConfig::finetune_defaults()
    };
    let ft_cfg = TrainConfig {
        batch_size: 8,
        ..ft_cfg
    };
    let s = train(
        &ft_cfg,
        &ds,
        &ft,
        Some(Init::Run(a.clone())),
        &opts,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(s.epochs_completed, 1);
    assert_eq!(
        RunConfig::read(&ft).unwrap().init,
        Some(Init::Run(a.clone()))
    );
    let r = dir.path().join("resnet-ft");
    let r_cfg = TrainConfig {
        arch: Arch::ResNet18,
        ..ft_cfg
    };
    let e = train(
        &r_cfg,
        &ds,
        &r,
        Some(Init::Run(a.clone())),
        &opts,
        &mut |_| {},
    )
    .unwrap_err();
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
    assert!(e.to_string().contains("best.safetensors"), "{e}");

    // From a weights file: recorded as such; a PilotNet file into a ResNet is refused.
    let weights = dir.path().join("a.safetensors");
    let (a_best, _) = load_model(a.join(files::BEST), tch::Device::Cpu).unwrap();
    steerlab_nn::export_safetensors(&a_best, &weights).unwrap();
    let w = dir.path().join("from-weights");
    let init = Init::Weights(weights.clone());
    train(&ft_cfg, &ds, &w, Some(init.clone()), &opts, &mut |_| {}).unwrap();
    assert_eq!(RunConfig::read(&w).unwrap().init, Some(init.clone()));
    let e = train(
        &r_cfg,
        &ds,
        dir.path().join("rw"),
        Some(init),
        &opts,
        &mut |_| {},
    )
    .unwrap_err();
    assert!(matches!(e, NnError::ArchMismatch { .. }), "{e}");

    // Resuming needs the same data and a valid config.toml.
    let other = common::write_dataset(&dir.path().join("other.steer"), 40, 2, 0.5);
    let e = resume(&b, &other, &opts, &mut |_| {}).unwrap_err();
    assert!(matches!(e, NnError::DataMismatch { .. }), "{e}");
    assert!(e.to_string().contains("other.steer"), "{e}");
    let config = b.join(files::CONFIG);
    let text = std::fs::read_to_string(&config).unwrap();
    std::fs::write(&config, text.replace("augment_flip", "augmnet_flip")).unwrap();
    let e = resume(&b, &ds, &opts, &mut |_| {}).unwrap_err().to_string();
    assert!(
        e.contains("config.toml") && e.contains("augmnet_flip") && e.contains("line"),
        "{e}"
    );
}

#[test]
fn empty_train_split_is_an_error_naming_dataset_and_split() {
    let _serial = common::serial();
    let dir = tempfile::tempdir().unwrap();
    // Every block goes to val.
    let ds = TinySteer::new(40)
        .split([0.0, 1.0, 0.0], 0.5)
        .open(&dir.path().join("valonly.steer"));
    assert!(ds.indices(Split::Train).is_empty());
    let e = train(
        &tiny_cfg(),
        &ds,
        dir.path().join("run"),
        None,
        &TrainOptions::default(),
        &mut |_| {},
    )
    .unwrap_err();
    assert!(matches!(e, NnError::EmptySplit { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("valonly.steer") && msg.contains("train split") && !msg.contains("--"),
        "{msg}"
    );
    assert!(!dir.path().join("run").join(files::CONFIG).exists());
}

/// Data without validation frames trains (as Keras and Lightning do): every
/// epoch's weights are the best, and the run's files say there was no validation.
#[test]
fn no_validation_frames_trains_with_best_equal_to_last() {
    let _serial = common::serial();
    tch::set_num_threads(1);
    let dir = tempfile::tempdir().unwrap();
    // 4 s of frames in one 30 s block: everything lands in train.
    let ds = common::write_dataset(&dir.path().join("onesplit.steer"), 40, 3, 30.0);
    assert!(ds.indices(Split::Val).is_empty());
    let run = dir.path().join("run");
    let cfg = TrainConfig {
        epochs: 2,
        ..tiny_cfg()
    };
    let opts = TrainOptions::default();
    let mut events = Vec::new();
    let s = train(&cfg, &ds, &run, None, &opts, &mut |e| events.push(e)).unwrap();
    assert_eq!(s.epochs_completed, 2);
    assert_eq!((s.best_epoch, s.best_val_mse_deg2), (Some(2), None));
    assert!(s.epochs.iter().all(|m| m.best && m.val_mse_deg2.is_none()));
    assert!(
        !events
            .iter()
            .any(|e| matches!(e, TrainEvent::Validating { .. }))
    );
    assert!(matches!(
        events[0],
        TrainEvent::Started { val_frames: 0, .. }
    ));
    // `best` holds the weights of `last`, epoch 2.
    let best = SafeTensorsFile::read(run.join(files::BEST)).unwrap();
    let last = SafeTensorsFile::read(run.join(files::LAST)).unwrap();
    for name in best.tensors().keys() {
        assert!(
            best.tensor(name)
                .unwrap()
                .equal(&last.tensor(name).unwrap()),
            "{name}"
        );
    }
    let (_, best_meta) = load_model(run.join(files::BEST), tch::Device::Cpu).unwrap();
    assert_eq!(best_meta.state.epoch, 2);
    // The files say so: empty val cells, `best = "last-epoch"` in config.toml.
    let metrics = String::from_utf8(read(&run.join(files::METRICS))).unwrap();
    let rows: Vec<Vec<&str>> = metrics
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 2, "{metrics}");
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), 4, "{metrics}");
        assert_eq!(r[0], (i + 1).to_string());
        assert!(r[1].parse::<f64>().unwrap().is_finite());
        assert_eq!(r[2], "", "{metrics}");
    }
    let config = String::from_utf8(read(&run.join(files::CONFIG))).unwrap();
    assert!(config.contains("best = \"last-epoch\""), "{config}");
    assert_eq!(
        RunConfig::read(&run).unwrap().best,
        BestCheckpoint::LastEpoch
    );
    // Stopped and resumed: the same run.
    let stop = AtomicBool::new(false);
    let b = dir.path().join("b");
    let mut batches = 0;
    let sb = train(
        &cfg,
        &ds,
        &b,
        None,
        &TrainOptions::default().with_stop(&stop),
        &mut |e| {
            if let TrainEvent::Batch { .. } = e {
                batches += 1;
                if batches == 6 {
                    stop.store(true, Ordering::Relaxed);
                }
            }
        },
    )
    .unwrap();
    assert!(sb.stopped);
    let sb = resume(&b, &ds, &opts, &mut |_| {}).unwrap();
    assert_eq!((sb.best_epoch, sb.best_val_mse_deg2), (Some(2), None));
    assert_eq!(
        read(&b.join(files::METRICS)),
        read(&run.join(files::METRICS))
    );
    assert_same_tensors(&b.join(files::BEST), &run.join(files::BEST));
    assert_same_tensors(&b.join(files::LAST), &run.join(files::LAST));
}

/// A finished one-epoch run of [`tiny_cfg`] on 24 frames, in `dir/run`.
fn one_epoch_run() -> (
    tempfile::TempDir,
    steerlab_data::SteerDataset,
    std::path::PathBuf,
) {
    let (dir, ds) = common::tiny(24, 2);
    let run = dir.path().join("run");
    let cfg = TrainConfig {
        epochs: 1,
        ..tiny_cfg()
    };
    train(&cfg, &ds, &run, None, &TrainOptions::default(), &mut |_| {}).unwrap();
    (dir, ds, run)
}

/// `train --resume` removes the temporaries a killed session left: the names of
/// `steerlab_data::atomic` (`.NAME.tmp-PID-N`) and steerlab 0.1's (`.NAME.tmp-PID`).
#[test]
fn resume_removes_stale_temporaries_of_both_name_schemes() {
    let _serial = common::serial();
    let (_dir, ds, run) = one_epoch_run();
    let opts = TrainOptions::default();
    let stale = [
        run.join(".last.safetensors.tmp-999999999-7"),
        run.join(".metrics.csv.tmp-999999998"),
    ];
    for p in &stale {
        std::fs::write(p, b"half written").unwrap();
    }
    let keep = run.join("notes.tmp-1-1");
    std::fs::write(&keep, b"a user's file").unwrap();
    resume(&run, &ds, &opts, &mut |_| {}).unwrap();
    for p in &stale {
        assert!(!p.exists(), "{} left", p.display());
    }
    assert!(keep.exists());
}

/// A study slims a finished run's `last` to its weights: `adam` is gone, the model loads as
/// before, a resume reports the run finished with its best epoch; an unfinished run is
/// refused, since its optimiser state is what resumes it.
#[test]
fn a_finished_runs_last_checkpoint_can_drop_its_optimiser_state() {
    let _serial = common::serial();
    let (dir, ds) = common::tiny(24, 2);
    let run = dir.path().join("run");
    let cfg = TrainConfig {
        epochs: 2,
        ..tiny_cfg()
    };
    let opts = TrainOptions::default();
    let full = train(&cfg, &ds, &run, None, &opts, &mut |_| {}).unwrap();
    let before = SafeTensorsFile::read_header(run.join(files::LAST)).unwrap();
    let size = std::fs::metadata(run.join(files::LAST)).unwrap().len();
    steerlab_nn::train::drop_optimiser_state(&run).unwrap();
    let after = SafeTensorsFile::read_header(run.join(files::LAST)).unwrap();
    assert!(before.tensors().keys().any(|k| k.starts_with("adam.")));
    assert!(after.tensors().keys().all(|k| !k.starts_with("adam.")));
    assert!(std::fs::metadata(run.join(files::LAST)).unwrap().len() * 2 < size);
    let meta = steerlab_nn::read_checkpoint_meta(run.join(files::LAST)).unwrap();
    assert!(meta.adam.is_none());
    assert_eq!((meta.state.epoch, meta.state.step), (2, full.steps));
    load_model(run.join(files::LAST), tch::Device::Cpu).unwrap();
    let again = resume(&run, &ds, &opts, &mut |_| {}).unwrap();
    assert!(!again.stopped && again.epochs.is_empty());
    assert_eq!(
        (
            again.epochs_completed,
            again.best_epoch,
            again.best_val_mse_deg2
        ),
        (2, full.best_epoch, full.best_val_mse_deg2)
    );
    // Twice is a no-op.
    steerlab_nn::train::drop_optimiser_state(&run).unwrap();

    let unfinished = dir.path().join("unfinished");
    let stop = AtomicBool::new(false);
    let opts_stop = TrainOptions::default().with_stop(&stop);
    let s = train(&cfg, &ds, &unfinished, None, &opts_stop, &mut |e| {
        if let TrainEvent::Batch { .. } = e {
            stop.store(true, Ordering::Relaxed);
        }
    })
    .unwrap();
    assert!(s.stopped);
    let e = steerlab_nn::train::drop_optimiser_state(&unfinished).unwrap_err();
    assert!(e.to_string().contains("0 of its 2 epochs"), "{e}");
}

/// A finished run that lost its `last.safetensors` is not started over by a resume, which
/// would replace its `best`: the error names the file and `--init`.
#[test]
fn resuming_a_finished_run_without_its_last_checkpoint_is_refused() {
    let _serial = common::serial();
    let (_dir, ds, run) = one_epoch_run();
    let opts = TrainOptions::default();
    std::fs::remove_file(run.join(files::LAST)).unwrap();
    let best = read(&run.join(files::BEST));
    let e = resume(&run, &ds, &opts, &mut |_| {}).unwrap_err();
    assert!(matches!(e, NnError::RunFolder { .. }), "{e}");
    let e = e.to_string();
    assert!(
        e.contains("last.safetensors") && e.contains("--init") && e.contains("epochs (1)"),
        "{e}"
    );
    assert_eq!(read(&run.join(files::BEST)), best, "best was kept");
}

#[test]
fn flipped_and_augmented_training_runs_and_is_recorded() {
    let _serial = common::serial();
    let (dir, ds) = common::tiny(24, 4);
    let cfg = TrainConfig {
        epochs: 1,
        flip: true,
        augment_flip: true,
        seed: 7,
        ..tiny_cfg()
    };
    let run = dir.path().join("run");
    let s = train(&cfg, &ds, &run, None, &TrainOptions::default(), &mut |_| {}).unwrap();
    assert_eq!(s.epochs_completed, 1);
    let rc = RunConfig::read(&run).unwrap();
    assert!(rc.train.flip && rc.train.augment_flip && rc.train.seed == 7);
}

#[test]
fn bf16_mixed_training_learns_keeps_fp32_weights_and_is_recorded() {
    let _serial = common::serial();
    let (dir, ds) = common::tiny(40, 4);
    for arch in [Arch::PilotNet, Arch::ResNet18] {
        let cfg = TrainConfig {
            arch,
            epochs: 2,
            precision: steerlab_nn::Precision::Bf16Mixed,
            ..tiny_cfg()
        };
        let run = dir.path().join(format!("run-{arch}"));
        let s = train(&cfg, &ds, &run, None, &TrainOptions::default(), &mut |_| {}).unwrap();
        assert_eq!(s.epochs_completed, 2);
        assert!(
            s.epochs.iter().all(
                |e| e.train_loss_deg2.is_finite() && e.val_mse_deg2.is_some_and(f64::is_finite)
            )
        );
        let rc = RunConfig::read(&run).unwrap();
        assert_eq!(rc.train.precision, steerlab_nn::Precision::Bf16Mixed);
        let text = std::fs::read_to_string(run.join(files::CONFIG)).unwrap();
        assert!(text.contains("precision = \"bf16-mixed\""), "{text}");
        // The checkpoint holds fp32 weights: the model loads and predicts as any other.
        let (model, _) = load_model(run.join(files::BEST), tch::Device::Cpu).unwrap();
        for (name, v) in model.named_variables() {
            if v.is_floating_point() {
                assert_eq!(v.kind(), tch::Kind::Float, "{arch} {name}");
            }
        }
    }
}
