//! Lane detection against the simulator's ground truth, both domains.

use steerlab_data::SteerDataset;
use steerlab_lanes::{LaneAccuracy, LaneDetector, LaneDetectorConfig, lane_accuracy};
use steerlab_sim::{Domain, synth_steer};

fn measure(
    domain: Domain,
    seed: u64,
    frames: usize,
    det_cfg: LaneDetectorConfig,
) -> (LaneAccuracy, steerlab_lanes::FallbackCounts) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sim.steer");
    synth_steer(domain, seed, frames, &path).unwrap();
    let ds = SteerDataset::open(&path).unwrap();
    let det = LaneDetector::new(det_cfg).unwrap();
    let idx: Vec<usize> = (0..ds.len()).collect();
    let s = det.detect_dataset(&ds, &idx).unwrap();
    let truth: Vec<_> = idx.iter().map(|&i| ds.lanes(i)).collect();
    let acc = lane_accuracy(&s.lanes, &truth, ds.meta().height, &det.config().roi, 4.0);
    eprintln!("{domain} seed {seed}: {acc:?}\n  {:?}", s.counts);
    (acc, s.counts)
}

/// Every frame is counted once per side (detected or a counted fallback), and the single-frame
/// detector alone (no tracking) still finds most lines.
#[test]
fn counts_are_complete_and_single_frame_detection_works() {
    let cfg = LaneDetectorConfig {
        tracking: false,
        ..LaneDetectorConfig::default()
    };
    let (acc, counts) = measure(Domain::RightHand, 21, 120, cfg);
    assert_eq!(acc.frames, 120);
    assert!(acc.detection_rate >= 0.75, "{acc:?}");
    assert!(acc.mid_roi.mean_px < 6.0, "{acc:?}");
    assert_eq!(counts.left.detected + counts.left.not_detected(), 120);
    assert_eq!(counts.right.detected + counts.right.not_detected(), 120);
    assert_eq!(counts.both_detected, acc.both_detected);
}

/// The target: ≥ 95 % of frames with both lines detected (not a fallback) within 4 px
/// at the bottom row, on both domains, with the default (tracking) detector.
#[test]
fn target_95_percent_within_4px_at_bottom_row() {
    for (domain, seed) in [(Domain::RightHand, 21), (Domain::LeftHand, 22)] {
        let (acc, counts) = measure(domain, seed, 300, LaneDetectorConfig::default());
        assert_eq!(acc.frames, 300);
        assert!(acc.within_tolerance_rate >= 0.95, "{domain}: {acc:?}");
        assert!(acc.bottom.p95_px <= 4.0, "{domain}: {acc:?}");
        assert!(acc.mid_roi.mean_px < 1.5, "{domain}: {acc:?}");
        assert_eq!(counts.both_detected, acc.both_detected);
    }
}
