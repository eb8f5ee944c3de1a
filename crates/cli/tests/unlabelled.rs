//! Unlabelled recordings on the command line: `steerlab prepare --unlabelled` on a video with
//! no steering log and on a folder of image frames with no label file, `steerlab inspect` of
//! the result, and the errors around the flag. The video is encoded with ffmpeg, which must be
//! installed (as for `drive.rs` and `movie.rs`: this fails, not skips, without it).

use std::path::Path;

use assert_cmd::Command;
use predicates::prelude::*;
use predicates::str::contains;
use steerlab_data::SteerDataset;

fn steerlab() -> Command {
    let mut c = Command::cargo_bin("steerlab").unwrap();
    c.arg("-q");
    c
}

/// `n` 320×200 PNG frames `frame_<i>.png`, i = 1…n (unpadded, so the natural order of the
/// names is not their text order), frame i a flat grey of level 20·i.
fn frame_folder(dir: &Path, n: u8) {
    std::fs::create_dir_all(dir).unwrap();
    for i in 1..=n {
        let g = 20 * i;
        image::RgbImage::from_pixel(320, 200, image::Rgb([g, g, g]))
            .save(dir.join(format!("frame_{i}.png")))
            .unwrap();
    }
}

/// Runs prepare with `args` and returns stderr, asserting failure, no panic and no output file.
fn prepare_fails(input: &Path, args: &[&str], out: &Path) -> String {
    let o = steerlab()
        .args(["prepare", "--input"])
        .arg(input)
        .args(args)
        .arg("--out")
        .arg(out)
        .assert()
        .failure()
        .get_output()
        .clone();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!err.contains("panicked"), "panic: {err}");
    assert!(!out.exists(), "a failed prepare left {}", out.display());
    err
}

fn inspect_says_unlabelled(data: &Path) {
    Command::cargo_bin("steerlab")
        .unwrap()
        .arg("inspect")
        .arg(data)
        .assert()
        .success()
        .stdout(
            contains("labels     none (unlabelled recording: steering is not recorded)")
                .and(contains("steering histogram").not())
                .and(contains("steering   min").not())
                .and(contains("preview:")),
        );
}

#[test]
fn video_without_steering_log() {
    let d = tempfile::tempdir().unwrap();
    let video = d.path().join("drive.mp4");
    let st = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-f", "lavfi", "-i"])
        .arg("testsrc=size=320x200:rate=10:duration=2")
        .args(["-pix_fmt", "yuv420p"])
        .arg(&video)
        .status()
        .expect("ffmpeg must be installed for this test");
    assert!(st.success(), "ffmpeg could not encode the test video");
    let out = d.path().join("drive.steer");

    // Without the flag: no steering log, and the error says how to go without one.
    let err = prepare_fails(&video, &[], &out);
    assert!(
        err.contains("no steering log") && err.contains("--unlabelled"),
        "{err}"
    );

    Command::cargo_bin("steerlab")
        .unwrap()
        .args(["prepare", "--unlabelled", "--block-s", "0.5", "--input"])
        .arg(&video)
        .arg("--out")
        .arg(&out)
        .assert()
        .success()
        .stdout(
            contains("20 read")
                .and(contains("20 written"))
                .and(contains("labels: none (unlabelled recording"))
                .and(contains("selected").not()),
        );
    let ds = SteerDataset::open(&out).unwrap();
    assert!(!ds.is_labelled());
    assert!(!ds.meta().labelled);
    assert_eq!(ds.len(), 20);
    assert_eq!(ds.meta().source_frame_size, Some([320, 200]));
    for (i, t) in ds.timestamps_s().iter().enumerate() {
        assert!((t - i as f64 / 10.0).abs() < 1e-9, "frame {i} at {t} s");
    }
    assert!(ds.steering_deg().iter().all(|&s| s == 0.0));
    // Time-block splits as for labelled data: 2 s in 0.5 s blocks.
    let splits: std::collections::BTreeSet<_> = ds.splits().iter().collect();
    assert!(splits.len() >= 2, "{splits:?}");
    inspect_says_unlabelled(&out);

    // Uniform subsampling works: --fps 5 keeps every other frame.
    let half = d.path().join("half.steer");
    steerlab()
        .args(["prepare", "--unlabelled", "--fps", "5", "--input"])
        .arg(&video)
        .arg("--out")
        .arg(&half)
        .assert()
        .success();
    let h = SteerDataset::open(&half).unwrap();
    assert!(!h.is_labelled());
    assert_eq!(h.len(), 10);
}

#[test]
fn frame_folder_without_labels() {
    let d = tempfile::tempdir().unwrap();
    let frames = d.path().join("frames");
    frame_folder(&frames, 12);
    let out = d.path().join("frames.steer");
    Command::cargo_bin("steerlab")
        .unwrap()
        .args(["prepare", "--unlabelled", "--fps", "10", "--block-s", "0.3"])
        .arg("--input")
        .arg(&frames)
        .arg("--out")
        .arg(&out)
        .assert()
        .success()
        .stdout(contains("12 written").and(contains("labels: none")));
    let ds = SteerDataset::open(&out).unwrap();
    assert!(!ds.is_labelled());
    assert_eq!(ds.len(), 12);
    assert_eq!(ds.meta().source_frame_size, Some([320, 200]));
    for (k, t) in ds.timestamps_s().iter().enumerate() {
        assert!((t - k as f64 / 10.0).abs() < 1e-9, "frame {k} at {t} s");
        // Natural order of the names: frame k of the file is frame_{k+1}.png, grey 20·(k+1),
        // so its Y plane is that level (full-range BT.601: Y of a grey is the grey).
        let y = ds.image(k)[0] as i32;
        assert!((y - 20 * (k as i32 + 1)).abs() <= 1, "frame {k}: Y {y}");
    }
    assert!(ds.steering_deg().iter().all(|&s| s == 0.0));
    inspect_says_unlabelled(&out);
}

#[test]
fn unlabelled_errors() {
    let d = tempfile::tempdir().unwrap();
    let frames = d.path().join("frames");
    frame_folder(&frames, 4);
    let out = d.path().join("x.steer");

    // A folder with no labels file, without the flag: today's error, pointing at the flag.
    let err = prepare_fails(&frames, &[], &out);
    assert!(
        err.contains("no recording found") && err.contains("--unlabelled"),
        "{err}"
    );

    // Selection by steering variation needs labels.
    let err = prepare_fails(
        &frames,
        &["--unlabelled", "--fps", "10", "--select", "2"],
        &out,
    );
    assert!(
        err.contains("--select 2 with --unlabelled")
            && err.contains("needs steering labels")
            && err.contains("--fps"),
        "{err}"
    );

    // A frame folder has no timestamps: --fps is required.
    let err = prepare_fails(&frames, &["--unlabelled"], &out);
    assert!(
        err.contains("--fps") && err.contains("no timestamps") && err.contains("frames"),
        "{err}"
    );

    // A steering log contradicts --unlabelled.
    let err = prepare_fails(
        &frames,
        &["--unlabelled", "--fps", "10", "--steering-log", "log.csv"],
        &out,
    );
    assert!(err.contains("--steering-log"), "{err}");

    // An empty folder is no unlabelled recording either.
    let empty = d.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let err = prepare_fails(&empty, &["--unlabelled", "--fps", "10"], &out);
    assert!(err.contains("no unlabelled recording found"), "{err}");
}

/// `steerlab train --adapt coral` adapts to an unlabelled recording (CORAL reads no target
/// label), resumes with it, and a label-using method (joint training) refuses it by name.
#[test]
fn train_adapts_to_an_unlabelled_recording_and_joint_refuses_it() {
    let d = tempfile::tempdir().unwrap();
    let frames = d.path().join("frames");
    frame_folder(&frames, 12);
    let target = d.path().join("video.steer");
    steerlab()
        .args(["prepare", "--unlabelled", "--fps", "10", "--block-s", "0.3"])
        .arg("--input")
        .arg(&frames)
        .arg("--out")
        .arg(&target)
        .assert()
        .success();
    let source = d.path().join("source.steer");
    // 4 s at 10 FPS in the default 30 s blocks: every source frame is a train frame.
    steerlab_data::test_util::TinySteer::new(40).write(&source);
    let train = |method: &str, run: &Path, epochs: &str| {
        let mut c = steerlab();
        c.args([
            "--threads",
            "1",
            "train",
            "--arch",
            "pilotnet",
            "--device",
            "cpu",
        ])
        .args(["--epochs", epochs, "--batch", "8", "--adapt", method])
        .arg("--data")
        .arg(&source)
        .arg("--target")
        .arg(&target)
        .arg("--out")
        .arg(run);
        c.assert()
    };

    let run = d.path().join("coral");
    train("coral", &run, "1").success();
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(
        config.contains("[target]")
            && config.contains("video.steer")
            && config.contains("method = \"coral\""),
        "{config}"
    );
    let metrics = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert_eq!(metrics.lines().count(), 2, "{metrics}");
    // Resuming a finished run reopens its target from config.toml and trains nothing more.
    steerlab()
        .args(["--threads", "1", "train", "--device", "cpu", "--resume"])
        .arg(&run)
        .assert()
        .success();
    let after = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert_eq!(after, metrics);

    let joint = d.path().join("joint");
    let out = train("joint", &joint, "1").failure().get_output().clone();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("video.steer")
            && err.contains("no steering labels")
            && !err.contains("panicked"),
        "{err}"
    );

    // --target without a method says which flag is missing.
    let out = steerlab()
        .args(["train", "--arch", "pilotnet", "--device", "cpu", "--data"])
        .arg(&source)
        .arg("--target")
        .arg(&target)
        .arg("--out")
        .arg(d.path().join("none"))
        .assert()
        .failure()
        .get_output()
        .clone();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--adapt"), "{err}");
}
