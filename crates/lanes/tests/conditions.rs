//! Harder simulator conditions and bad input: per-condition accuracy floors on small seeded
//! sets (the full table is `examples/condition_table.rs` and the `lanes_conditions` bench),
//! frames with no markings, uniform and saturated frames, frames smaller than the ROI assumes.

use steerlab_data::{PreprocessConfig, SplitOptions, SteerDataset};
use steerlab_lanes::{
    DetectionMode, LaneDetector, LaneDetectorConfig, LineSource, TrustPolicy,
    lane_accuracy_by_group,
};
use steerlab_sim::{Conditions, Domain, SimConfig, synth_to_steer};

fn detector(mode: DetectionMode) -> LaneDetector {
    LaneDetector::new(LaneDetectorConfig {
        mode,
        ..LaneDetectorConfig::default()
    })
    .unwrap()
}

/// (within 4 px, trusted share, trusted-within-4-px) of `frames` frames of `preset`.
fn measure(preset: &str, mode: DetectionMode, frames: usize) -> (f64, f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.steer");
    let cfg = SimConfig {
        domain: Domain::RightHand,
        seed: 41,
        frames,
        conditions: Conditions::preset(preset).unwrap(),
        ..SimConfig::default()
    };
    synth_to_steer(
        &cfg,
        &path,
        &PreprocessConfig::default(),
        &SplitOptions::default(),
        &|_| {},
    )
    .unwrap();
    let ds = SteerDataset::open(&path).unwrap();
    let det = detector(mode);
    let idx: Vec<usize> = (0..ds.len()).collect();
    let s = det.detect_dataset(&ds, &idx).unwrap();
    let truth: Vec<_> = idx.iter().map(|&i| ds.lanes(i)).collect();
    let groups = vec![preset.to_string(); idx.len()];
    let rows = lane_accuracy_by_group(
        &s.lanes,
        &s.confidence,
        &truth,
        &groups,
        66,
        &det.config().roi,
        &TrustPolicy::default(),
    );
    let r = &rows[0];
    (
        r.accuracy.within_tolerance_rate,
        r.trust.trusted as f64 / r.trust.frames as f64,
        r.trusted_within_rate,
    )
}

#[test]
fn per_condition_accuracy_floors() {
    // Measured on 600 frames per condition (README table): fixed clean 99.0 %; adaptive clean
    // 98.5 %, cracks 98.3 %, patches 95.2 %, shadows 90.5 %; trusted lines within 4 px ≥ 97 %
    // on every condition but wet. Floors leave room for the 60-frame sets.
    let n = 60;
    let (clean, _, _) = measure("clean", DetectionMode::Fixed, n);
    assert!(clean >= 0.95, "fixed clean {clean}");
    for (preset, floor) in [
        ("clean", 0.93),
        ("cracks", 0.9),
        ("patches", 0.85),
        ("shadows", 0.8),
    ] {
        let (w, _, _) = measure(preset, DetectionMode::Adaptive, n);
        assert!(w >= floor, "adaptive {preset}: {w} < {floor}");
    }
    // Faded markings and glare: fewer lines found, but the trusted ones are right.
    for preset in ["faded", "glare"] {
        let (_, trusted, tw) = measure(preset, DetectionMode::Adaptive, n);
        assert!(
            trusted > 0.1 && tw >= 0.9,
            "{preset}: trusted {trusted}, within {tw}"
        );
    }
}

#[test]
fn frames_without_markings_are_missing_and_counted() {
    for mode in [DetectionMode::Fixed, DetectionMode::Adaptive] {
        let det = detector(mode);
        for v in [0u8, 90, 255] {
            let plane = vec![v; 200 * 66];
            let frames: Vec<(u32, &[u8])> = (0..5).map(|_| (0u32, plane.as_slice())).collect();
            let s = det.detect_frames(&frames, 200, 66).unwrap();
            assert_eq!(s.counts.frames, 5);
            assert_eq!(s.counts.left.missing, 5, "{mode} {v}");
            assert_eq!(s.counts.right.missing, 5);
            assert!(s.lanes.iter().all(|l| l.left.source == LineSource::Missing));
            let t = s.trust_counts(&TrustPolicy::default());
            assert_eq!((t.trusted, t.not_detected, t.used), (0, 5, 0));
            // A YUV frame of one value too.
            let yuv = vec![v; 3 * 200 * 66];
            let (d, lanes) = det.detect_image_yuv(&yuv, 200, 66).unwrap();
            assert!(d.left.is_none() && !lanes.left.is_detected());
            assert!(d.confidence.left.is_none());
        }
    }
}

#[test]
fn frames_smaller_than_the_roi_assumes() {
    for mode in [DetectionMode::Fixed, DetectionMode::Adaptive] {
        let det = detector(mode);
        // Tiny but valid: no panic, nothing found.
        for (w, h) in [(3u32, 3u32), (12, 4), (40, 6)] {
            let plane: Vec<u8> = (0..w * h).map(|i| (i * 37 % 251) as u8).collect();
            let d = det.detect_luma(&plane, w, h).unwrap();
            assert!(d.left.is_none() || d.left.unwrap().x_at(h as f32).is_finite());
        }
        // Too small: a clear error.
        let e = det.detect_luma(&[0; 4], 2, 2).unwrap_err().to_string();
        assert!(e.contains("2×2"), "{e}");
        // Wrong buffer size.
        assert!(det.detect_luma(&[0; 10], 200, 66).is_err());
    }
}
