//! The prepare pipeline: time ranges, resampling, selection, splits and lanes end to end.

mod common;

use steerlab_data::prepare::{PrepareOptions, prepare};
use steerlab_data::select::SelectOptions;
use steerlab_data::{SplitOptions, SteerDataset};

#[test]
fn time_ranges_then_fps_then_selection() {
    let d = tempfile::tempdir().unwrap();
    // 60 frames at 10 FPS (6 s), steering sweeping −5 … +5°.
    common::csv_folder(d.path(), 60, "steering_deg", |i| {
        format!("{:.2}", (i as f64 / 6.0).sin() * 5.0)
    });
    std::fs::write(
        d.path().join("ranges.csv"),
        "start_s,end_s,label\n0.0,2.0,highway\n3.0,6.0,highway\n",
    )
    .unwrap();
    let out = d.path().join("x.steer");
    let opts = PrepareOptions {
        time_ranges: Some(d.path().join("ranges.csv")),
        fps: Some(5.0),
        split: SplitOptions {
            fractions: [0.5, 0.25, 0.25],
            block_s: 1.0,
        },
        ..Default::default()
    };
    let r = prepare(d.path(), &out, &opts, &|_, _| {}).unwrap();
    assert_eq!(r.read, 60);
    assert_eq!(r.after_time_ranges, 50); // [0, 2) and [3, 6)
    assert!((24..=26).contains(&r.after_fps), "{}", r.after_fps);
    let ds = SteerDataset::open(&out).unwrap();
    assert_eq!(ds.len(), r.after_fps);
    assert!(ds.timestamps_s().iter().all(|t| !(2.0..3.0).contains(t)));
    assert_eq!(r.split_counts.iter().sum::<usize>(), ds.len());
    assert!(
        r.split_counts.iter().all(|&c| c > 0),
        "{:?}",
        r.split_counts
    );
    assert_eq!(ds.meta().source_frame_size, Some([96, 60]));
    assert_eq!(ds.image(0).len(), 3 * 66 * 200);

    let sel = PrepareOptions {
        select: Some(SelectOptions {
            count: 12,
            min_gap_s: 0.25,
            ..SelectOptions::default()
        }),
        ..Default::default()
    };
    let r = prepare(d.path(), &out, &sel, &|_, _| {}).unwrap();
    assert_eq!(r.header.count, 12);
    let ds = SteerDataset::open(&out).unwrap();
    let t = ds.timestamps_s();
    assert!(t.windows(2).all(|w| w[1] - w[0] >= 0.25 - 1e-6), "{t:?}");
}

#[test]
fn failed_prepare_keeps_the_previous_output() {
    let d = tempfile::tempdir().unwrap();
    common::csv_folder(d.path(), 5, "steering_deg", |_| "1.0".into());
    let out = d.path().join("x.steer");
    prepare(d.path(), &out, &PrepareOptions::default(), &|_, _| {}).unwrap();
    let before = std::fs::read(&out).unwrap();
    std::fs::write(d.path().join("frames/000003.jpg"), b"broken").unwrap();
    assert!(prepare(d.path(), &out, &PrepareOptions::default(), &|_, _| {}).is_err());
    assert_eq!(
        std::fs::read(&out).unwrap(),
        before,
        "a failed run replaced the dataset"
    );
    let leftovers: Vec<_> = std::fs::read_dir(d.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn output_folder_is_created() {
    let d = tempfile::tempdir().unwrap();
    common::csv_folder(d.path(), 3, "steering_deg", |_| "0.5".into());
    let out = d.path().join("new/deeper/x.steer");
    prepare(d.path(), &out, &PrepareOptions::default(), &|_, _| {}).unwrap();
    assert_eq!(SteerDataset::open(&out).unwrap().len(), 3);
}
