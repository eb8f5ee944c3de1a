//! End-to-end tests of the simulator's public API on tiny runs.

use std::path::Path;

use steerlab_data::{PreprocessConfig, SplitOptions, SteerDataset};
use steerlab_sim::{Domain, Look, SimConfig, render_frame_rgb, synth_to_folder, synth_to_steer};

fn small(domain: Domain, seed: u64, frames: usize) -> SimConfig {
    SimConfig {
        domain,
        seed,
        frames,
        width: 480,
        height: 300,
        ..SimConfig::default()
    }
}

fn to_steer(cfg: &SimConfig, path: &Path) {
    synth_to_steer(
        cfg,
        path,
        &PreprocessConfig::default(),
        &SplitOptions::default(),
        &|_| {},
    )
    .unwrap();
}

#[test]
fn same_seed_gives_identical_steer_bytes_and_other_seed_differs() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        dir.path().join("a.steer"),
        dir.path().join("b.steer"),
        dir.path().join("c.steer"),
    );
    let cfg = small(Domain::RightHand, 7, 12);
    to_steer(&cfg, &a);
    to_steer(&cfg, &b);
    to_steer(
        &SimConfig {
            seed: 8,
            ..cfg.clone()
        },
        &c,
    );
    let (ba, bb, bc) = (
        std::fs::read(&a).unwrap(),
        std::fs::read(&b).unwrap(),
        std::fs::read(&c).unwrap(),
    );
    assert_eq!(ba, bb);
    assert_ne!(ba, bc);
    let ds = SteerDataset::open(&a).unwrap();
    assert_eq!(ds.len(), 12);
    let lanes = ds.lanes(3).expect("lanes stored");
    assert_eq!(ds.meta().source_frame_size, Some([480, 300]));
    assert!(!lanes.left.is_empty() && !lanes.right.is_empty() && lanes.roi.len() <= 8);
    // On the prepared grid the lines start near the bottom.
    assert!(lanes.left[0][1] > 40.0, "{:?}", lanes.left);
}

#[test]
fn folder_output_is_deterministic_and_lists_only_existing_frames() {
    let d1 = tempfile::tempdir().unwrap();
    let d2 = tempfile::tempdir().unwrap();
    let cfg = small(Domain::LeftHand, 3, 5);
    let calls = std::sync::atomic::AtomicUsize::new(0);
    let sum = synth_to_folder(&cfg, d1.path(), &|_| {
        calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    })
    .unwrap();
    assert!(calls.into_inner() >= 1);
    assert_eq!(sum.frames, 5);
    synth_to_folder(&cfg, d2.path(), &|_| {}).unwrap();
    let l1 = std::fs::read(d1.path().join("labels.csv")).unwrap();
    assert_eq!(l1, std::fs::read(d2.path().join("labels.csv")).unwrap());
    let j1 = std::fs::read(d1.path().join("frames/000000.jpg")).unwrap();
    assert_eq!(
        j1,
        std::fs::read(d2.path().join("frames/000000.jpg")).unwrap()
    );
    // labels.csv parses with the documented header and lists existing frames only.
    let mut rdr = csv::Reader::from_path(d1.path().join("labels.csv")).unwrap();
    assert_eq!(
        rdr.headers().unwrap().iter().collect::<Vec<_>>(),
        ["frame", "timestamp_s", "steering_deg", "speed_mps"]
    );
    let mut n = 0;
    for (i, rec) in rdr.records().enumerate() {
        let rec = rec.unwrap();
        assert_eq!(&rec[0], format!("frames/{i:06}.jpg"));
        let img = image::open(d1.path().join(&rec[0])).unwrap();
        assert_eq!((img.width(), img.height()), (480, 300));
        let t: f64 = rec[1].parse().unwrap();
        assert!((t - i as f64 / cfg.fps).abs() < 1e-6);
        let s: f32 = rec[2].parse().unwrap();
        assert!(s.abs() < 90.0);
        n += 1;
    }
    assert_eq!(n, 5);
    let lanes = steerlab_data::lanes::read_lanes_csv(&d1.path().join("lanes.csv")).unwrap();
    assert_eq!(lanes.len(), 5);
    assert_eq!(lanes[0].0, "frames/000000.jpg");
    // No temporary file of the atomic writer is left behind, in the folder or in frames/.
    for dir in [d1.path().to_path_buf(), d1.path().join("frames")] {
        for e in std::fs::read_dir(&dir).unwrap() {
            let name = e.unwrap().file_name();
            let name = name.to_string_lossy();
            assert!(
                steerlab_data::atomic::temp_owner(&name).is_none(),
                "left over: {name}"
            );
        }
    }
}

/// The x of a polyline at row `y`, when the line spans that row.
fn x_at(line: &[[f32; 2]], y: f32) -> Option<f32> {
    line.windows(2).find_map(|s| {
        let (a, b) = (s[0], s[1]);
        if (a[1] - y) * (b[1] - y) <= 0.0 && a[1] != b[1] {
            Some(a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]))
        } else {
            None
        }
    })
}

/// Whether pixel `(x, y)` lies right of the ego lane's left line by over a quarter lane.
fn right_of_left_line(l: &steerlab_data::FrameLanes, x: u32, y: u32) -> bool {
    match (x_at(&l.left, y as f32), x_at(&l.right, y as f32)) {
        (Some(a), Some(b)) => x as f32 > a + 0.25 * (b - a),
        _ => false,
    }
}

fn lum(p: &image::Rgb<u8>) -> f32 {
    0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32
}

fn is_yellow(p: &image::Rgb<u8>) -> bool {
    let [r, g, b] = p.0.map(|c| c as f32);
    r > 110.0 && r > 0.95 * g && b < 0.45 * g
}

#[test]
fn median_line_is_yellow_left_in_right_hand_traffic_and_white_right_in_left_hand() {
    for seed in [1, 2, 5] {
        let big = |domain| SimConfig {
            width: 960,
            height: 600,
            ..small(domain, seed, 30)
        };
        let (img, info) = render_frame_rgb(&big(Domain::RightHand), 29).unwrap();
        if let Some(d) = std::env::var_os("STEERLAB_SIM_DUMP") {
            img.save(Path::new(&d).join(format!("yellow_{seed}.png")))
                .unwrap();
        }
        let (w, h) = (img.width(), img.height());
        let yellow: Vec<(u32, u32)> = (h * 35 / 100..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| is_yellow(img.get_pixel(x, y)))
            .collect();
        assert!(yellow.len() > 20, "seed {seed}: no yellow line");
        let mean = yellow.iter().map(|&(x, _)| x as f64).sum::<f64>() / yellow.len() as f64;
        assert!(mean < w as f64 / 2.0, "seed {seed}: yellow at x̄ = {mean}");
        // Every yellow pixel is on or left of the ego lane's left line.
        let left_of = yellow
            .iter()
            .filter(|&&(x, y)| !right_of_left_line(&info.lanes, x, y))
            .count();
        let bad: Vec<_> = yellow
            .iter()
            .filter(|&&(x, y)| right_of_left_line(&info.lanes, x, y))
            .take(5)
            .collect();
        assert!(
            left_of as f64 > 0.97 * yellow.len() as f64,
            "seed {seed}: yellow right of the ego lane at {bad:?}"
        );

        let (img, info_lh) = render_frame_rgb(&big(Domain::LeftHand), 29).unwrap();
        let n_yellow = (h * 35 / 100..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| is_yellow(img.get_pixel(x, y)))
            .count();
        assert!(n_yellow < 5, "left-hand lines are white");
        for l in [&info.lanes, &info_lh.lanes] {
            assert!(l.left[0][0] < w as f32 / 2.0 && l.right[0][0] > w as f32 / 2.0);
            assert!(l.left[0][1] >= l.left.last().unwrap()[1], "bottom first");
        }
    }
}

#[test]
fn paper_crop_removes_sky_and_keeps_the_lanes() {
    let cfg = SimConfig {
        frames: 1,
        ..SimConfig::default()
    };
    let (img, info) = render_frame_rgb(&cfg, 0).unwrap();
    assert_eq!((img.width(), img.height()), (1920, 1200));
    for p in info.lanes.left.iter().chain(&info.lanes.right) {
        assert!(p[1] >= 395.0, "lane point {p:?} above the crop");
    }
    // The top rows are sky: bluish or grey, brighter than the road.
    let sky = img.get_pixel(960, 50);
    let road = img.get_pixel(960, 1150);
    assert!(lum(sky) > lum(road), "{sky:?} vs {road:?}");
}

#[test]
fn ground_truth_lines_lie_on_bright_markings() {
    for domain in [Domain::RightHand, Domain::LeftHand] {
        for seed in [1, 2, 3] {
            let cfg = SimConfig {
                lanes_per_direction: Some(2),
                width: 960,
                height: 600,
                ..small(domain, seed, 40)
            };
            let (img, info) = render_frame_rgb(&cfg, 39).unwrap();
            if let Some(d) = std::env::var_os("STEERLAB_SIM_DUMP") {
                img.save(Path::new(&d).join(format!("gt_{domain}_{seed}.png")))
                    .unwrap();
                eprintln!("{domain} {seed}: {:?}", info.lanes);
            }
            let mut fractions = Vec::new();
            for line in [&info.lanes.left, &info.lanes.right] {
                let (mut bright, mut total) = (0, 0);
                for seg in line.windows(2) {
                    for k in 0..8 {
                        let t = k as f32 / 8.0;
                        let x = seg[0][0] + t * (seg[1][0] - seg[0][0]);
                        let y = seg[0][1] + t * (seg[1][1] - seg[0][1]);
                        if !(222.0..599.0).contains(&y) || !(4.0..=955.0).contains(&x) {
                            continue;
                        }
                        // Lane centre at this row for reference.
                        let (yi, xi) = (y as u32, x as u32);
                        let best = (xi - 2..=xi + 2)
                            .map(|xx| lum(img.get_pixel(xx, yi)))
                            .fold(0.0, f32::max);
                        let road = lum(img.get_pixel(((xi as f32 + 480.0) / 2.0) as u32, yi));
                        total += 1;
                        if best > road + 25.0 {
                            bright += 1;
                        }
                    }
                }
                assert!(total > 10, "{domain} seed {seed}: too few samples");
                fractions.push(bright as f64 / total as f64);
            }
            // With two lanes one ego line is solid, the other dashed (3 m of 12 m).
            let (hi, lo) = (
                fractions[0].max(fractions[1]),
                fractions[0].min(fractions[1]),
            );
            assert!(
                hi > 0.85 && lo > 0.15,
                "{domain} seed {seed}: {fractions:?}"
            );
        }
    }
}

#[test]
fn steer_frames_match_prepared_full_frames() {
    // The `.steer` path renders only the crop at 2× the prepared size (every row shaded);
    // the full-frame path shades every second row and interpolates. Both must prepare to
    // nearly the same 200×66 YUV image.
    let dir = tempfile::tempdir().unwrap();
    let pre = PreprocessConfig::default();
    for domain in [Domain::RightHand, Domain::LeftHand] {
        let cfg = SimConfig {
            domain,
            seed: 2,
            frames: 13,
            ..SimConfig::default()
        };
        let path = dir.path().join(format!("{domain}.steer"));
        to_steer(&cfg, &path);
        let ds = SteerDataset::open(&path).unwrap();
        for index in [0, 12] {
            let (img, _) = render_frame_rgb(&cfg, index).unwrap();
            let full = steerlab_data::Preprocessor::new().prepare(&img, &pre);
            let steer = ds.image(index);
            assert_eq!(full.len(), steer.len());
            let mad = full
                .iter()
                .zip(steer)
                .map(|(a, b)| a.abs_diff(*b) as f64)
                .sum::<f64>()
                / full.len() as f64;
            eprintln!("{domain} frame {index}: prepared mean abs difference {mad:.2}");
            assert!(
                mad < 6.0,
                "{domain} frame {index}: mean abs difference {mad}"
            );
        }
    }
}

#[test]
fn conditions_change_the_frames_are_recorded_and_are_validated() {
    let dir = tempfile::tempdir().unwrap();
    let base = small(Domain::RightHand, 7, 4);
    let clean = render_frame_rgb(&base, 3).unwrap().0;
    for name in steerlab_sim::PRESETS.iter().filter(|n| **n != "clean") {
        let cfg = SimConfig {
            conditions: steerlab_sim::Conditions::preset(name).unwrap(),
            ..base.clone()
        };
        let (a, ia) = render_frame_rgb(&cfg, 3).unwrap();
        let (b, _) = render_frame_rgb(&cfg, 3).unwrap();
        assert_eq!(a, b, "{name}: deterministic");
        assert_ne!(a, clean, "{name}: changes the frame");
        // The truth does not move.
        assert_eq!(ia.lanes, render_frame_rgb(&base, 3).unwrap().1.lanes);
    }
    // Each frame records its conditions: conditions.csv (folders) and the .steer sidecar.
    let cfg = SimConfig {
        conditions: steerlab_sim::Conditions {
            wet: 0.5,
            ..Default::default()
        },
        ..base.clone()
    };
    synth_to_folder(&cfg, dir.path(), &|_| {}).unwrap();
    let rows = steerlab_sim::read_conditions_csv(&dir.path().join("conditions.csv")).unwrap();
    assert_eq!(rows.len(), 4);
    assert_eq!(rows[0].0, "frames/000000.jpg");
    assert_eq!(rows[0].1, cfg.conditions);
    let steer = dir.path().join("w.steer");
    to_steer(&cfg, &steer);
    let side =
        steerlab_sim::read_conditions_csv(&steerlab_sim::conditions_sidecar(&steer)).unwrap();
    assert_eq!(side.len(), 4);
    assert_eq!(side[3].1.label(), "wet=0.5");
    assert!(
        SteerDataset::open(&steer)
            .unwrap()
            .meta()
            .source
            .contains("conditions wet=0.5")
    );
    // Out of range: the error names the option and its range.
    let bad = SimConfig {
        conditions: steerlab_sim::Conditions {
            glare: 1.5,
            ..Default::default()
        },
        ..base
    };
    let e = bad.validate().unwrap_err().to_string();
    assert!(
        e.contains("conditions.glare") && e.contains("[0, 1]"),
        "{e}"
    );
}

/// Recovery views: with `share` 0.5 about half the recorded frames get a view right after
/// them; the recorded frames are byte-identical to the run without views (images, labels,
/// timestamps); a view shares its origin's timestamp and split, is listed in the sidecar with
/// its shift, and is labelled to steer back (a view left of the lane steers right of its
/// origin's label, beyond 1° at the wheel per 0.1 m of shift); folder output refuses views.
#[test]
fn recovery_views_are_added_beside_unchanged_recorded_frames() {
    let dir = tempfile::tempdir().unwrap();
    let (plain, aug) = (dir.path().join("plain.steer"), dir.path().join("aug.steer"));
    let cfg = small(Domain::LeftHand, 3, 40);
    to_steer(&cfg, &plain);
    let mut with = cfg.clone();
    with.recovery.share = 0.5;
    to_steer(&with, &aug);
    assert!(!steerlab_sim::recovery_sidecar(&plain).exists());
    let (p, a) = (
        SteerDataset::open(&plain).unwrap(),
        SteerDataset::open(&aug).unwrap(),
    );
    let side = std::fs::read_to_string(steerlab_sim::recovery_sidecar(&aug)).unwrap();
    let mut lines = side.lines();
    assert_eq!(lines.next(), Some(steerlab_sim::RECOVERY_CSV_HEADER));
    let views: Vec<(usize, usize, f64, f64, f64)> = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[0].parse().unwrap(),
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
                f[3].parse().unwrap(),
                f[4].parse().unwrap(),
            )
        })
        .collect();
    assert!((10..=30).contains(&views.len()), "{} views", views.len());
    assert_eq!(a.len(), p.len() + views.len());
    let is_view: Vec<bool> = (0..a.len())
        .map(|i| views.iter().any(|v| v.0 == i))
        .collect();
    let recorded: Vec<usize> = (0..a.len()).filter(|&i| !is_view[i]).collect();
    assert_eq!(recorded.len(), p.len());
    for (k, &i) in recorded.iter().enumerate() {
        assert!(a.image(i) == p.image(k), "recorded frame {k} changed");
        assert_eq!(a.steering_deg()[i], p.steering_deg()[k]);
        assert_eq!(a.timestamps_s()[i], p.timestamps_s()[k]);
    }
    for &(frame, origin, dd, yaw_deg, label) in &views {
        assert_eq!(origin + 1, frame);
        assert!(dd.abs() <= 0.6 && yaw_deg.abs() <= 4.0);
        assert_eq!(a.timestamps_s()[frame], a.timestamps_s()[origin]);
        assert_eq!(a.splits()[frame], a.splits()[origin]);
        assert!(a.image(frame) != a.image(origin));
        assert!((a.steering_deg()[frame] as f64 - label).abs() < 1e-3);
        // A pure shift (rotation small) steers back towards the lane centre.
        if dd.abs() > 0.3 && yaw_deg.abs() < 1.0 {
            let back = a.steering_deg()[frame] - a.steering_deg()[origin];
            assert!(
                back as f64 * dd.signum() < -10.0 * dd.abs(),
                "{dd} m → {back}°"
            );
        }
    }
    let conds = steerlab_sim::read_conditions_csv(&steerlab_sim::conditions_sidecar(&aug)).unwrap();
    assert_eq!(conds.len(), a.len());
    let e = synth_to_folder(&with, &dir.path().join("folder"), &|_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("recovery") && e.contains(".steer"), "{e}");
    with.recovery.share = 1.5;
    let e = with.validate().unwrap_err().to_string();
    assert!(e.contains("recovery.share") && e.contains("1.5"), "{e}");
}

/// CRC-32 of a file.
fn crc(path: &Path) -> u32 {
    crc32fast::hash(&std::fs::read(path).unwrap())
}

/// `--domain` keeps its meaning (the side with its own look) after the side and the look
/// became separate factors: the same seed renders the same bytes as before. The CRC-32 values
/// are those of `steerlab synth --domain D --seed 5 --frames 12 --out D.steer` and `--frames 3
/// --width 320 --height 200 --out D-dir` at commit 74e0455, the last one with a single domain.
#[test]
fn a_domain_renders_the_bytes_it_rendered_before_side_and_look_were_apart() {
    let dir = tempfile::tempdir().unwrap();
    for (domain, steer_crc, folder) in [
        (
            Domain::RightHand,
            0x262c_4c90_u32,
            [
                0x5636_9f30_u32,
                0x6a99_649f,
                0x8dc9_632b,
                0x814e_2211,
                0xd0f8_ae74,
                0x970c_a7b2,
            ],
        ),
        (
            Domain::LeftHand,
            0xa9ba_5713,
            [
                0x7a3d_80c1,
                0xc461_f3f7,
                0x6af7_f95f,
                0x069b_eda8,
                0x72b9_97bd,
                0x7e58_06dd,
            ],
        ),
    ] {
        // A look given as the side's own is the domain itself.
        for look in [None, Some(domain.default_look())] {
            let mut cfg = SimConfig {
                domain,
                seed: 5,
                frames: 12,
                ..SimConfig::default()
            };
            if let Some(l) = look {
                cfg = cfg.with_look(l);
            }
            let steer = dir.path().join(format!("{domain}.steer"));
            to_steer(&cfg, &steer);
            assert_eq!(crc(&steer), steer_crc, "{domain} {look:?}");
            let out = dir.path().join(format!("{domain}-dir"));
            let small = SimConfig {
                frames: 3,
                width: 320,
                height: 200,
                ..cfg
            };
            synth_to_folder(&small, &out, &|_| {}).unwrap();
            let files = [
                "frames/000000.jpg",
                "frames/000001.jpg",
                "frames/000002.jpg",
                "labels.csv",
                "lanes.csv",
                "sim_config.json",
            ];
            for (f, want) in files.iter().zip(folder) {
                assert_eq!(crc(&out.join(f)), want, "{domain} {f}");
            }
        }
    }
}

/// The two factors are what they claim. In a shared world (`shared_world`), a (left-hand,
/// us) drive is the mirror of the (right-hand, us) drive of the same seed: every frame's lane
/// lines mirrored within a pixel, the same steering negated, the same palette. A (left-hand,
/// us) and a (left-hand, au) drive of one seed differ only in appearance: the same lane lines
/// and steering, other pixels.
#[test]
fn side_is_geometry_and_look_is_appearance() {
    let dir = tempfile::tempdir().unwrap();
    let run = |domain: Domain, look: Look, shared_world: bool, name: &str| {
        let cfg = SimConfig {
            shared_world,
            ..small(domain, 11, 20)
        }
        .with_look(look);
        let path = dir.path().join(format!("{name}.steer"));
        to_steer(&cfg, &path);
        SteerDataset::open(&path).unwrap()
    };
    let r_us = run(Domain::RightHand, Look::Us, true, "r-us");
    let l_us = run(Domain::LeftHand, Look::Us, true, "l-us");
    let w = r_us.meta().width as f32;
    let mut max_dx = 0f32;
    for i in 0..r_us.len() {
        let (a, b) = (r_us.lanes(i).unwrap(), l_us.lanes(i).unwrap());
        // The mirror swaps the sides: the right-hand drive's left line is the left-hand
        // drive's right line, at x' = w − x.
        for (p, q) in a
            .left
            .iter()
            .zip(&b.right)
            .chain(a.right.iter().zip(&b.left))
        {
            assert!((p[1] - q[1]).abs() < 1.0, "frame {i}: {p:?} {q:?}");
            max_dx = max_dx.max((w - p[0] - q[0]).abs());
        }
        assert_eq!(a.left.len(), b.right.len(), "frame {i}");
        let (sa, sb) = (r_us.steering_deg()[i], l_us.steering_deg()[i]);
        assert!((sa + sb).abs() < 1e-4, "frame {i}: steering {sa} vs {sb}");
    }
    assert!(max_dx < 1.0, "lane lines mirrored within {max_dx} px");
    // The same palette: the mirrored left-hand frame has the right-hand frame's colours (mean
    // colour within 2 levels; the pixels differ where asymmetric things are, e.g. sign text).
    let mean = |ds: &SteerDataset, i: usize| -> [f64; 3] {
        let img = ds.image(i);
        let n = img.len() / 3;
        let mut m = [0.0; 3];
        for (c, plane) in img.chunks(n).enumerate() {
            m[c] = plane.iter().map(|&v| v as f64).sum::<f64>() / n as f64;
        }
        m
    };
    for i in [0, 10, 19] {
        let (a, b) = (mean(&r_us, i), mean(&l_us, i));
        for c in 0..3 {
            assert!(
                (a[c] - b[c]).abs() < 2.0,
                "frame {i} plane {c}: {a:?} vs {b:?}"
            );
        }
    }
    // Look alone: the side's worlds (not shared), one seed.
    let l_us = run(Domain::LeftHand, Look::Us, false, "l-us-own");
    let l_au = run(Domain::LeftHand, Look::Au, false, "l-au-own");
    for i in 0..l_us.len() {
        assert_eq!(l_us.lanes(i), l_au.lanes(i), "frame {i}");
        assert_eq!(l_us.steering_deg()[i], l_au.steering_deg()[i], "frame {i}");
    }
    assert_ne!(l_us.image(5), l_au.image(5));
}
