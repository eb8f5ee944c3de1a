//! Golden hashes of rendered pixels: the renderer's optimisations must not move a single byte.
//!
//! CRC-32 sums of the frames of closed-loop drives (the prepared RGB and YUV of
//! [`ClosedLoop::render_into`]), of `.steer` files written by [`synth_to_steer`] over every
//! conditions preset and both sides, of other supersampling factors and cameras, and of full
//! native frames ([`render_frame_rgb`]: the every-second-row path), compared with the sums
//! blessed in `tests/golden/frame_hashes.txt`. A change that alters a pixel fails here with
//! the cases that moved; when it is meant to, `STEERLAB_BLESS=1 cargo test -p steerlab-sim
//! --test golden_frames` rewrites the file (and the change says what moved and why).

use std::fmt::Write as _;
use std::path::Path;

use steerlab_data::{PreprocessConfig, SplitOptions};
use steerlab_sim::{
    ClosedLoop, Conditions, Domain, DriveOptions, PRESETS, Pilot, PreparedFrame, SimConfig,
    render_frame_rgb, synth_to_steer,
};

/// One line of the golden file: `name key=value …`.
fn line(name: &str, fields: &[(&str, String)]) -> String {
    let mut s = name.to_string();
    for (k, v) in fields {
        write!(s, " {k}={v}").unwrap();
    }
    s
}

/// Hashes of every `every`-th frame of a closed-loop drive of `km` by the simulator's own
/// driver: (RGB CRC, YUV CRC, frames hashed).
fn closed_loop(cfg: &SimConfig, km: f64, every: usize) -> (u32, u32, usize) {
    let opts = DriveOptions {
        km,
        ..DriveOptions::default()
    };
    let pre = PreprocessConfig::default();
    let mut cl = ClosedLoop::new(cfg, &pre, &opts, Pilot::Driver).unwrap();
    let (mut rgb, mut yuv) = (crc32fast::Hasher::new(), crc32fast::Hasher::new());
    let mut frame = PreparedFrame {
        rgb: Vec::new(),
        yuv: Vec::new(),
        width: 0,
        height: 0,
    };
    let (mut n, mut k) = (0, 0);
    while cl.next_frame().is_some() {
        if k % every == 0 {
            assert!(cl.render_into(&mut frame));
            assert_eq!(frame.rgb.len(), 200 * 66 * 3);
            rgb.update(&frame.rgb);
            yuv.update(&frame.yuv);
            n += 1;
        }
        k += 1;
    }
    (rgb.finalize(), yuv.finalize(), n)
}

fn hex(v: u32) -> String {
    format!("{v:08x}")
}

/// The closed-loop cases: the study's drive (left-hand, 26 fps, default camera, clean) and
/// a right-hand one under every condition at once.
fn closed_loop_lines(out: &mut Vec<String>) {
    let study = SimConfig {
        domain: Domain::LeftHand,
        seed: 1001,
        fps: 26.0,
        ..SimConfig::default()
    };
    let all = SimConfig {
        domain: Domain::RightHand,
        seed: 1002,
        conditions: Conditions::preset("all").unwrap(),
        ..study.clone()
    };
    for (name, cfg, km) in [
        ("closed-loop left-hand 1001 clean", study, 0.3),
        ("closed-loop right-hand 1002 all", all, 0.12),
    ] {
        let (rgb, yuv, n) = closed_loop(&cfg, km, 3);
        out.push(line(
            name,
            &[
                ("frames", n.to_string()),
                ("rgb", hex(rgb)),
                ("yuv", hex(yuv)),
            ],
        ));
    }
}

/// CRC-32 of the `.steer` file of `cfg`.
fn steer_crc(cfg: &SimConfig, dir: &Path) -> u32 {
    let path = dir.join("golden.steer");
    synth_to_steer(
        cfg,
        &path,
        &PreprocessConfig::default(),
        &SplitOptions::default(),
        &|_| {},
    )
    .unwrap();
    crc32fast::hash(&std::fs::read(&path).unwrap())
}

/// `synth_to_steer` over every conditions preset and both sides (8 frames at 2 fps: 4 s of
/// road each), and at supersampling 1 and 3 with a wider camera.
fn synth_lines(out: &mut Vec<String>, dir: &Path) {
    for domain in [Domain::RightHand, Domain::LeftHand] {
        for (p, preset) in PRESETS.iter().enumerate() {
            let cfg = SimConfig {
                domain,
                seed: 40 + p as u64,
                frames: 8,
                fps: 2.0,
                conditions: Conditions::preset(preset).unwrap(),
                ..SimConfig::default()
            };
            let name = format!("steer {domain} {} {preset}", cfg.seed);
            out.push(line(&name, &[("crc", hex(steer_crc(&cfg, dir)))]));
        }
    }
    for (ss, hfov) in [(1, 62.0), (3, 75.0)] {
        let cfg = SimConfig {
            domain: Domain::LeftHand,
            seed: 7,
            frames: 6,
            fps: 2.0,
            steer_supersample: ss,
            hfov_deg: hfov,
            ..SimConfig::default()
        };
        let name = format!("steer left-hand 7 supersample {ss} hfov {hfov}");
        out.push(line(&name, &[("crc", hex(steer_crc(&cfg, dir)))]));
    }
}

/// Full native frames (sky included, every second row shaded): both sides, three presets,
/// at 480×300, and one at the default 1920×1200.
fn full_frame_lines(out: &mut Vec<String>) {
    for domain in [Domain::RightHand, Domain::LeftHand] {
        for preset in ["clean", "shadows", "all"] {
            let cfg = SimConfig {
                domain,
                seed: 21,
                frames: 4,
                fps: 1.0,
                width: 480,
                height: 300,
                conditions: Conditions::preset(preset).unwrap(),
                ..SimConfig::default()
            };
            let (img, _) = render_frame_rgb(&cfg, 3).unwrap();
            let name = format!("full {domain} 21 480x300 {preset}");
            out.push(line(&name, &[("rgb", hex(crc32fast::hash(img.as_raw())))]));
        }
    }
    let cfg = SimConfig {
        domain: Domain::LeftHand,
        seed: 22,
        frames: 3,
        fps: 1.0,
        ..SimConfig::default()
    };
    let (img, _) = render_frame_rgb(&cfg, 2).unwrap();
    let name = "full left-hand 22 1920x1200 clean";
    out.push(line(name, &[("rgb", hex(crc32fast::hash(img.as_raw())))]));
}

/// Every case's hashes equal the blessed ones.
#[test]
fn rendered_pixels_match_their_blessed_hashes() {
    let dir = tempfile::tempdir().unwrap();
    let mut got = Vec::new();
    closed_loop_lines(&mut got);
    synth_lines(&mut got, dir.path());
    full_frame_lines(&mut got);
    let got = got.join("\n") + "\n";
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/frame_hashes.txt");
    if std::env::var_os("STEERLAB_BLESS").is_some() {
        std::fs::create_dir_all(golden.parent().unwrap()).unwrap();
        std::fs::write(&golden, &got).unwrap();
    }
    let want = std::fs::read_to_string(&golden)
        .unwrap_or_else(|e| panic!("{}: {e} (STEERLAB_BLESS=1 writes it)", golden.display()));
    let moved: Vec<String> = got
        .lines()
        .zip(want.lines())
        .filter(|(a, b)| a != b)
        .map(|(a, b)| format!("  got  {a}\n  want {b}"))
        .collect();
    assert!(
        moved.is_empty() && got.lines().count() == want.lines().count(),
        "{} of {} cases moved:\n{}",
        moved.len(),
        got.lines().count(),
        moved.join("\n")
    );
}
