//! Unlabelled recordings through `prepare`: a folder of image frames and a video without a
//! steering log become `.steer` files marked unlabelled, with steering 0.0.

mod common;

use steerlab_data::prepare::{PrepareOptions, prepare};
use steerlab_data::readers::{Format, ReaderOptions, read_recording, read_unlabelled};
use steerlab_data::select::SelectOptions;
use steerlab_data::{SplitOptions, SteerDataset};

/// `n` 96×60 JPEG frames named `f<i>.jpg` (no zero padding: name order is not text order).
fn frames(dir: &std::path::Path, n: usize) {
    for i in 0..n {
        common::write_jpeg(&dir.join(format!("f{i}.jpg")), 96, 60, i as u8);
    }
}

fn unlabelled(fps: Option<f64>) -> PrepareOptions {
    PrepareOptions {
        unlabelled: true,
        fps,
        split: SplitOptions {
            fractions: [0.5, 0.25, 0.25],
            block_s: 0.5,
        },
        ..Default::default()
    }
}

#[test]
fn frame_folder_is_timed_in_name_order_and_split_by_time() {
    let d = tempfile::tempdir().unwrap();
    frames(d.path(), 24);
    let out = d.path().join("u.steer");
    let r = prepare(d.path(), &out, &unlabelled(Some(8.0)), &|_, _| {}).unwrap();
    assert_eq!((r.read, r.after_fps, r.header.count), (24, 24, 24));
    assert!(!r.header.meta.labelled);
    assert_eq!(r.frame_size, (96, 60));
    let ds = SteerDataset::open(&out).unwrap();
    assert!(!ds.is_labelled());
    assert!(ds.steering_deg().iter().all(|&s| s == 0.0));
    for (i, t) in ds.timestamps_s().iter().enumerate() {
        assert!((t - i as f64 / 8.0).abs() < 1e-12, "frame {i} at {t}");
    }
    assert!(
        r.split_counts.iter().all(|&c| c > 0),
        "{:?}",
        r.split_counts
    );
    // The 11th frame is f10.jpg (natural order; in text order it would be f2.jpg).
    let direct = {
        let mut p = steerlab_data::Preprocessor::new();
        let img = image::open(d.path().join("f10.jpg")).unwrap().to_rgb8();
        p.prepare(&img, &steerlab_data::PreprocessConfig::default())
    };
    assert_eq!(ds.image(10), direct.as_slice());

    // --source-fps times the frames, --fps resamples them.
    let half = d.path().join("half.steer");
    let o = PrepareOptions {
        reader: ReaderOptions {
            source_fps: Some(8.0),
            ..ReaderOptions::default()
        },
        ..unlabelled(Some(4.0))
    };
    let r = prepare(d.path(), &half, &o, &|_, _| {}).unwrap();
    assert_eq!((r.read, r.after_fps), (24, 12));
    assert!(!SteerDataset::open(&half).unwrap().is_labelled());
}

#[test]
fn unlabelled_errors_are_clear() {
    let d = tempfile::tempdir().unwrap();
    frames(d.path(), 4);
    let out = d.path().join("u.steer");
    let e = prepare(d.path(), &out, &unlabelled(None), &|_, _| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("--fps") && e.contains("timestamps"), "{e}");
    let sel = PrepareOptions {
        select: Some(SelectOptions {
            count: 2,
            ..SelectOptions::default()
        }),
        ..unlabelled(Some(10.0))
    };
    let e = prepare(d.path(), &out, &sel, &|_, _| {})
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("select") && e.contains("needs steering labels") && e.contains("--fps"),
        "{e}"
    );
    let e = prepare(d.path(), &out, &unlabelled(Some(-1.0)), &|_, _| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("fps = -1"), "{e}");
    let log = ReaderOptions {
        steering_log: Some(d.path().join("log.csv")),
        source_fps: Some(10.0),
        ..ReaderOptions::default()
    };
    let e = read_unlabelled(d.path(), None, &log)
        .unwrap_err()
        .to_string();
    assert!(e.contains("--steering-log"), "{e}");
    let e = read_unlabelled(d.path(), Some(Format::Csv), &ReaderOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("format csv"), "{e}");
    let e = read_recording(d.path(), Some(Format::Frames), &ReaderOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("--unlabelled"), "{e}");
    assert!(!out.exists());

    // Without the flag the folder is no recording, and the error says what to pass.
    let e = read_recording(d.path(), None, &ReaderOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no recording found") && e.contains("--unlabelled"),
        "{e}"
    );
}

#[test]
fn video_without_log() {
    if !common::have_ffmpeg() {
        eprintln!("skipped: ffmpeg/ffprobe not installed (CI installs them)");
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let video = d.path().join("drive.mp4");
    let st = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-f", "lavfi", "-i"])
        .arg("testsrc=size=96x60:rate=10:duration=2")
        .args(["-pix_fmt", "yuv420p"])
        .arg(&video)
        .status()
        .unwrap();
    assert!(st.success());
    // Labelled reading wants a log, and says how to do without.
    let e = read_recording(&video, None, &ReaderOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no steering log") && e.contains("--unlabelled"),
        "{e}"
    );
    let rec = read_unlabelled(d.path(), None, &ReaderOptions::default()).unwrap();
    assert!(!rec.labelled);
    assert_eq!(rec.samples.len(), 20);
    let out = d.path().join("v.steer");
    let r = prepare(&video, &out, &unlabelled(None), &|_, _| {}).unwrap();
    assert_eq!(r.header.count, 20);
    let ds = SteerDataset::open(&out).unwrap();
    assert!(!ds.is_labelled());
    for (i, t) in ds.timestamps_s().iter().enumerate() {
        assert!((t - i as f64 / 10.0).abs() < 1e-12, "frame {i} at {t}");
    }
}
