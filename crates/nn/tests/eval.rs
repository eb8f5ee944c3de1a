//! Evaluation of a model on a split: report, predictions, files, collapsed models, bad input.

mod common;

use steerlab_data::Split;
use steerlab_nn::eval::{EvalReport, evaluate, metrics};
use steerlab_nn::{ModelConfig, NnError, SteeringBatcher};
use tch::Device;

#[test]
fn evaluate_reports_metrics_and_predictions_of_every_test_frame() {
    let (dir, ds) = common::tiny(40, 11);
    tch::manual_seed(5);
    let model = ModelConfig::default().init(Device::Cpu).unwrap();
    let test = ds.indices(Split::Test);
    assert!(!test.is_empty());
    let r = evaluate(&model, &ds, Split::Test, 3).unwrap();
    assert_eq!(r.count, test.len());
    assert_eq!(r.split, Split::Test);
    assert_eq!(r.data_checksum, ds.checksum());
    let idx: Vec<usize> = r.predictions.iter().map(|p| p.index).collect();
    assert_eq!(idx, test);
    // Each prediction is the model's angle for that frame; truth and time come from the file.
    let one = SteeringBatcher::new(Device::Cpu)
        .batch_indices(&ds, &test[..1], false)
        .unwrap();
    let p0 = model
        .predict_deg(&one.images)
        .unwrap()
        .double_value(&[0, 0]);
    assert!((r.predictions[0].pred_deg as f64 - p0).abs() < 1e-4);
    assert_eq!(r.predictions[0].truth_deg, ds.steering_deg()[test[0]]);
    assert_eq!(r.predictions[0].timestamp_s, ds.timestamps_s()[test[0]]);
    // The summary is `metrics` of the predictions; the batch size does not matter.
    let m = r.metrics();
    assert_eq!(
        (m.mse_deg2, m.slope, m.pearson_r),
        (r.mse_deg2, r.slope, r.pearson_r)
    );
    let truth: Vec<f64> = r.predictions.iter().map(|p| p.truth_deg as f64).collect();
    let pred: Vec<f64> = r.predictions.iter().map(|p| p.pred_deg as f64).collect();
    assert_eq!(metrics(&truth, &pred), m);
    let r100 = evaluate(&model, &ds, Split::Test, 100).unwrap();
    assert!((r100.mse_deg2 - r.mse_deg2).abs() < 1e-6 * r.mse_deg2.max(1.0));
    assert!((r.rmse_deg - r.mse_deg2.sqrt()).abs() < 1e-12);

    // Files.
    let json = dir.path().join("eval.json");
    r.write_json(&json).unwrap();
    let back: EvalReport = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(back.count, r.count);
    assert_eq!(back.mse_deg2, r.mse_deg2);
    assert!(
        back.predictions.is_empty(),
        "predictions are not in eval.json"
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    for key in [
        "count",
        "mse_deg2",
        "rmse_deg",
        "mae_deg",
        "pearson_r",
        "slope",
        "bias_deg",
        "pred_std_deg",
        "truth_std_deg",
        "collapsed",
    ] {
        assert!(v.get(key).is_some(), "eval.json lacks {key}");
    }
    let csv_path = dir.path().join("predictions.csv");
    r.write_predictions_csv(&csv_path).unwrap();
    let csv = std::fs::read_to_string(&csv_path).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "index,timestamp_s,truth_deg,pred_deg");
    assert_eq!(lines.len(), test.len() + 1);
    let cells: Vec<&str> = lines[1].split(',').collect();
    assert_eq!(cells[0].parse::<usize>().unwrap(), test[0]);
    assert_eq!(cells[2].parse::<f32>().unwrap(), r.predictions[0].truth_deg);
    assert_eq!(cells[3].parse::<f32>().unwrap(), r.predictions[0].pred_deg);
}

#[test]
fn a_model_outputting_one_angle_is_collapsed_with_no_pearson_r() {
    let (dir, ds) = common::tiny(40, 12);
    let model = ModelConfig::default().init(Device::Cpu).unwrap();
    tch::no_grad(|| {
        for (_, mut t) in model.named_variables() {
            let _ = t.zero_();
        }
    });
    let r = evaluate(&model, &ds, Split::Val, 8).unwrap();
    assert!(r.collapsed);
    assert_eq!(r.pearson_r, None);
    assert_eq!(r.slope, Some(0.0));
    assert_eq!(r.pred_std_deg, 0.0);
    assert!(r.truth_std_deg > 0.0);
    let json = dir.path().join("eval.json");
    r.write_json(&json).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert!(v["pearson_r"].is_null());
    assert_eq!(v["collapsed"], true);
}

#[test]
fn an_empty_split_or_zero_batch_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let ds = common::write_dataset(&dir.path().join("alltrain.steer"), 10, 13, 30.0);
    let model = ModelConfig::default().init(Device::Cpu).unwrap();
    let e = evaluate(&model, &ds, Split::Test, 8).unwrap_err();
    assert!(matches!(e, NnError::EmptySplit { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("alltrain.steer") && msg.contains("test split"),
        "{msg}"
    );
    let e = evaluate(&model, &ds, Split::Train, 0).unwrap_err();
    assert!(matches!(e, NnError::InvalidConfig { .. }), "{e}");
}
