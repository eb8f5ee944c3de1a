//! Harder simulator conditions and bad input: per-condition accuracy floors on small seeded
//! sets (the full table is `examples/condition_table.rs` and the `lanes_conditions` bench),
//! frames with no markings, uniform and saturated frames, frames smaller than the ROI assumes.

use steerlab_data::SteerDataset;
use steerlab_lanes::{
    ConditionAccuracy, DetectionMode, LaneDetector, LaneDetectorConfig, LineSource, TrustPolicy,
    condition_table, lane_accuracy_by_group,
};
use steerlab_sim::{Conditions, Domain, SimConfig, synth_config_steer};

fn detector(mode: DetectionMode) -> LaneDetector {
    LaneDetector::new(LaneDetectorConfig {
        mode,
        ..LaneDetectorConfig::default()
    })
    .unwrap()
}

/// The per-condition row of `preset` over two small seeded runs (100 frames of each domain).
fn measure(preset: &str, mode: DetectionMode) -> ConditionAccuracy {
    measure_runs(
        preset,
        mode,
        &[(Domain::RightHand, 41), (Domain::LeftHand, 42)],
        100,
    )
}

/// The row of `preset` over the seeded `runs`, `frames` frames each.
fn measure_runs(
    preset: &str,
    mode: DetectionMode,
    runs: &[(Domain, u64)],
    frames: usize,
) -> ConditionAccuracy {
    let det = detector(mode);
    let (mut lanes, mut conf, mut truth) = (Vec::new(), Vec::new(), Vec::new());
    for &(domain, seed) in runs {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.steer");
        let cfg = SimConfig {
            domain,
            seed,
            frames,
            conditions: Conditions::preset(preset).unwrap(),
            ..SimConfig::default()
        };
        synth_config_steer(&cfg, &path).unwrap();
        let ds = SteerDataset::open(&path).unwrap();
        let idx: Vec<usize> = (0..ds.len()).collect();
        let s = det.detect_dataset(&ds, &idx).unwrap();
        lanes.extend(s.lanes);
        conf.extend(s.confidence);
        truth.extend(idx.iter().map(|&i| ds.lanes(i)));
    }
    let groups = vec![format!("{preset} ({mode})"); lanes.len()];
    let rows = lane_accuracy_by_group(
        &lanes,
        &conf,
        &truth,
        &groups,
        66,
        &det.config().roi,
        &TrustPolicy::default(),
    );
    rows.into_iter().next().unwrap()
}

/// The per-condition targets as floors on 200 seeded frames per condition (within
/// 4 px at the bottom row, both lines detected): the clean simulator ≥ 99 % in the paper's
/// fixed mode (the study's) and in the adaptive mode; ≥ 95 % on grain, cracks and patches in
/// the adaptive mode. Shadows and the wet road do not reach 95 % on these sets (shadows 94.0 %,
/// 92.0 % before the adaptive tracker's smoother, reverse pass and oriented-edge verification,
/// 80 % before the row-wise top-hat; wet 93.0 %, 69.0 % before the smoother, reverse pass and
/// verification, 25.5 % before the top-hat; docs/conventions.md has the larger table, where
/// shadows reach 98.3 % and the wet road 95.0 %), so their floors are a little under what the
/// detector does now, to catch regressions. The lines the policy trusts are right (≥ 95 % within 4 px) in every
/// condition. Faded markings and glare lose lines, but the trusted ones are right. The table
/// is printed (`cargo test -p steerlab-lanes --test conditions -- --nocapture`).
/// On this wet run most frames whose first pass found both lines found a line on a puddle
/// inside the lane: their widths (145–224 px) outnumber the right ones (≈ 256 px), and with
/// their median (222 px) the right line was tracked ≈ 34 px inside the lane in every frame (0
/// of 150 within 4 px).
/// The adaptive tracker tracks each cluster of widths and keeps the one whose tracks explain
/// the frames best.
#[test]
fn lane_width_is_chosen_by_how_well_its_tracks_explain_the_frames() {
    let r = measure_runs(
        "wet",
        DetectionMode::Adaptive,
        &[(Domain::LeftHand, 72)],
        150,
    );
    let w = r.accuracy.within_tolerance_rate;
    assert!(w >= 0.9, "wet, left-hand seed 72: within 4 px {w}");
}

#[test]
fn per_condition_accuracy_floors() {
    let cases: [(&str, DetectionMode, f64); 7] = [
        ("clean", DetectionMode::Fixed, 0.99),
        ("clean", DetectionMode::Adaptive, 0.99),
        ("grain", DetectionMode::Adaptive, 0.95),
        ("cracks", DetectionMode::Adaptive, 0.95),
        ("patches", DetectionMode::Adaptive, 0.95),
        ("shadows", DetectionMode::Adaptive, 0.92),
        ("wet", DetectionMode::Adaptive, 0.92),
    ];
    let mut rows = Vec::new();
    for (preset, mode, floor) in cases {
        let r = measure(preset, mode);
        rows.push((r, floor));
    }
    let honest: Vec<ConditionAccuracy> = ["faded", "glare"]
        .iter()
        .map(|p| measure(p, DetectionMode::Adaptive))
        .collect();
    let all: Vec<ConditionAccuracy> = rows
        .iter()
        .map(|(r, _)| r.clone())
        .chain(honest.iter().cloned())
        .collect();
    eprintln!("{}", condition_table(&all));
    for (r, floor) in &rows {
        let w = r.accuracy.within_tolerance_rate;
        assert_eq!(r.accuracy.frames, 200, "{}", r.condition);
        assert!(w >= *floor, "{}: within 4 px {w} < {floor}", r.condition);
        // Trusted lines are right.
        assert!(r.trusted_within_rate >= 0.95, "{}: {r:?}", r.condition);
    }
    // Faded markings and glare: fewer lines found, but the trusted ones are right.
    for r in &honest {
        let trusted = r.trust.trusted as f64 / r.trust.frames as f64;
        assert!(
            trusted > 0.2 && r.trusted_within_rate >= 0.95,
            "{}: trusted {trusted}, within {}",
            r.condition,
            r.trusted_within_rate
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
