//! `steerlab drive` end to end: a tiny trained run drives a short left-hand route in closed
//! loop; drive.json and drive.csv agree, the same route gives the same bytes, the movie is
//! read back with ffprobe (ffmpeg and ffprobe must be installed: this fails, not skips,
//! without them), and bad inputs fail with a message naming the option.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use assert_cmd::Command;
use steerlab_data::test_util::TinySteer;
use steerlab_report::movie::{movie_size, probe};

fn steerlab() -> Command {
    let mut c = Command::cargo_bin("steerlab").unwrap();
    c.args(["-q", "--threads", "1"]);
    c
}

/// A one-epoch PilotNet trained on a tiny dataset, made once: (folder, run).
fn trained() -> &'static (PathBuf, PathBuf) {
    static RUN: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir =
            steerlab_data::test_util::fixture_dir(Path::new(env!("CARGO_TARGET_TMPDIR")), "drive");
        std::fs::create_dir_all(&dir).unwrap();
        let data = dir.join("d.steer");
        TinySteer::new(60).split([0.6, 0.2, 0.2], 1.0).write(&data);
        let run = dir.join("run");
        let out = steerlab()
            .args([
                "train", "--arch", "pilotnet", "--epochs", "1", "--batch", "8",
            ])
            .args(["--device", "cpu", "--data"])
            .arg(&data)
            .arg("--out")
            .arg(&run)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        (dir, run)
    })
}

fn drive(run: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    steerlab()
        .arg("drive")
        .arg("--model")
        .arg(run)
        .args(["--domain", "left-hand", "--device", "cpu"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn a_drive_writes_consistent_figures_the_same_bytes_and_a_movie() {
    let (dir, run) = trained();
    let a = dir.join("a");
    let video = dir.join("drive.mp4");
    let args = [
        "--km",
        "0.12",
        "--recovery-trials",
        "4",
        "--route-seed",
        "1003",
    ];
    let o = steerlab()
        .arg("drive")
        .arg("--model")
        .arg(run)
        .args(["--domain", "left-hand", "--device", "cpu"])
        .args(args)
        .arg("--video")
        .arg(&video)
        .arg("--out")
        .arg(&a)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("drive.json")).unwrap()).unwrap();
    let m = &json["metrics"];
    let frames = m["frames"].as_u64().unwrap();
    let csv = std::fs::read_to_string(a.join("drive.csv")).unwrap();
    assert_eq!(csv.lines().count() as u64, frames + 1, "one row per frame");
    assert!(csv.starts_with("t_s,distance_m,lateral_offset_m,heading_error_deg"));
    // 120 m at highway speed at 26 fps.
    assert!((80..=160).contains(&frames), "{frames} frames");
    assert!(m["km"].as_f64().unwrap() >= 0.119, "{m}");
    let autonomy = m["autonomy_pct"].as_f64().unwrap();
    assert!((0.0..=100.0).contains(&autonomy));
    assert_eq!(json["reference"]["interventions"].as_u64(), Some(0));
    assert_eq!(json["recovery"]["trials"].as_u64(), Some(4));
    assert_eq!(json["reference_recovery"]["trials"].as_u64(), Some(4));
    assert_eq!(json["partial"].as_bool(), Some(false));
    // The movie: one frame per camera frame, at the composed size.
    let info = probe(&video).unwrap();
    let (w, h) = movie_size(200, 66, 4);
    assert_eq!(info.frames as u64, frames);
    assert_eq!((info.width, info.height), (w, h));
    assert_eq!(info.codec, "h264");
    // The same route again (no movie): the same drive.json, byte for byte.
    let b = dir.join("b");
    let o = drive(run, &b, &args);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::read(a.join("drive.json")).unwrap()
            == std::fs::read(b.join("drive.json")).unwrap(),
        "drive.json differs between two drives of the same route"
    );
}

#[test]
fn several_routes_drive_at_once_into_route_folders_with_the_bytes_of_each_alone() {
    let (dir, run) = trained();
    let common = ["--km", "0.04", "--recovery-trials", "2"];
    let alone = dir.join("alone-1004");
    let o = drive(
        run,
        &alone,
        &[&common[..], &["--route-seed", "1004"]].concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let fleet = dir.join("fleet");
    let o = drive(
        run,
        &fleet,
        &[&common[..], &["--route-seeds", "1003..=1005"]].concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("route 1005") && stdout.contains("3 routes"),
        "{stdout}"
    );
    for f in ["drive.json", "drive.csv"] {
        assert!(
            std::fs::read(alone.join(f)).unwrap()
                == std::fs::read(fleet.join("route-1004").join(f)).unwrap(),
            "{f} of route 1004 differs alone and with two others"
        );
    }
    assert!(fleet.join("route-1003/drive.json").exists());
    assert!(!fleet.join("drive.json").exists());
    for (seeds, want) in [
        ("", "empty"),
        ("1020..=1001", "reversed"),
        ("1001,1002,1001", "twice"),
    ] {
        let o = drive(run, &dir.join("bad-seeds"), &["--route-seeds", seeds]);
        assert!(!o.status.success(), "{seeds:?} succeeded");
        assert!(stderr(&o).contains(want), "{seeds:?}: {}", stderr(&o));
    }
}

#[test]
fn bad_drive_inputs_name_the_option() {
    let (dir, run) = trained();
    let out = dir.join("bad");
    for (extra, want) in [
        (vec!["--km", "0"], "km"),
        (vec!["--km", "-2"], "km"),
        (vec!["--start-offset-m", "25"], "start_offset_m"),
        (vec!["--start-yaw-deg", "70"], "start_yaw_deg"),
    ] {
        let o = drive(run, &out, &extra);
        assert!(!o.status.success(), "{extra:?} succeeded");
        let e = stderr(&o);
        assert!(e.contains(want), "{extra:?}: {e}");
    }
    // An output "folder" that is a file.
    let file = dir.join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let o = drive(run, &file, &["--km", "0.05"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("a-file"), "{}", stderr(&o));
    // A model folder without a checkpoint.
    let o = drive(&dir.join("no-such-run"), &out, &["--km", "0.05"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("no-such-run"), "{}", stderr(&o));
}

/// Whether process `pid` catches SIGINT (bit 2 of the `SigCgt` mask in /proc/PID/status).
fn catches_sigint(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            let mask = s.lines().find_map(|l| l.strip_prefix("SigCgt:"))?;
            u64::from_str_radix(mask.trim(), 16).ok()
        })
        .is_some_and(|m| m & (1 << (2 - 1)) != 0)
}

#[test]
fn ctrl_c_writes_the_drive_so_far_marked_partial() {
    let (dir, run) = trained();
    let out = dir.join("partial");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_steerlab"))
        .args(["-q", "--threads", "1", "drive", "--model"])
        .arg(run)
        .args(["--domain", "left-hand", "--device", "cpu", "--km", "50"])
        .args(["--recovery-trials", "0", "--out"])
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // 50 km take many minutes; stop it after a few seconds of driving, once its SIGINT
    // handler is in place (SigCgt of /proc/PID/status; else the signal would end it at once).
    let t = std::time::Instant::now();
    while !catches_sigint(child.id()) {
        assert!(
            t.elapsed().as_secs() < 60,
            "the drive never installed its handler"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    std::thread::sleep(std::time::Duration::from_secs(4));
    let sent = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(130),
        "a drive stopped by SIGINT exits 130"
    );
    assert!(stderr(&o).contains("partial"), "{}", stderr(&o));
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("drive.json")).unwrap()).unwrap();
    assert_eq!(json["partial"].as_bool(), Some(true));
    let frames = json["metrics"]["frames"].as_u64().unwrap();
    let km = json["metrics"]["km"].as_f64().unwrap();
    assert!(frames > 0 && km < 50.0, "{frames} frames, {km} km");
    let csv = std::fs::read_to_string(out.join("drive.csv")).unwrap();
    assert_eq!(csv.lines().count() as u64, frames + 1);
}
