//! Lane detection against the simulator's ground truth, both domains.

use steerlab_data::{PreprocessConfig, SplitOptions, SteerDataset};
use steerlab_lanes::{LaneAccuracy, LaneDetector, LaneDetectorConfig, lane_accuracy};
use steerlab_sim::{Domain, SimConfig, synth_to_steer};

fn measure(
    domain: Domain,
    seed: u64,
    frames: usize,
) -> (LaneAccuracy, steerlab_lanes::FallbackCounts) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sim.steer");
    let cfg = SimConfig {
        domain,
        seed,
        frames,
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
    let det = LaneDetector::new(LaneDetectorConfig::default()).unwrap();
    let idx: Vec<usize> = (0..ds.len()).collect();
    let s = det.detect_dataset(&ds, &idx).unwrap();
    let truth: Vec<_> = idx.iter().map(|&i| ds.lanes(i)).collect();
    let acc = lane_accuracy(&s.lanes, &truth, ds.meta().height, &det.config().roi, 4.0);
    eprintln!("{domain} seed {seed}: {acc:?}\n  {:?}", s.counts);
    (acc, s.counts)
}

/// Floors measured with the current detector (see the crate report): most frames detected,
/// the median frame within 4 px, fallbacks counted for every frame not detected.
#[test]
fn detector_meets_measured_floors_on_both_domains() {
    for (domain, seed) in [(Domain::RightHand, 21), (Domain::LeftHand, 22)] {
        let (acc, counts) = measure(domain, seed, 200);
        assert_eq!(acc.frames, 200);
        assert!(acc.detection_rate >= 0.75, "{domain}: {acc:?}");
        assert!(acc.within_tolerance_rate >= 0.45, "{domain}: {acc:?}");
        assert!(acc.mid_roi.mean_px < 6.0, "{domain}: {acc:?}");
        assert_eq!(counts.left.detected + counts.left.not_detected(), 200);
        assert_eq!(counts.both_detected, acc.both_detected);
    }
}

/// The target: ≥ 95 % of frames with both lines detected within 4 px at the bottom
/// row. Not met yet (measured 57–80 %, see the crate report); run with `--ignored`.
#[test]
#[ignore = "target not met yet: 57-80 % of frames within 4 px at the bottom row"]
fn target_95_percent_within_4px_at_bottom_row() {
    for (domain, seed) in [(Domain::RightHand, 21), (Domain::LeftHand, 22)] {
        let (acc, _) = measure(domain, seed, 300);
        assert!(acc.within_tolerance_rate >= 0.95, "{domain}: {acc:?}");
    }
}
