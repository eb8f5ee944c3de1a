//! Saliency end to end: IG completeness (a linear function exactly, random PilotNets at 300
//! steps within 1 %), dataset frames, and `.npy` files.

mod common;

use steerlab_data::Split;
use steerlab_nn::model::{Activation, ModelConfig, PilotNetConfig};
use steerlab_nn::saliency::npy::read_npy;
use steerlab_nn::saliency::{
    Baseline, BaselineOf, IgOptions, Integration, Method, SaliencyConfig, explain_frames,
    integrated_gradients, sample_indices, write_attributions_npy, write_map_npy,
};
use tch::{Device, Kind, Tensor};

/// `f(z) = Σ w ⊙ z + b` over PilotNet-shaped inputs: `[B, 3, 66, 200] → [B]`.
fn linear(w: &Tensor, b: f64) -> impl Fn(&Tensor) -> Tensor + '_ {
    move |z: &Tensor| {
        (z * w)
            .flatten(1, -1)
            .sum_dim_intlist(1, false, Kind::Float)
            + b
    }
}

fn dataset_inputs(ds: &steerlab_data::SteerDataset, frames: &[usize]) -> Tensor {
    steerlab_nn::SteeringBatcher::new(Device::Cpu)
        .batch_indices(ds, frames, false)
        .unwrap()
        .images
}

#[test]
fn completeness_is_exact_for_a_pilotnet_shaped_linear_function() {
    let (_dir, ds) = common::tiny(12, 3);
    let xs = dataset_inputs(&ds, &[0, 5, 11]);
    for seed in 0..3 {
        // Weights of mixed sign from a formula, not from libtorch's global generator: the other
        // tests of this binary draw from that generator on their own threads.
        let w = (Tensor::arange(3 * 66 * 200, (Kind::Float, Device::Cpu))
            * (0.7311 * (seed + 1) as f64))
            .sin()
            .reshape([1, 3, 66, 200])
            * 0.01;
        for baseline in Baseline::ALL {
            let x0 = baseline.of(&xs, 5.0).unwrap();
            for (integration, steps) in [
                (Integration::GaussLegendre, 50),
                (Integration::RiemannMiddle, 50),
                (Integration::GaussLegendre, 3),
            ] {
                let opts = IgOptions {
                    steps,
                    integration,
                    batch: 32,
                };
                let out = integrated_gradients(linear(&w, -0.4), &xs, &x0, &opts).unwrap();
                // The attributions of a linear function are (x − x′) ⊙ w.
                let want = (&xs - &x0) * &w;
                // δ is float32 rounding only, so it is bounded against the terms' scale
                // Σ|w ⊙ (x − x′)|: `f(x) − f(x′)` itself can cancel to near zero (a blur
                // baseline), which makes `delta_rel` ill-conditioned.
                let scale = Vec::<f64>::try_from(
                    want.abs()
                        .to_kind(Kind::Double)
                        .flatten(1, -1)
                        .sum_dim_intlist(1, false, Kind::Double),
                )
                .unwrap();
                for (i, (d, s)) in out.completeness.delta.iter().zip(&scale).enumerate() {
                    assert!(
                        d.abs() <= 1e-5 * s,
                        "{baseline} {integration} image {i}: |δ| = {d:e} against Σ|terms| = {s:e}"
                    );
                }
                assert!(out.attributions.allclose(&want, 1e-4, 1e-6, false));
            }
        }
    }
}

#[test]
fn completeness_of_random_pilotnets_at_300_steps_is_within_one_percent() {
    let (_dir, ds) = common::tiny(40, 8);
    let (frames, clamped) = sample_indices(&ds.indices(Split::Test), 2, 1);
    assert!(!clamped && frames.len() == 2);
    for (seed, activation) in [(1, Activation::Elu), (2, Activation::Relu)] {
        tch::manual_seed(seed);
        let model = ModelConfig::default()
            .with_pilotnet(PilotNetConfig::default().with_activation(activation))
            .init(Device::Cpu)
            .unwrap();
        let cfg = SaliencyConfig {
            steps: 300,
            batch: 150,
            ..SaliencyConfig::default()
        };
        let e = explain_frames(&model, &ds, &frames, &cfg).unwrap();
        assert_eq!(e.frames, frames);
        let c = e.completeness.as_ref().unwrap();
        for (i, r) in c.delta_rel.iter().enumerate() {
            let r = r.expect("f(x) ≠ f(x′)");
            assert!(
                r < 0.01,
                "{activation} frame {}: |δ| / |f(x) − f(x′)| = {r} (δ = {} deg, f(x) = {}, f(x′) = {})",
                frames[i],
                c.delta[i],
                e.f_x[i],
                c.f_baseline[i]
            );
        }
    }
}

#[test]
fn ig_of_a_function_of_the_y_plane_gives_chroma_nothing() {
    // steering = contrast of the Y plane's halves (the fixture's own rule), in degrees.
    let (_dir, ds) = common::tiny(6, 4);
    let xs = dataset_inputs(&ds, &[0, 1, 2]);
    let half = (common::W / 2) as i64;
    let f = |z: &Tensor| {
        let y = z.narrow(1, 0, 1);
        let l = y
            .narrow(3, 0, half)
            .mean_dim(&[1i64, 2, 3][..], false, Kind::Float);
        let r = y
            .narrow(3, half, half)
            .mean_dim(&[1i64, 2, 3][..], false, Kind::Float);
        (l - r) * 20.0
    };
    let x0 = Baseline::Black.of(&xs, 5.0).unwrap();
    let out = integrated_gradients(f, &xs, &x0, &IgOptions::default()).unwrap();
    let chroma = out
        .attributions
        .narrow(1, 1, 2)
        .abs()
        .max()
        .double_value(&[]);
    assert_eq!(chroma, 0.0);
    // Left half pixels push left (positive), right half pixels right (negative).
    let y = out.attributions.narrow(1, 0, 1);
    assert!(y.narrow(3, 0, half).min().double_value(&[]) >= 0.0);
    assert!(y.narrow(3, half, half).max().double_value(&[]) <= 0.0);
    assert!(out.completeness.max_delta_rel().unwrap() < 1e-4);
}

#[test]
fn attributions_maps_and_the_mean_map_are_written_as_npy() {
    let (dir, ds) = common::tiny(8, 5);
    tch::manual_seed(0);
    let model = ModelConfig::default().init(Device::Cpu).unwrap();
    let cfg = SaliencyConfig {
        steps: 10,
        ..SaliencyConfig::default()
    };
    let e = explain_frames(&model, &ds, &[2, 6], &cfg).unwrap();
    let attr = e.attributions.as_ref().unwrap().get(1);
    let a_path = dir.path().join("frame6_attr.npy");
    write_attributions_npy(&a_path, &attr).unwrap();
    let (shape, values) = read_npy(&a_path).unwrap();
    assert_eq!(shape, [3, 66, 200]);
    assert_eq!(values, Vec::<f32>::try_from(attr.flatten(0, -1)).unwrap());
    let mean = e.mean_map().unwrap();
    let m_path = dir.path().join("mean.npy");
    write_map_npy(&m_path, &mean).unwrap();
    let (shape, values) = read_npy(&m_path).unwrap();
    assert_eq!(shape, [66, 200]);
    let total: f64 = values.iter().map(|&v| v as f64).sum();
    assert!((total - 1.0).abs() < 1e-4, "{total}");
    // The mean map is the mean of the two maps.
    let want = (e.maps.get(0) + e.maps.get(1)) / 2.0;
    assert!(mean.allclose(&want, 1e-6, 1e-9, false));
    assert_eq!(e.map(0).unwrap().len(), 66 * 200);
    assert!(
        write_map_npy(&m_path, &attr).is_err(),
        "a [3, 66, 200] map is refused"
    );
    // VisualBackProp maps too.
    let vbp = explain_frames(
        &model,
        &ds,
        &[2],
        &SaliencyConfig::new(Method::VisualBackProp),
    )
    .unwrap();
    write_map_npy(&m_path, &vbp.maps.get(0)).unwrap();
    assert_eq!(read_npy(&m_path).unwrap().0, [66, 200]);
}
