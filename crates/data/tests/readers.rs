//! Each reader's unit and sign conversion on a fixture, format detection, and bad input.

mod common;

use std::path::Path;

use steerlab_data::readers::{
    Camera, Format, ImageRef, ReaderOptions, detect_format, read_recording,
};

fn opts() -> ReaderOptions {
    ReaderOptions::default()
}

#[test]
fn csv_steering_deg_is_read_as_is() {
    let d = tempfile::tempdir().unwrap();
    common::csv_folder(d.path(), 3, "steering_deg", |i| {
        format!("{}", i as f64 - 1.0)
    });
    let r = read_recording(d.path(), None, &opts()).unwrap();
    assert_eq!(r.format, Format::Csv);
    let s: Vec<f32> = r.samples.iter().map(|s| s.steering_deg).collect();
    assert_eq!(s, vec![-1.0, 0.0, 1.0]);
    assert_eq!(r.samples[2].timestamp_s, 0.2);
    assert_eq!(r.samples[0].speed_mps, Some(25.0));
    assert_eq!(r.samples[1].line, 3);
}

#[test]
fn csv_steering_rad_is_converted_to_degrees() {
    let d = tempfile::tempdir().unwrap();
    common::csv_folder(d.path(), 2, "steering_rad", |_| "0.1".into());
    let r = read_recording(d.path(), None, &opts()).unwrap();
    assert!((r.samples[0].steering_deg - 5.729_578).abs() < 1e-4);
}

#[test]
fn csv_steering_norm_needs_and_uses_the_range() {
    let d = tempfile::tempdir().unwrap();
    common::csv_folder(d.path(), 2, "steering_norm", |_| "-0.5".into());
    let e = read_recording(d.path(), None, &opts())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("--norm-range-deg") && e.contains("labels.csv"),
        "{e}"
    );
    let o = ReaderOptions {
        norm_range_deg: Some(30.0),
        ..opts()
    };
    let r = read_recording(d.path(), None, &o).unwrap();
    assert_eq!(r.samples[0].steering_deg, -15.0);
}

fn write(p: &Path, s: &str) {
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(p, s).unwrap();
}

#[test]
fn sullychen_both_variants_are_negated_degrees() {
    let d = tempfile::tempdir().unwrap();
    for i in 0..3 {
        common::write_jpeg(&d.path().join(format!("{i}.jpg")), 64, 40, i);
    }
    write(
        &d.path().join("data.txt"),
        "0.jpg 3.24\n1.jpg -1.5\n2.jpg 0.0\n",
    );
    let e = read_recording(d.path(), None, &opts())
        .unwrap_err()
        .to_string();
    assert!(e.contains("--source-fps"), "{e}");
    let o = ReaderOptions {
        source_fps: Some(20.0),
        ..opts()
    };
    let r = read_recording(d.path(), None, &o).unwrap();
    assert_eq!(r.format, Format::SullyChen);
    assert_eq!(r.samples[0].steering_deg, -3.24);
    assert_eq!(r.samples[1].steering_deg, 1.5);
    assert!((r.samples[2].timestamp_s - 0.1).abs() < 1e-12);

    write(
        &d.path().join("data.txt"),
        "0.jpg 3.24,2018-07-01 17:09:44:912\n1.jpg 2.0,2018-07-01 17:09:44:962\n2.jpg 1.0,2018-07-01 17:09:45:012\n",
    );
    let r = read_recording(d.path(), None, &opts()).unwrap();
    assert_eq!(r.samples[0].steering_deg, -3.24);
    let dt = r.samples[2].timestamp_s - r.samples[0].timestamp_s;
    assert!((dt - 0.1).abs() < 1e-6, "{dt}");
}

#[test]
fn udacity_windows_paths_sign_ratio_cameras_and_speed() {
    let d = tempfile::tempdir().unwrap();
    let names = ["center", "left", "right"];
    let mut log = String::from("center,left,right,steering,throttle,brake,speed\n");
    for k in 0..2 {
        let stamp = format!("2016_12_01_13_30_48_{:03}", 287 + 100 * k);
        let mut cells = Vec::new();
        for n in names {
            let f = format!("{n}_{stamp}.jpg");
            common::write_jpeg(&d.path().join("IMG").join(&f), 64, 40, k as u8);
            cells.push(format!(r"C:\Users\me\sim\IMG\{f}"));
        }
        log += &format!("{}, {}, {},0.1,0.5,0,30\n", cells[0], cells[1], cells[2]);
    }
    write(&d.path().join("driving_log.csv"), &log);
    let r = read_recording(d.path(), None, &opts()).unwrap();
    assert_eq!(r.format, Format::Udacity);
    assert_eq!(r.samples.len(), 2);
    // 0.1 normalised, positive right → −0.1 × 25° road wheel × 15 = −37.5 steering-wheel degrees.
    assert!((r.samples[0].steering_deg + 37.5).abs() < 1e-4);
    assert!((r.samples[1].timestamp_s - 0.1).abs() < 1e-6);
    assert!((r.samples[0].speed_mps.unwrap() - 13.4112).abs() < 1e-3);
    let ImageRef::File(p) = &r.samples[0].image else {
        panic!()
    };
    assert!(p.ends_with("IMG/center_2016_12_01_13_30_48_287.jpg"));

    let all = ReaderOptions {
        camera: Camera::All,
        ..opts()
    };
    let r = read_recording(d.path(), None, &all).unwrap();
    assert_eq!(r.samples.len(), 6);
    // Left camera: v + 0.2 → steer further right (more negative); right camera: v − 0.2.
    assert!((r.samples[1].steering_deg + 112.5).abs() < 1e-3);
    assert!((r.samples[2].steering_deg - 37.5).abs() < 1e-3);
}

#[test]
fn detection_reports_ambiguity_and_absence() {
    let d = tempfile::tempdir().unwrap();
    let e = detect_format(d.path()).unwrap_err().to_string();
    assert!(e.contains("labels.csv") && e.contains("data.txt"), "{e}");
    write(&d.path().join("labels.csv"), "frame,steering_deg\n");
    write(&d.path().join("data.txt"), "");
    let e = detect_format(d.path()).unwrap_err().to_string();
    assert!(
        e.contains("ambiguous")
            && e.contains("labels.csv (csv)")
            && e.contains("data.txt (sullychen)"),
        "{e}"
    );
}

#[test]
fn video_frames_are_aligned_to_the_log_and_gaps_dropped() {
    if !common::have_ffmpeg() {
        eprintln!("skipped: ffmpeg/ffprobe not installed (CI installs them)");
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let video = d.path().join("drive.mp4");
    let st = std::process::Command::new("ffmpeg")
        .args([
            "-v",
            "error",
            "-f",
            "lavfi",
            "-i",
            "testsrc=size=96x60:rate=10:duration=2",
        ])
        .args(["-pix_fmt", "yuv420p"])
        .arg(&video)
        .status()
        .unwrap();
    assert!(st.success());
    // Log at 20 Hz with a hole from 1.0 to 1.5 s; steering = 10 · t.
    let mut log = String::from("timestamp_s,steering_deg\n");
    for k in 0..=40 {
        let t = k as f64 * 0.05;
        if (1.0..1.5).contains(&t) {
            continue;
        }
        log += &format!("{t:.2},{:.3}\n", 10.0 * t);
    }
    write(&d.path().join("drive.csv"), &log);
    let o = ReaderOptions {
        max_gap_s: 0.12,
        ..opts()
    };
    let r = read_recording(d.path(), None, &o).unwrap();
    assert_eq!(r.format, Format::Video);
    let info = r.video.as_ref().unwrap();
    assert_eq!((info.width, info.height, info.frames), (96, 60, 20));
    // Frames at 1.1, 1.2 and 1.3 s are > 0.12 s from any log sample.
    assert_eq!(r.skipped.len(), 3, "{:?}", r.skipped);
    for s in &r.samples {
        assert!(
            (s.steering_deg as f64 - 10.0 * s.timestamp_s).abs() < 0.6,
            "{s:?}"
        );
    }
    // And the whole pipeline decodes the frames.
    let out = d.path().join("v.steer");
    let rep = steerlab_data::prepare::prepare(
        d.path(),
        &out,
        &steerlab_data::prepare::PrepareOptions {
            reader: o.clone(),
            ..Default::default()
        },
        &|_, _| {},
    )
    .unwrap();
    assert_eq!(rep.header.count, 17);
    assert_eq!(rep.frame_size, (96, 60));
}
