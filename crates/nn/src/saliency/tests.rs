//! Unit tests of the saliency front end ([`super::explain`] and friends).

use super::*;
use crate::model::{Activation, Arch, ModelConfig, PilotNetConfig};
use crate::test_util::tiny_dataset;

fn pilotnet(seed: i64) -> SteeringModel {
    tch::manual_seed(seed);
    ModelConfig::default().init(Device::Cpu).unwrap()
}

/// `n` frames of uniform random bytes from `seed`, drawn without libtorch's global generator:
/// the tests of this binary run in parallel threads and reseed that generator, so two calls
/// of `images(n, seed)` in one test must not depend on it (they did, and came out different
/// under load).
fn images(n: i64, seed: i64) -> Tensor {
    let mut state = seed as u64;
    let bytes: Vec<u8> = (0..n * 3 * 66 * 200)
        .map(|_| {
            // splitmix64
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            (z ^ (z >> 31)) as u8
        })
        .collect();
    Tensor::from_slice(&bytes).view([n, 3, 66, 200])
}

fn sums(maps: &Tensor) -> Vec<f64> {
    let n = maps.size()[0];
    Vec::<f64>::try_from(maps.to_kind(Kind::Double).view([n, -1]).sum_dim_intlist(
        1,
        false,
        Kind::Double,
    ))
    .unwrap()
}

#[test]
fn config_defaults_are_documented_values_and_round_trip() {
    let c = SaliencyConfig::default();
    assert_eq!(c.method, Method::IntegratedGradients);
    assert_eq!((c.steps, c.batch, c.smoothgrad_samples), (50, 50, 25));
    assert_eq!(c.integration, Integration::GaussLegendre);
    assert_eq!(c.baseline, Baseline::Black);
    assert_eq!((c.blur_sigma_px, c.smoothgrad_stdev), (5.0, 0.15));
    c.validate().unwrap();
    let toml = toml::to_string(&c).unwrap();
    assert!(
        toml.contains("method = \"ig\"") && toml.contains("\"gauss-legendre\""),
        "{toml}"
    );
    assert_eq!(toml::from_str::<SaliencyConfig>(&toml).unwrap(), c);
    let partial: SaliencyConfig = toml::from_str("method = \"smoothgrad\"\nsteps = 8").unwrap();
    assert_eq!(partial.method, Method::SmoothGrad);
    assert_eq!(partial.steps, 8);
    let e = toml::from_str::<SaliencyConfig>("stepz = 8")
        .unwrap_err()
        .to_string();
    assert!(e.contains("stepz"), "{e}");
    for bad in [
        SaliencyConfig { steps: 0, ..c },
        SaliencyConfig { batch: 0, ..c },
        SaliencyConfig {
            steps: 1,
            integration: Integration::RiemannTrapezoid,
            ..c
        },
        SaliencyConfig {
            blur_sigma_px: -1.0,
            ..c
        },
        SaliencyConfig {
            smoothgrad_samples: 0,
            ..c
        },
        SaliencyConfig {
            smoothgrad_stdev: f64::INFINITY,
            ..c
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?}");
    }
}

#[test]
fn method_names_round_trip() {
    for m in Method::ALL {
        assert_eq!(m.as_str().parse::<Method>().unwrap(), m);
        assert_eq!(serde_json::to_string(&m).unwrap(), format!("\"{m}\""));
    }
    assert_eq!(
        "integrated_gradients".parse::<Method>().unwrap(),
        Method::IntegratedGradients
    );
    let e = "gradcam".parse::<Method>().unwrap_err().to_string();
    assert!(e.contains("gradcam") && e.contains("visualbackprop"), "{e}");
}

#[test]
fn ig_maps_sum_to_one_and_satisfy_completeness_without_touching_weights() {
    let model = pilotnet(11);
    let cfg = SaliencyConfig {
        steps: 300,
        batch: 128,
        ..SaliencyConfig::default()
    };
    let e = explain(&model, &images(2, 5), &cfg).unwrap();
    assert_eq!(e.method, Method::IntegratedGradients);
    assert_eq!(e.frames, [0, 1]);
    assert_eq!(e.attributions.as_ref().unwrap().size(), [2, 3, 66, 200]);
    assert_eq!(e.maps.size(), [2, 66, 200]);
    assert!(e.zero_maps.is_empty());
    for s in sums(&e.maps) {
        assert!((s - 1.0).abs() < 1e-5, "{s}");
    }
    // f(x) is the prediction in degrees.
    let xs = normalize_batch(&images(2, 5));
    let pred = Vec::<f64>::try_from(
        model
            .predict_deg(&xs)
            .unwrap()
            .view([-1])
            .to_kind(Kind::Double),
    )
    .unwrap();
    for (a, b) in e.f_x.iter().zip(&pred) {
        assert!((a - b).abs() < 1e-4, "{a} vs {b}");
    }
    let c = e.completeness.as_ref().unwrap();
    for (i, r) in c.delta_rel.iter().enumerate() {
        let r = r.unwrap();
        assert!(r < 0.01, "image {i}: relative gap {r} (δ {})", c.delta[i]);
    }
    let s = e.summary();
    assert_eq!(s.images, 2);
    assert!(s.mean_delta_rel.unwrap() < 0.01);
    assert!(s.mean_abs_delta_deg.is_some());
    // No variable received a gradient.
    for (name, v) in model.named_variables() {
        assert!(!v.grad().defined(), "{name} has a gradient");
    }
}

#[test]
fn batching_does_not_change_the_attributions() {
    let model = pilotnet(2);
    let imgs = images(3, 9);
    let cfg = SaliencyConfig {
        steps: 6,
        ..SaliencyConfig::default()
    };
    let a = explain(&model, &imgs, &SaliencyConfig { batch: 4, ..cfg }).unwrap();
    let b = explain(&model, &imgs, &SaliencyConfig { batch: 18, ..cfg }).unwrap();
    let (a, b) = (a.attributions.unwrap(), b.attributions.unwrap());
    assert!(a.allclose(&b, 1e-4, 1e-6, false));
}

#[test]
fn every_method_and_baseline_gives_normalised_maps() {
    let model = ModelConfig::default()
        .with_pilotnet(PilotNetConfig::default().with_activation(Activation::Relu))
        .init(Device::Cpu)
        .unwrap();
    let imgs = images(2, 3);
    for method in Method::ALL {
        let cfg = SaliencyConfig {
            method,
            steps: 8,
            smoothgrad_samples: 3,
            ..SaliencyConfig::default()
        };
        let e = explain(&model, &imgs, &cfg).unwrap();
        assert_eq!(e.maps.size(), [2, 66, 200], "{method}");
        assert_eq!(e.attributions.is_some(), method.has_attributions());
        assert_eq!(
            e.completeness.is_some(),
            method == Method::IntegratedGradients
        );
        assert_eq!(e.f_x.len(), 2);
        for s in sums(&e.maps) {
            assert!((s - 1.0).abs() < 1e-5, "{method}: {s}");
        }
        let v = e.map(1).unwrap();
        assert_eq!(v.len(), 66 * 200);
        assert!(v.iter().all(|&p| p >= 0.0));
        assert!(e.map(2).is_err());
    }
    for baseline in Baseline::ALL {
        let cfg = SaliencyConfig {
            baseline,
            steps: 4,
            ..SaliencyConfig::default()
        };
        let e = explain(&model, &imgs, &cfg).unwrap();
        let c = e.completeness.unwrap();
        assert!(c.f_baseline.iter().all(|f| f.is_finite()), "{baseline}");
    }
}

#[test]
fn visualbackprop_refuses_resnet() {
    tch::manual_seed(0);
    let resnet = ModelConfig::new(Arch::ResNet18).init(Device::Cpu).unwrap();
    let cfg = SaliencyConfig::new(Method::VisualBackProp);
    let e = explain(&resnet, &images(1, 0), &cfg)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("visualbackprop") && e.contains("resnet18"),
        "{e}"
    );
}

#[test]
fn bad_images_are_refused() {
    let model = pilotnet(0);
    let cfg = SaliencyConfig::default();
    let float = Tensor::zeros([1, 3, 66, 200], (Kind::Float, Device::Cpu));
    assert!(explain(&model, &float, &cfg).is_err(), "float input");
    let small = Tensor::zeros([1, 3, 64, 200], (Kind::Uint8, Device::Cpu));
    let e = explain(&model, &small, &cfg).unwrap_err().to_string();
    assert!(e.contains("[1, 3, 64, 200]"), "{e}");
    let empty = Tensor::zeros([0, 3, 66, 200], (Kind::Uint8, Device::Cpu));
    assert!(explain(&model, &empty, &cfg).is_err());
}

#[test]
fn explain_frames_names_frames_and_keys_smoothgrad_noise_by_frame() {
    let (_dir, ds) = tiny_dataset(5);
    let model = pilotnet(4);
    let cfg = SaliencyConfig {
        method: Method::SmoothGrad,
        smoothgrad_samples: 2,
        ..SaliencyConfig::default()
    };
    let both = explain_frames(&model, &ds, &[4, 1], &cfg).unwrap();
    assert_eq!(both.frames, [4, 1]);
    let one = explain_frames(&model, &ds, &[1], &cfg).unwrap();
    let a = both.attributions.unwrap().get(1);
    assert!(a.allclose(&one.attributions.unwrap().get(0), 1e-5, 1e-7, false));
    let e = explain_frames(&model, &ds, &[1, 5], &cfg)
        .unwrap_err()
        .to_string();
    assert!(e.contains("index 5") && e.contains("5 frames"), "{e}");
    assert!(explain_frames(&model, &ds, &[], &cfg).is_err());
}

#[test]
fn non_finite_gradients_name_the_dataset_frame() {
    let (_dir, ds) = tiny_dataset(4);
    let mut model = pilotnet(1);
    tch::no_grad(|| {
        let vars = model.var_store_mut().variables();
        let _ = vars["conv1.weight"]
            .get(0)
            .get(0)
            .get(0)
            .get(0)
            .fill_(f64::NAN);
    });
    let e = explain_frames(&model, &ds, &[3], &SaliencyConfig::default()).unwrap_err();
    assert!(
        matches!(&e, NnError::NonFiniteAttribution { image: 3, method, .. } if method == "ig"),
        "{e}"
    );
}

#[test]
fn constant_models_give_flagged_zero_maps_and_no_mean_map() {
    let model = pilotnet(6);
    tch::no_grad(|| {
        let mut vars = model.var_store().variables();
        let _ = vars.get_mut("fc4.weight").unwrap().zero_();
    });
    let e = explain(
        &model,
        &images(2, 1),
        &SaliencyConfig::new(Method::Gradient),
    )
    .unwrap();
    assert_eq!(e.zero_maps, [0, 1]);
    assert_eq!(e.saliency_mass, [0.0, 0.0]);
    assert!(sums(&e.maps).iter().all(|&s| s == 0.0));
    assert!(matches!(
        e.mean_map(),
        Err(NnError::NoSaliency { count: 2 })
    ));
}

#[test]
fn mean_map_weighs_images_equally_and_skips_zero_maps() {
    let raw = Tensor::zeros([3, 2, 2], (Kind::Float, Device::Cpu));
    let _ = raw.get(0).get(0).get(0).fill_(10.0); // mass 10 in one pixel
    let _ = raw.get(1).get(1).get(1).fill_(0.5); // mass 0.5 in another
    let (maps, mass, zero) = normalize_maps(&raw).unwrap();
    assert_eq!(mass, [10.0, 0.5, 0.0]);
    assert_eq!(zero, [2]);
    let mean = map_values(&mean_map(&maps).unwrap()).unwrap();
    assert_eq!(mean, [0.5, 0.0, 0.0, 0.5]);
    let negative = Tensor::from_slice(&[-1.0f32, 2.0]).view([1, 1, 2]);
    assert!(normalize_maps(&negative).is_err());
    assert!(mean_map(&Tensor::zeros([4], (Kind::Float, Device::Cpu))).is_err());
}

#[test]
fn sample_indices_is_a_seeded_subset() {
    let split: Vec<usize> = (100..200).collect();
    let (a, clamped) = sample_indices(&split, 10, 42);
    assert!(!clamped);
    assert_eq!(a.len(), 10);
    assert!(
        a.windows(2).all(|w| w[0] < w[1]),
        "sorted and distinct: {a:?}"
    );
    assert!(a.iter().all(|i| split.contains(i)));
    assert_eq!(sample_indices(&split, 10, 42).0, a);
    assert_ne!(sample_indices(&split, 10, 43).0, a);
    let (all, clamped) = sample_indices(&[5, 3, 9], 10, 0);
    assert_eq!((all, clamped), (vec![3, 5, 9], true));
    let (exact, clamped) = sample_indices(&[5, 3, 9], 3, 0);
    assert_eq!((exact, clamped), (vec![3, 5, 9], false));
    assert_eq!(sample_indices(&split, 0, 0), (vec![], false));
    // Every element is reachable.
    let mut seen = [false; 100];
    for seed in 0..200 {
        for i in sample_indices(&split, 3, seed).0 {
            seen[i - 100] = true;
        }
    }
    assert!(seen.iter().all(|&s| s));
}
