//! `steerlab movie` end to end: a tiny trained run's saliency movie, read back with ffprobe
//! (ffmpeg and ffprobe must be installed: these tests fail, not skip, without them), and the
//! bad inputs that must fail with a clear message.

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

/// A 60-frame dataset at 10 FPS with every split present (1 s blocks) and a one-epoch
/// PilotNet trained on it, made once: (folder, data, run).
fn trained() -> &'static (PathBuf, PathBuf, PathBuf) {
    static RUN: OnceLock<(PathBuf, PathBuf, PathBuf)> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir =
            steerlab_data::test_util::fixture_dir(Path::new(env!("CARGO_TARGET_TMPDIR")), "movie");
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
        (dir, data, run)
    })
}

fn movie(run: &Path, data: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    steerlab()
        .arg("movie")
        .arg("--model")
        .arg(run)
        .arg("--data")
        .arg(data)
        .args(["--device", "cpu"])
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
fn movie_of_the_test_split_has_one_frame_per_test_frame() {
    let (dir, data, run) = trained();
    let test_frames = steerlab_data::SteerDataset::open(data)
        .unwrap()
        .indices(steerlab_data::Split::Test)
        .len();
    assert!(test_frames >= 6, "{test_frames} test frames");
    let out = dir.join("movies").join("test.mp4");
    let o = movie(run, data, &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains(&out.display().to_string())
            && stdout.contains(&format!("{test_frames} frames"))
            && stdout.contains("visualbackprop"),
        "{stdout}"
    );
    let info = probe(&out).unwrap();
    let (w, h) = movie_size(200, 66, 4);
    assert_eq!(info.frames, test_frames);
    assert_eq!((info.width, info.height), (w, h));
    assert_eq!(info.codec, "h264");
    // The dataset's timestamps are 0.1 s apart: 10 FPS.
    assert!((info.fps.unwrap() - 10.0).abs() < 1e-6, "{info:?}");
}

#[test]
fn movie_options_choose_frames_rate_method_and_scale() {
    let (dir, data, run) = trained();
    let out = dir.join("all.mkv");
    let o = movie(
        run,
        data,
        &out,
        &[
            "--split",
            "all",
            "--max-frames",
            "7",
            "--method",
            "gradient",
            "--fps",
            "5",
            "--scale",
            "2",
            "--checkpoint",
            "last",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let info = probe(&out).unwrap();
    assert_eq!(info.frames, 7);
    assert_eq!((info.width, info.height), movie_size(200, 66, 2));
    assert!((info.fps.unwrap() - 5.0).abs() < 1e-6, "{info:?}");
}

#[test]
fn bad_movie_inputs_fail_with_a_clear_message() {
    let (dir, data, run) = trained();
    // The output folder cannot be made: its parent is a file.
    let file = dir.join("not-a-folder");
    std::fs::write(&file, "x").unwrap();
    let o = movie(run, data, &file.join("m.mp4"), &[]);
    let e = stderr(&o);
    assert!(!o.status.success() && !e.contains("panicked"), "{e}");
    assert!(
        e.contains("not-a-folder is a file, not a folder") && e.contains("creating its folder"),
        "{e}"
    );

    // Frames of another size than the model takes: both are named.
    let small = dir.join("small.steer");
    TinySteer::new(20).size(100, 34).write(&small);
    let out = dir.join("small.mp4");
    let o = movie(run, &small, &out, &["--split", "all"]);
    let e = stderr(&o);
    assert!(!o.status.success() && !e.contains("panicked"), "{e}");
    assert!(
        e.contains("small.steer") && e.contains("100×34") && e.contains("200×66"),
        "{e}"
    );
    assert!(e.contains(&run.display().to_string()), "{e}");
    assert!(!out.exists());

    // An extension ffmpeg is not asked to write.
    let o = movie(run, data, &dir.join("m.gif"), &[]);
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("m.gif") && e.contains("unsupported extension"),
        "{e}"
    );

    // A bad frame rate, before any work.
    let o = movie(run, data, &dir.join("m.mp4"), &["--fps", "0"]);
    assert!(!o.status.success() && stderr(&o).contains("--fps 0"));
}
