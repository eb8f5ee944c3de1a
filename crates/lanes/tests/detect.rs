//! Detection on synthetic frames with drawn lines.

use steerlab_lanes::{LaneDetector, LaneDetectorConfig, LaneLine, LineSource};

/// A 200×66 luma frame: asphalt 60, and 2-px-wide bright (200) stripes along `lines`.
fn frame(lines: &[LaneLine]) -> Vec<u8> {
    let (w, h) = (200usize, 66usize);
    let mut img = vec![60u8; w * h];
    for y in 0..h {
        for x in 0..w {
            let (cx, cy) = (x as f32 + 0.5, y as f32 + 0.5);
            if lines
                .iter()
                .any(|l| (cx - l.x_at(cy)).abs() <= 1.0 + 0.5 * l.slope_at(cy).abs())
            {
                img[y * w + x] = 200;
            }
        }
    }
    img
}

fn truth() -> (LaneLine, LaneLine) {
    (
        LaneLine {
            horizon_y: -1.65,
            c: 100.0,
            k: -1.5,
            a: 0.0,
        },
        LaneLine {
            horizon_y: -1.65,
            c: 100.0,
            k: 1.4,
            a: 0.0,
        },
    )
}

#[test]
fn two_drawn_lines_are_found_within_one_pixel() {
    let (l, r) = truth();
    let det = LaneDetector::new(LaneDetectorConfig::default()).unwrap();
    let (d, lanes) = det.detect_image(&frame(&[l, r]), 200, 66).unwrap();
    assert!(lanes.both_detected(), "{lanes:?} cands {}", d.candidates);
    let (fl, fr) = lanes.lines().unwrap();
    for y in [10.0f32, 35.0, 50.0, 65.5] {
        assert!(
            (fl.x_at(y) - l.x_at(y)).abs() < 1.0,
            "left at {y}: {} vs {}",
            fl.x_at(y),
            l.x_at(y)
        );
        assert!(
            (fr.x_at(y) - r.x_at(y)).abs() < 1.0,
            "right at {y}: {} vs {}",
            fr.x_at(y),
            r.x_at(y)
        );
    }
}

#[test]
fn mirrored_frame_swaps_left_and_right() {
    let (l, r) = truth();
    let img = frame(&[l, r]);
    let mirrored: Vec<u8> = (0..img.len())
        .map(|i| img[(i / 200) * 200 + 199 - i % 200])
        .collect();
    let det = LaneDetector::new(LaneDetectorConfig::default()).unwrap();
    let a = det.detect_image(&img, 200, 66).unwrap().1;
    let b = det.detect_image(&mirrored, 200, 66).unwrap().1;
    let (al, ar) = a.lines().unwrap();
    let (bl, br) = b.lines().unwrap();
    for y in [20.0f32, 50.0, 65.5] {
        assert!((bl.x_at(y) - (200.0 - ar.x_at(y))).abs() < 1.0);
        assert!((br.x_at(y) - (200.0 - al.x_at(y))).abs() < 1.0);
    }
}

#[test]
fn frame_without_edges_falls_back_to_default_and_counts() {
    let cfg = LaneDetectorConfig {
        default_left: Some(LaneLine::straight([0.0, 50.0], [90.0, 5.0])),
        ..LaneDetectorConfig::default()
    };
    let det = LaneDetector::new(cfg).unwrap();
    let blank = vec![90u8; 200 * 66];
    let (d, lanes) = det.detect_image(&blank, 200, 66).unwrap();
    assert!(d.edges.iter().all(|&p| p == 0));
    assert_eq!(lanes.left.source, LineSource::DefaultLine);
    assert_eq!(lanes.right.source, LineSource::Missing);
    let counts = steerlab_lanes::FallbackCounts::of(&[lanes]);
    assert_eq!(
        (
            counts.left.default_line,
            counts.right.missing,
            counts.both_detected
        ),
        (1, 1, 0)
    );
    // Sequences: no detection anywhere → missing, counted.
    let s = det
        .detect_frames(&[(0, &blank[..]), (0, &blank[..])], 200, 66)
        .unwrap();
    assert_eq!(s.counts.left.missing, 2);
    assert!(det.detect_luma(&blank[..100], 200, 66).is_err());
}

#[test]
fn tracking_needs_edge_support_in_the_frame_itself() {
    let (l, r) = truth();
    let lines = frame(&[l, r]);
    let only_left = frame(&[l]);
    let blank = vec![60u8; 200 * 66];
    let det = LaneDetector::new(LaneDetectorConfig::default()).unwrap();
    let seq: Vec<(u32, &[u8])> = vec![
        (0, &lines[..]),
        (0, &lines[..]),
        (0, &blank[..]),
        (0, &only_left[..]),
        (0, &lines[..]),
    ];
    let s = det.detect_frames(&seq, 200, 66).unwrap();
    // The blank frame has the prior only: both sides are fallbacks, counted.
    assert_eq!(s.lanes[2].left.source, LineSource::PreviousFrame);
    assert_eq!(s.lanes[2].right.source, LineSource::PreviousFrame);
    // With the left line only, the right side is not detected either.
    assert!(s.lanes[3].left.is_detected());
    assert_eq!(s.lanes[3].right.source, LineSource::PreviousFrame);
    assert_eq!(s.counts.both_detected, 3);
    assert_eq!(
        (s.counts.left.previous_frame, s.counts.right.previous_frame),
        (1, 2)
    );
    // The tracked lines are still the drawn ones.
    for k in [0, 1, 3, 4] {
        let fl = s.lanes[k].left.line.unwrap();
        for y in [20.0f32, 50.0, 65.5] {
            assert!((fl.x_at(y) - l.x_at(y)).abs() < 1.0, "frame {k} y {y}");
        }
    }
}
