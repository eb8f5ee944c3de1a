//! Label files that append several recording sessions (Udacity's simulator appends
//! to `driving_log.csv` each time the user records) start a new sequence where the time goes
//! back or jumps forward by more than `session_gap_s`; nothing is dropped, and `prepare`
//! reports the sequences. Also: line numbers of CRLF files.

mod common;

use std::path::Path;

use steerlab_data::prepare::{PrepareOptions, prepare};
use steerlab_data::readers::{ReaderOptions, SESSION_GAP_S, SequenceStart, read_recording};
use steerlab_data::select::SelectOptions;
use steerlab_data::{DataError, Split, SplitOptions, SteerDataset};

fn write(p: &Path, s: &str) {
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(p, s).unwrap();
}

/// A Udacity folder: one session per `(start, frames)` (`start` in seconds of the day), 10 FPS,
/// all three camera images present.
fn udacity(dir: &Path, sessions: &[(u64, usize)]) -> usize {
    let mut log = String::new();
    let mut n = 0;
    for (s, &(start, frames)) in sessions.iter().enumerate() {
        for k in 0..frames {
            let ms = start * 1000 + 100 * k as u64;
            let (h, m, sec, milli) = (ms / 3_600_000, ms / 60_000 % 60, ms / 1000 % 60, ms % 1000);
            let stamp = format!("2016_12_01_{h:02}_{m:02}_{sec:02}_{milli:03}");
            let mut cells = Vec::new();
            for cam in ["center", "left", "right"] {
                let f = format!("{cam}_{stamp}.jpg");
                common::write_jpeg(&dir.join("IMG").join(&f), 64, 40, (s * 50 + k) as u8);
                cells.push(format!(r"C:\sim\IMG\{f}"));
            }
            let v = ((n as f64) * 0.3).sin() * 0.5;
            log += &format!("{},{},{},{v:.4},0.5,0,30\n", cells[0], cells[1], cells[2]);
            n += 1;
        }
    }
    write(&dir.join("driving_log.csv"), &log);
    n
}

/// Seconds of the day of `h:m:s`.
fn hms(h: u64, m: u64, s: u64) -> u64 {
    h * 3600 + m * 60 + s
}

#[test]
fn udacity_appended_sessions_become_sequences_and_nothing_is_dropped() {
    let d = tempfile::tempdir().unwrap();
    // Session 1 at 13:30:48, session 2 fourteen minutes later, session 3 before both (the
    // clock was set back between recordings).
    let n = udacity(
        d.path(),
        &[
            (hms(13, 30, 48), 12),
            (hms(13, 45, 0), 8),
            (hms(13, 0, 0), 6),
        ],
    );
    let r = read_recording(d.path(), None, &ReaderOptions::default()).unwrap();
    assert_eq!(r.samples.len(), n);
    assert!(r.skipped.is_empty(), "{:?}", r.skipped);
    let seq: Vec<u32> = r.samples.iter().map(|s| s.sequence_id).collect();
    let want: Vec<u32> = [0; 12].into_iter().chain([1; 8]).chain([2; 6]).collect();
    assert_eq!(seq, want);
    let q = &r.sequences;
    assert_eq!(q.len(), 3, "{q:?}");
    assert_eq!(
        q.iter()
            .map(|s| (s.sequence_id, s.first_sample, s.line, s.samples))
            .collect::<Vec<_>>(),
        vec![(0, 0, 1, 12), (1, 12, 13, 8), (2, 20, 21, 6)]
    );
    assert_eq!(q[0].start, SequenceStart::First);
    assert!(
        matches!(
            q[1].start,
            SequenceStart::Gap {
                previous_line: 12,
                ..
            }
        ),
        "{:?}",
        q[1].start
    );
    assert!(
        matches!(
            q[2].start,
            SequenceStart::TimeWentBack {
                previous_line: 20,
                ..
            }
        ),
        "{:?}",
        q[2].start
    );
    let text = q[2].to_string();
    assert!(
        text.contains("line 21") && text.contains("time went back") && text.contains("line 20"),
        "{text}"
    );
    assert!(q[1].to_string().contains("850.900 s after"), "{}", q[1]);

    // With --skip-bad the later sessions used to be dropped as out of order; now they stay.
    let skip = ReaderOptions {
        skip_bad: true,
        ..ReaderOptions::default()
    };
    let r = read_recording(d.path(), None, &skip).unwrap();
    assert_eq!((r.samples.len(), r.skipped.len()), (n, 0));

    // All three cameras: three samples of a row share a timestamp, and still one sequence.
    let all = ReaderOptions {
        camera: steerlab_data::readers::Camera::All,
        ..ReaderOptions::default()
    };
    let r = read_recording(d.path(), None, &all).unwrap();
    assert_eq!((r.samples.len(), r.sequences.len()), (3 * n, 3));
}

#[test]
fn sullychen_dated_sessions_split_and_duplicates_stay_errors() {
    let d = tempfile::tempdir().unwrap();
    for i in 0..6 {
        common::write_jpeg(&d.path().join(format!("{i}.jpg")), 64, 40, i);
    }
    let line = |i: usize, time: &str| format!("{i}.jpg 1.5,2018-07-01 {time}\n");
    let text = [
        line(0, "17:09:44:900"),
        line(1, "17:09:44:950"),
        line(2, "17:09:45:000"),
        // Appended earlier session.
        line(3, "09:00:00:000"),
        line(4, "09:00:00:050"),
        line(5, "09:00:00:100"),
    ]
    .concat();
    write(&d.path().join("data.txt"), &text);
    let r = read_recording(d.path(), None, &ReaderOptions::default()).unwrap();
    assert_eq!(r.samples.len(), 6);
    assert_eq!(
        r.sequences
            .iter()
            .map(|s| (s.line, s.samples))
            .collect::<Vec<_>>(),
        vec![(1, 3), (4, 3)]
    );
    // A repeated timestamp inside a session is still an error naming both lines.
    let dup = text.replace("09:00:00:100", "09:00:00:050");
    write(&d.path().join("data.txt"), &dup);
    let e = read_recording(d.path(), None, &ReaderOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("data.txt:6") && e.contains("not after") && e.contains("line 5"),
        "{e}"
    );
}

#[test]
fn generic_csv_without_sequence_id_splits_sessions_with_it_refuses() {
    let d = tempfile::tempdir().unwrap();
    // 0.0 … 0.4 s, then a 20 s gap, then back to 0.0 … 0.2 s.
    let times = [0.0, 0.1, 0.2, 0.3, 0.4, 20.4, 20.5, 0.0, 0.1, 0.2];
    let mut s = String::from("frame,timestamp_s,steering_deg\n");
    for (i, t) in times.iter().enumerate() {
        let name = format!("frames/{i:06}.jpg");
        common::write_jpeg(&d.path().join(&name), 96, 60, i as u8);
        s += &format!("{name},{t},{}\n", i as f64 - 4.0);
    }
    write(&d.path().join("labels.csv"), &s);
    let r = read_recording(d.path(), None, &ReaderOptions::default()).unwrap();
    assert_eq!(r.samples.len(), 10);
    let lines: Vec<u64> = r.sequences.iter().map(|q| q.line).collect();
    assert_eq!(lines, vec![2, 7, 9]);
    // A larger threshold keeps the gap inside one sequence; going back still splits.
    let wide = ReaderOptions {
        session_gap_s: 60.0,
        ..ReaderOptions::default()
    };
    let r = read_recording(d.path(), None, &wide).unwrap();
    assert_eq!(
        r.sequences.iter().map(|q| q.line).collect::<Vec<_>>(),
        vec![2, 9]
    );
    // Nonsense thresholds name the option, not a flag.
    for bad in [0.0, -1.0, f64::NAN] {
        let o = ReaderOptions {
            session_gap_s: bad,
            ..ReaderOptions::default()
        };
        let e = read_recording(d.path(), None, &o).unwrap_err();
        assert!(
            matches!(&e, DataError::InvalidOption { key, .. } if key == "reader.session_gap_s"),
            "{e}"
        );
    }
    assert_eq!(ReaderOptions::default().session_gap_s, SESSION_GAP_S);

    // With a `sequence_id` column the file says where sequences are: going back inside one
    // is an error.
    let with_ids = s
        .replace(
            "frame,timestamp_s,steering_deg",
            "frame,timestamp_s,steering_deg,sequence_id",
        )
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                l.to_string()
            } else {
                format!("{l},0")
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    write(&d.path().join("labels.csv"), &with_ids);
    let e = read_recording(d.path(), None, &ReaderOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("labels.csv:9") && e.contains("timestamps must increase"),
        "{e}"
    );
}

#[test]
fn prepare_reports_sequences_and_splits_and_selects_per_sequence() {
    let d = tempfile::tempdir().unwrap();
    // Two appended 3 s sessions over the same clock times (0 … 2.9 s twice).
    let mut s = String::from("frame,timestamp_s,steering_deg\n");
    for i in 0..60 {
        let name = format!("frames/{i:06}.jpg");
        common::write_jpeg(&d.path().join(&name), 96, 60, i as u8);
        let t = (i % 30) as f64 / 10.0;
        s += &format!("{name},{t:.1},{:.2}\n", ((i as f64) / 5.0).sin() * 5.0);
    }
    write(&d.path().join("labels.csv"), &s);
    let out = d.path().join("x.steer");
    let opts = PrepareOptions {
        split: SplitOptions {
            fractions: [0.5, 0.5, 0.0],
            block_s: 3.0,
        },
        ..Default::default()
    };
    let r = prepare(d.path(), &out, &opts, &|_, _| {}).unwrap();
    assert_eq!((r.read, r.header.count), (60, 60));
    assert_eq!(
        r.sequences
            .iter()
            .map(|q| (q.sequence_id, q.first_sample, q.line, q.samples))
            .collect::<Vec<_>>(),
        vec![(0, 0, 2, 30), (1, 30, 32, 30)]
    );
    // Each session is one 3 s block, so one session is train and the other val.
    let ds = SteerDataset::open(&out).unwrap();
    assert_eq!(ds.sequence_ids()[..30], [0; 30]);
    assert_eq!(ds.sequence_ids()[30..], [1; 30]);
    assert_eq!(ds.indices(Split::Train).len(), 30);
    assert_eq!(ds.indices(Split::Val).len(), 30);
    let sp = ds.splits();
    assert!(sp[..30].iter().all(|x| *x == sp[0]));
    assert!(sp[30..].iter().all(|x| *x != sp[0]));

    // Frames of different sequences never conflict under the gap: 1 s apart within each
    // 3 s session gives 3 frames each, 6 in all (one timeline would give 3).
    let sel = PrepareOptions {
        select: Some(SelectOptions {
            count: 6,
            min_gap_s: 1.0,
            ..SelectOptions::default()
        }),
        ..Default::default()
    };
    let r = prepare(d.path(), &out, &sel, &|_, _| {}).unwrap();
    assert_eq!(r.selection.as_ref().unwrap().max_possible, 6);
    assert_eq!(r.header.count, 6);
}

#[test]
fn crlf_and_lf_files_report_the_same_lines() {
    let d = tempfile::tempdir().unwrap();
    let mut lf = String::from("frame,timestamp_s,steering_deg\n");
    for i in 0..4 {
        let name = format!("frames/{i:06}.jpg");
        common::write_jpeg(&d.path().join(&name), 96, 60, i as u8);
        let v = if i == 1 {
            "NaN".to_string()
        } else {
            i.to_string()
        };
        lf += &format!("{name},{:.1},{v}\n", i as f64 / 10.0);
    }
    for (name, text) in [("LF", lf.clone()), ("CRLF", lf.replace('\n', "\r\n"))] {
        write(&d.path().join("labels.csv"), &text);
        let e = read_recording(d.path(), None, &ReaderOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("labels.csv:3:") && e.contains("NaN"),
            "{name}: {e}"
        );
        // And the lines of good rows (blank lines included).
        let good = text
            .replace("NaN", "1")
            .replacen("frames/000002", "\r\nframes/000002", 1);
        write(&d.path().join("labels.csv"), &good);
        let r = read_recording(d.path(), None, &ReaderOptions::default()).unwrap();
        let lines: Vec<u64> = r.samples.iter().map(|s| s.line).collect();
        assert_eq!(lines, vec![2, 3, 5, 6], "{name}");
    }

    // Udacity and time-range files too.
    let u = tempfile::tempdir().unwrap();
    udacity(u.path(), &[(hms(13, 30, 48), 4)]);
    let log = std::fs::read_to_string(u.path().join("driving_log.csv")).unwrap();
    let bad: Vec<String> = log
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 2 {
                l.replace(",0.5,0,30", ",0.5,0,fast")
            } else {
                l.into()
            }
        })
        .collect();
    for end in ["\n", "\r\n"] {
        write(&u.path().join("driving_log.csv"), &(bad.join(end) + end));
        let e = read_recording(u.path(), None, &ReaderOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("driving_log.csv:3:") && e.contains("speed"),
            "{end:?}: {e}"
        );
    }
    for end in ["\n", "\r\n"] {
        let p = d.path().join("ranges.csv");
        let text = ["start_s,end_s", "# comment", "0,1", "2,x"].join(end) + end;
        write(&p, &text);
        let e = steerlab_data::resample::read_time_ranges(&p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("ranges.csv:4:"), "{end:?}: {e}");
    }
}
