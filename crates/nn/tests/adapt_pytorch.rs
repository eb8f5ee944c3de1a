//! `steerlab_nn::adapt` against PyTorch 2.15: the Rust test writes seeded inputs to a
//! safetensors file, `tests/pytorch/adapt_reference.py` computes every quantity with torch
//! (autograd for the gradients, `nn.BatchNorm*d(momentum=None)` for the AdaBN statistics), and
//! each Rust value must be within 1e-5 × max(1, largest |reference value|) of torch's.
//!
//! Needs a Python with torch: `python` on PATH, else `$STEERLAB_TORCH_ENV/bin/python`
//! (`. scripts/env.sh` provides both). Without one the test fails, it never skips.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::process::Command;

use steerlab_nn::adapt::{
    DomainClassifier, batch_norm_statistics, coral_loss, domain_loss, grad_reverse, l2_sp_penalty,
};
use steerlab_nn::safetensors::{SafeTensorsFile, write_atomic};
use tch::{Device, Kind, Tensor, nn};

/// PilotNet's flattened convolutional features.
const D: i64 = 1152;
const TOLERANCE: f64 = 1e-5;

/// A Python that imports torch, or a failure that says how to get one.
fn python_with_torch() -> PathBuf {
    let mut candidates = vec![PathBuf::from("python")];
    if let Some(env) = std::env::var_os("STEERLAB_TORCH_ENV") {
        candidates.push(Path::new(&env).join("bin").join("python"));
    }
    for py in &candidates {
        let ok = Command::new(py)
            .args(["-c", "import torch"])
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false);
        if ok {
            return py.clone();
        }
    }
    panic!(
        "no Python that imports torch (tried {candidates:?}): run `. scripts/env.sh` in the \
         repository root first, it puts the torch 2.15 environment on PATH"
    );
}

fn grad(t: &Tensor) -> Tensor {
    t.grad().detach().copy()
}

/// Largest |a − b| / max(1, max |b|), as f64.
fn relative_difference(ours: &Tensor, reference: &Tensor) -> f64 {
    let a = ours.detach().to_kind(Kind::Double).reshape([-1]);
    let b = reference.to_kind(Kind::Double).reshape([-1]);
    assert_eq!(a.size(), b.size());
    let scale = b.abs().max().double_value(&[]).max(1.0);
    (a - b).abs().max().double_value(&[]) / scale
}

#[test]
fn adapt_matches_pytorch() {
    let python = python_with_torch();
    tch::manual_seed(20_161_016);
    let f64_opts = (Kind::Double, Device::Cpu);
    let f32_opts = (Kind::Float, Device::Cpu);
    let mut inputs: Vec<(String, Tensor)> = Vec::new();
    let mut ours: BTreeMap<String, Tensor> = BTreeMap::new();
    let mut put = |name: &str, t: &Tensor| inputs.push((name.into(), t.detach().copy()));

    // Deep CORAL: f64 with 32 + 32 rows, f32 with 32 + 20 rows; the target domain shifted,
    // rescaled and correlated so the covariances differ.
    for (case, opts, n_t) in [("coral64", f64_opts, 32), ("coral32", f32_opts, 20)] {
        let s = Tensor::randn([32, D], opts).set_requires_grad(true);
        let mix = Tensor::randn([D, D], opts) * 0.05;
        let t = (Tensor::randn([n_t, D], opts).mm(&mix) * 1.5 + 0.3).set_requires_grad(true);
        put(&format!("{case}.source"), &s);
        put(&format!("{case}.target"), &t);
        let loss = coral_loss(&s, &t).unwrap();
        loss.backward();
        ours.insert(format!("{case}.loss"), loss.reshape([1]));
        ours.insert(format!("{case}.grad_source"), grad(&s));
        ours.insert(format!("{case}.grad_target"), grad(&t));
    }

    // Gradient reversal, λ = 0.7 (a mid-training dann_lambda), with a non-uniform upstream
    // gradient.
    let lambda = 0.7;
    let x = Tensor::randn([32, D], f64_opts).set_requires_grad(true);
    let upstream = Tensor::randn([32, D], f64_opts);
    put("grl.x", &x);
    put("grl.upstream", &upstream);
    put("grl.lambda", &Tensor::from_slice(&[lambda]));
    let y = grad_reverse(&x, lambda).unwrap();
    assert!(
        y.equal(&x.detach()),
        "grad_reverse forward is not exactly the identity"
    );
    (&y * &upstream).sum(None::<Kind>).backward();
    ours.insert("grl.forward".into(), y.detach());
    ours.insert("grl.grad".into(), grad(&x));

    // Domain classifier on 32 + 32 rows of PilotNet features, and the domain loss of its
    // logits (the gradient taken with respect to the logits themselves).
    let vs = nn::VarStore::new(Device::Cpu);
    let clf = DomainClassifier::new(&vs.root(), D, DomainClassifier::DEFAULT_HIDDEN).unwrap();
    for (name, t) in vs.variables() {
        put(&format!("clf.{name}"), &t);
    }
    let fs = Tensor::randn([32, D], f32_opts);
    let ft = Tensor::randn([32, D], f32_opts) * 0.8 + 0.2;
    put("domain.features_source", &fs);
    put("domain.features_target", &ft);
    let ls = clf.logits(&fs).unwrap();
    let lt = clf.logits(&ft).unwrap();
    ours.insert("domain.logits_source".into(), ls.detach());
    ours.insert("domain.logits_target".into(), lt.detach());
    // Logits from the classifier are near 0; spread them so both tails of BCE are exercised.
    let ls = (ls.detach() * 20.0 + 1.0).set_requires_grad(true);
    let lt = (lt.detach() * 20.0 - 1.0).set_requires_grad(true);
    put("domain.logits_source_in", &ls);
    put("domain.logits_target_in", &lt);
    let loss = domain_loss(&ls, &lt).unwrap();
    loss.backward();
    ours.insert("domain.loss".into(), loss.reshape([1]));
    ours.insert("domain.grad_source".into(), grad(&ls));
    ours.insert("domain.grad_target".into(), grad(&lt));

    // L2-SP over the classifier's VarStore, from a perturbed starting point.
    let alpha = 0.01;
    let current = vs.variables();
    let start: HashMap<String, Tensor> = current
        .iter()
        .map(|(k, v)| (k.clone(), v.detach() + v.randn_like() * 0.05))
        .collect();
    for (name, t) in &current {
        put(&format!("l2sp.cur.{name}"), t);
        put(&format!("l2sp.start.{name}"), &start[name]);
    }
    put("l2sp.alpha", &Tensor::from_slice(&[alpha]));
    let penalty = l2_sp_penalty(&current, &start, alpha).unwrap();
    penalty.backward();
    ours.insert("l2sp.penalty".into(), penalty.reshape([1]));
    for (name, t) in &current {
        ours.insert(format!("l2sp.grad.{name}"), grad(t));
    }

    // AdaBN statistics: an NCHW batch shaped like a ResNet-18 layer2 output of a 66×200
    // frame, in f32, and an NC batch in f64.
    let xb2 = Tensor::randn([32, 128, 9, 25], f32_opts) * 2.0 + 0.5;
    let xb1 = Tensor::randn([32, 100], f64_opts) * 3.0 - 1.0;
    for (case, xb) in [("bn2d", &xb2), ("bn1d", &xb1)] {
        put(&format!("{case}.x"), xb);
        let (mean, var) = batch_norm_statistics(xb).unwrap();
        ours.insert(format!("{case}.mean"), mean);
        ours.insert(format!("{case}.var"), var);
    }

    let dir = tempfile::tempdir().unwrap();
    write_atomic(
        dir.path().join("inputs.safetensors"),
        &inputs,
        &BTreeMap::new(),
    )
    .unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/pytorch/adapt_reference.py");
    let run = Command::new(&python)
        .arg(&script)
        .arg(dir.path())
        .output()
        .unwrap_or_else(|e| panic!("running {} {}: {e}", python.display(), script.display()));
    assert!(
        run.status.success(),
        "{} failed ({}):\n{}{}",
        script.display(),
        run.status,
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    eprint!("{}", String::from_utf8_lossy(&run.stdout));
    let reference = SafeTensorsFile::read(dir.path().join("reference.safetensors")).unwrap();
    let missing: Vec<&String> = ours
        .keys()
        .filter(|k| reference.info(k).is_none())
        .collect();
    assert!(missing.is_empty(), "no reference for {missing:?}");
    assert_eq!(
        reference.tensors().len(),
        ours.len(),
        "reference has extra tensors"
    );

    let mut failures = Vec::new();
    eprintln!("largest relative difference vs PyTorch (tolerance {TOLERANCE:e}):");
    for (name, t) in &ours {
        let r = reference.tensor(name).unwrap();
        assert_eq!(t.kind(), r.kind(), "{name}: kind");
        let rel = relative_difference(t, &r);
        eprintln!("  {name:<32} {rel:.3e}  ({:?}, {:?})", t.kind(), t.size());
        if rel.is_nan() || rel > TOLERANCE {
            failures.push(format!("{name}: {rel:e}"));
        }
    }
    assert!(failures.is_empty(), "beyond tolerance: {failures:?}");
}
