//! Training with a second, target-domain dataset (joint, CORAL, DANN), L2-SP fine-tuning and
//! AdaBN, end to end on tiny datasets: the unsupervised methods never read a target label,
//! adapted runs resume bit for bit, and bad settings are refused.

mod common;

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use steerlab_data::test_util::TinySteer;
use steerlab_data::{Split, SteerDataset};
use steerlab_nn::adapt::{adapt_batch_norm, batch_norm_statistics, l2_sp_penalty};
use steerlab_nn::train::{
    AdaptConfig, AdaptMethod, Init, RunConfig, TrainConfig, TrainEvent, TrainOptions, files,
    resume_adapted, train, train_adapted,
};
use steerlab_nn::{Adam, AdamConfig, Arch, ModelConfig, NnError, SteeringBatcher, load_model};
use tch::{Device, Kind, Tensor};

/// The target side: `n` frames seeded by `seed` (70/15/15 in 0.5 s blocks), every steering
/// label `label_deg`.
fn target(path: &Path, n: usize, seed: u64, label_deg: f32) -> SteerDataset {
    TinySteer::new(n)
        .source("integration test, target side")
        .split([0.7, 0.15, 0.15], 0.5)
        .image(|i, img| img.copy_from_slice(&common::frame(seed * 1_000_003 + i as u64).0))
        .steering(|_, _| label_deg)
        .open(path)
}

fn adapted(method: AdaptMethod) -> TrainConfig {
    TrainConfig {
        batch_size: 8,
        epochs: 2,
        lr: 1e-3,
        adapt: Some(AdaptConfig::new(method)),
        ..TrainConfig::default()
    }
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn coral_and_dann_never_read_a_target_label_and_joint_does() {
    let _serial = common::serial();
    tch::set_num_threads(1);
    let (dir, source) = common::tiny(40, 1);
    let zeros = target(&dir.path().join("t0.steer"), 30, 7, 0.0);
    let thousands = target(&dir.path().join("t1000.steer"), 30, 7, 1000.0);
    assert_ne!(zeros.checksum(), thousands.checksum());
    let opts = TrainOptions::default();
    for method in [AdaptMethod::Coral, AdaptMethod::Dann, AdaptMethod::Joint] {
        let cfg = adapted(method);
        let run = |name: &str, t: &SteerDataset| {
            let out = dir.path().join(format!("{}-{name}", method.as_str()));
            train_adapted(&cfg, &source, Some(t), &out, None, &opts, &mut |_| {}).unwrap();
            out
        };
        let (a, b) = (run("0", &zeros), run("1000", &thousands));
        let same = |f: &str| read(&a.join(f)) == read(&b.join(f));
        if method.uses_target_labels() {
            assert!(
                !same(files::BEST),
                "joint training must learn from the labels"
            );
        } else {
            for f in [files::BEST, files::LAST, files::METRICS, files::ALIGN] {
                assert!(
                    same(f),
                    "{}: {f} depends on the target labels",
                    method.as_str()
                );
            }
            // The record of the run names the target file (and so differs).
            let rc = RunConfig::read(&a).unwrap();
            assert_eq!(rc.target.unwrap().checksum, zeros.checksum());
        }
    }
}

#[test]
fn adapted_runs_stopped_and_resumed_match_uninterrupted_ones() {
    let _serial = common::serial();
    tch::set_num_threads(1);
    let (dir, source) = common::tiny(40, 2);
    let tgt = target(&dir.path().join("t.steer"), 30, 9, 1.5);
    let pre = dir.path().join("pre");
    let opts = TrainOptions::default();
    let plain = TrainConfig {
        batch_size: 8,
        epochs: 1,
        lr: 1e-3,
        ..TrainConfig::default()
    };
    train(&plain, &source, &pre, None, &opts, &mut |_| {}).unwrap();
    let l2_sp = TrainConfig {
        l2: 0.5,
        l2_sp: true,
        batches_per_epoch: Some(3),
        ..plain
    };
    let cases: Vec<(&str, TrainConfig, Option<&SteerDataset>, Option<Init>)> = vec![
        ("coral", adapted(AdaptMethod::Coral), Some(&tgt), None),
        ("dann", adapted(AdaptMethod::Dann), Some(&tgt), None),
        ("joint", adapted(AdaptMethod::Joint), Some(&tgt), None),
        ("l2-sp", l2_sp, None, Some(Init::Run(pre.clone()))),
    ];
    for (name, cfg, t, init) in cases {
        let data = if cfg.l2_sp { &tgt } else { &source };
        let a = dir.path().join(format!("{name}-a"));
        train_adapted(&cfg, data, t, &a, init.clone(), &opts, &mut |_| {}).unwrap();
        // Stopped after 2 batches of epoch 1, then resumed to the end.
        let b = dir.path().join(format!("{name}-b"));
        let stop = AtomicBool::new(false);
        let with_stop = TrainOptions::default().with_stop(&stop);
        let s = train_adapted(&cfg, data, t, &b, init, &with_stop, &mut |e| {
            if matches!(e, TrainEvent::Batch { batch: 2, .. }) {
                stop.store(true, Ordering::Relaxed);
            }
        })
        .unwrap();
        assert!(s.stopped, "{name}");
        stop.store(false, Ordering::Relaxed);
        let s = resume_adapted(&b, data, t, &with_stop, &mut |_| {}).unwrap();
        assert!(!s.stopped, "{name}");
        for f in [files::BEST, files::LAST, files::METRICS] {
            assert!(
                read(&a.join(f)) == read(&b.join(f)),
                "{name}: {f} differs after resuming"
            );
        }
        // CORAL and DANN log their alignment term per epoch; the others have none.
        let aligns = matches!(name, "coral" | "dann");
        assert_eq!(a.join(files::ALIGN).exists(), aligns, "{name}");
        if aligns {
            assert!(
                read(&a.join(files::ALIGN)) == read(&b.join(files::ALIGN)),
                "{name}: align.csv differs after resuming"
            );
        }
    }
    // align.csv: one row per epoch, the source MSE equal to metrics.csv's (in the loss's
    // units), a positive CORAL term and its λ.
    let align = std::fs::read_to_string(dir.path().join("coral-a").join(files::ALIGN)).unwrap();
    let metrics = std::fs::read_to_string(dir.path().join("coral-a").join(files::METRICS)).unwrap();
    let (align, metrics): (Vec<&str>, Vec<&str>) =
        (align.lines().collect(), metrics.lines().collect());
    assert_eq!(align[0], steerlab_nn::train::ALIGN_HEADER);
    assert_eq!(align.len(), metrics.len(), "{align:?}");
    let cells: Vec<f64> = align[1].split(',').map(|c| c.parse().unwrap()).collect();
    let train_deg2: f64 = metrics[1].split(',').nth(1).unwrap().parse().unwrap();
    let scale2 = steerlab_nn::model::DEFAULT_TARGET_SCALE_DEG.powi(2);
    assert!(
        (cells[1] * scale2 - train_deg2).abs() < 1e-9 * train_deg2,
        "{cells:?} vs {train_deg2}"
    );
    assert!(cells[2] > 0.0 && cells[2].is_finite(), "{cells:?}");
    assert_eq!(cells[3], adapted(AdaptMethod::Coral).adapt.unwrap().lambda);
    // DANN's classifier is in `last` (to resume) but not in `best`, which loads as a model.
    let last =
        steerlab_nn::safetensors::SafeTensorsFile::read(dir.path().join("dann-a/last.safetensors"))
            .unwrap();
    assert!(last.tensors().keys().any(|k| k == "domain.fc1.weight"));
    let (_, meta) = load_model(dir.path().join("dann-a").join(files::BEST), Device::Cpu).unwrap();
    assert_eq!(meta.model.arch, Arch::PilotNet);
    load_model(dir.path().join("dann-a").join(files::LAST), Device::Cpu).unwrap();
    // A fixed number of batches per epoch: 3 steps per epoch whatever the data size.
    let rc = RunConfig::read(dir.path().join("l2-sp-a")).unwrap();
    assert!(rc.train.l2_sp);
    let metrics = std::fs::read_to_string(dir.path().join("l2-sp-a").join(files::METRICS)).unwrap();
    assert_eq!(metrics.lines().count(), 2, "{metrics}");
}

#[test]
fn l2_sp_step_equals_adam_on_the_loss_plus_the_autograd_penalty() {
    let _serial = common::serial();
    tch::manual_seed(3);
    let model = ModelConfig::new(Arch::PilotNet).init(Device::Cpu).unwrap();
    let start: Vec<(String, Tensor)> = model
        .named_variables()
        .into_iter()
        .map(|(n, t)| (n, t.detach().copy()))
        .collect();
    // Move away from the start so the penalty is not zero.
    tch::no_grad(|| {
        for (_, v) in model.var_store().variables() {
            let _ = v.shallow_clone().g_add_(&(v.randn_like() * 0.01));
        }
    });
    let other = ModelConfig::new(Arch::PilotNet).init(Device::Cpu).unwrap();
    tch::no_grad(|| {
        for (n, v) in other.var_store().variables() {
            v.shallow_clone().copy_(&model.var_store().variables()[&n]);
        }
    });
    let alpha = 0.3;
    let xs = Tensor::rand([4, 3, 66, 200], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
    let ys = Tensor::rand([4, 1], (Kind::Float, Device::Cpu));

    // A: the optimiser's L2-SP.
    let mut a = Adam::new(
        model.var_store(),
        AdamConfig::default().with_lr(0.01).with_l2(alpha),
    )
    .unwrap();
    a.anchor_to(&start).unwrap();
    a.zero_grad();
    model
        .forward_t(&xs, false)
        .mse_loss(&ys, tch::Reduction::Mean)
        .backward();
    a.step();

    // B: no L2 in the optimiser, the penalty in the loss through autograd.
    let mut b = Adam::new(
        other.var_store(),
        AdamConfig::default().with_lr(0.01).with_l2(0.0),
    )
    .unwrap();
    b.zero_grad();
    let regularised: std::collections::HashMap<String, Tensor> = other
        .named_variables()
        .into_iter()
        .filter(|(n, t)| steerlab_nn::optim::is_regularised(n, &t.size()))
        .collect();
    let start_map: std::collections::HashMap<String, Tensor> = start.into_iter().collect();
    let loss = other
        .forward_t(&xs, false)
        .mse_loss(&ys, tch::Reduction::Mean)
        + l2_sp_penalty(&regularised, &start_map, alpha).unwrap();
    loss.backward();
    b.step();

    let va = model.var_store().variables();
    let mut worst = 0.0f64;
    for (n, t) in other.var_store().variables() {
        let d = (&va[&n] - &t).abs().max().double_value(&[]);
        worst = worst.max(d);
    }
    assert!(worst < 1e-6, "largest difference {worst}");
}

#[test]
fn adabn_writes_the_target_statistics_into_batch_norm_and_reads_no_label() {
    let _serial = common::serial();
    let (dir, _) = common::tiny(4, 1);
    let tgt = target(&dir.path().join("t.steer"), 24, 5, 0.0);
    tch::manual_seed(1);
    let model = ModelConfig::new(Arch::ResNet18).init(Device::Cpu).unwrap();
    let idx = tgt.indices(Split::Train);
    let vars = model.var_store().variables();
    let weight_before = vars["fc.weight"].copy();
    let report = adapt_batch_norm(&model, &tgt, &idx).unwrap();
    assert_eq!(report.frames, idx.len());
    assert_eq!((report.passes, report.layers), (1, 20));
    // bn1 normalises conv1 of the frames: its running statistics are theirs.
    let b = SteeringBatcher::new(Device::Cpu)
        .batch_indices(&tgt, &idx, false)
        .unwrap();
    let conv1 = b.images.conv2d(
        &vars["conv1.weight"],
        None::<Tensor>,
        [2, 2],
        [3, 3],
        [1, 1],
        1,
    );
    let (mean, var) = batch_norm_statistics(&conv1).unwrap();
    // Differences relative to the activations' scale (their largest standard deviation and
    // variance): the means are near 0, and the two convolutions (channels-last inside the
    // model, contiguous here) sum in other orders, so float32 rounding differs by up to ~1e-5
    // of the scale (measured); the PyTorch agreement of the statistics themselves is
    // `adapt_pytorch.rs`'s.
    let sd = var.sqrt().max().double_value(&[]);
    let largest = |t: Tensor| t.abs().max().double_value(&[]);
    let (dm, dv) = (
        largest(&vars["bn1.running_mean"] - &mean) / sd,
        largest(&vars["bn1.running_var"] - &var) / (sd * sd),
    );
    assert!(
        dm < 1e-4 && dv < 1e-4,
        "relative differences: mean {dm:e}, variance {dv:e}; mean {:?} vs {:?}",
        vars["bn1.running_mean"].narrow(0, 0, 3),
        mean.narrow(0, 0, 3)
    );
    assert!(
        vars["fc.weight"].equal(&weight_before),
        "AdaBN changes no weight"
    );

    // AdaBN never reads a label: the same frames labelled 1000° give the same model, every
    // tensor bit for bit.
    let thousands = target(&dir.path().join("t1000.steer"), 24, 5, 1000.0);
    assert_ne!(tgt.checksum(), thousands.checksum());
    tch::manual_seed(1);
    let other = ModelConfig::new(Arch::ResNet18).init(Device::Cpu).unwrap();
    adapt_batch_norm(&other, &thousands, &thousands.indices(Split::Train)).unwrap();
    let other_vars = other.var_store().variables();
    assert_eq!(other_vars.len(), vars.len());
    for (name, t) in &vars {
        assert!(
            t.equal(&other_vars[name]),
            "{name} depends on the target labels"
        );
    }

    // PilotNet has no batch norm: a clear error, not a silent no-op.
    let pilot = ModelConfig::new(Arch::PilotNet).init(Device::Cpu).unwrap();
    let e = adapt_batch_norm(&pilot, &tgt, &idx)
        .unwrap_err()
        .to_string();
    assert!(e.contains("PilotNet has no batch-norm"), "{e}");
}

/// `n` frames seeded by `seed` in an unlabelled `.steer` file (a recording without a steering
/// log: its header says so, every angle is 0).
fn unlabelled(path: &Path, n: usize, seed: u64) -> SteerDataset {
    let mut meta = steerlab_data::DatasetMeta::yuv(Default::default(), "unlabelled test video");
    meta.labelled = false;
    meta.split = steerlab_data::SplitOptions {
        fractions: [0.7, 0.15, 0.15],
        block_s: 0.5,
    };
    let mut w = steerlab_data::SteerWriter::create(path, meta).unwrap();
    for i in 0..n {
        let rec = steerlab_data::FrameRecord {
            steering_deg: 0.0,
            timestamp_s: i as f64 * 0.1,
            sequence_id: 0,
            speed_mps: None,
            lanes: None,
        };
        w.push(&common::frame(seed * 1_000_003 + i as u64).0, &rec)
            .unwrap();
    }
    w.finish().unwrap();
    SteerDataset::open(path).unwrap()
}

#[test]
fn unlabelled_recordings_serve_only_the_unsupervised_methods() {
    let _serial = common::serial();
    let (dir, source) = common::tiny(40, 5);
    let video = unlabelled(&dir.path().join("video.steer"), 30, 6);
    assert!(!video.is_labelled());
    let opts = TrainOptions::default();
    let mut cfg = adapted(AdaptMethod::Coral);
    cfg.epochs = 1;
    train_adapted(
        &cfg,
        &source,
        Some(&video),
        dir.path().join("coral"),
        None,
        &opts,
        &mut |_| {},
    )
    .unwrap();
    let joint = TrainConfig {
        adapt: Some(AdaptConfig::new(AdaptMethod::Joint)),
        ..cfg
    };
    let e = train_adapted(
        &joint,
        &source,
        Some(&video),
        dir.path().join("joint"),
        None,
        &opts,
        &mut |_| {},
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("video.steer") && e.contains("no steering labels") && e.contains("joint"),
        "{e}"
    );
    let plain = TrainConfig { adapt: None, ..cfg };
    let e = train(
        &plain,
        &video,
        dir.path().join("plain"),
        None,
        &opts,
        &mut |_| {},
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("video.steer") && e.contains("no steering labels"),
        "{e}"
    );
}

#[test]
fn bad_adaptation_settings_are_refused_with_the_key() {
    let (dir, source) = common::tiny(40, 3);
    let tgt = target(&dir.path().join("t.steer"), 20, 4, 0.0);
    let opts = TrainOptions::default();
    let err = |cfg: &TrainConfig, t: Option<&SteerDataset>, init: Option<Init>, name: &str| {
        train_adapted(
            cfg,
            &source,
            t,
            dir.path().join(name),
            init,
            &opts,
            &mut |_| {},
        )
        .unwrap_err()
    };
    for (lambda, name) in [(-1.0, "neg"), (f64::NAN, "nan"), (f64::INFINITY, "inf")] {
        let mut cfg = adapted(AdaptMethod::Coral);
        cfg.adapt.as_mut().unwrap().lambda = lambda;
        match err(&cfg, Some(&tgt), None, name) {
            NnError::InvalidConfig { key, .. } => assert_eq!(key, "adapt.lambda"),
            e => panic!("{e}"),
        }
    }
    let e = err(&adapted(AdaptMethod::Dann), None, None, "none").to_string();
    assert!(e.contains("dann") && e.contains("target dataset"), "{e}");
    let plain = TrainConfig {
        batch_size: 8,
        epochs: 1,
        ..TrainConfig::default()
    };
    let e = err(&plain, Some(&tgt), None, "extra").to_string();
    assert!(e.contains("t.steer"), "{e}");
    let l2_sp = TrainConfig {
        l2_sp: true,
        ..plain
    };
    let e = err(&l2_sp, None, None, "nosp").to_string();
    assert!(e.contains("L2-SP") && e.contains("init"), "{e}");
    let mut share = adapted(AdaptMethod::Joint);
    share.adapt.as_mut().unwrap().target_share = 1.0;
    match err(&share, Some(&tgt), None, "share") {
        NnError::InvalidConfig { key, .. } => assert_eq!(key, "adapt.target_share"),
        e => panic!("{e}"),
    }
}
