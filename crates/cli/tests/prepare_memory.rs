//! `steerlab prepare` streams a video: its peak anonymous memory (RssAnon, polled from
//! `/proc/PID/status`) on a video 4× longer stays within a small margin of the short one's.
//! The videos (640×360, 26 FPS, MPEG-4) and their steering logs are generated with ffmpeg;
//! without ffmpeg the test says so and passes (CI installs it).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

fn have_ffmpeg() -> bool {
    ["ffmpeg", "ffprobe"].iter().all(|p| {
        Command::new(p)
            .arg("-version")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    })
}

/// `dir/drive.mp4` of `secs` seconds and `dir/drive.csv` (timestamp_s,steering_deg at 26 Hz).
fn video(dir: &Path, secs: u32) {
    std::fs::create_dir_all(dir).unwrap();
    let st = Command::new("ffmpeg")
        .args(["-loglevel", "error", "-y", "-f", "lavfi", "-i"])
        .arg(format!("testsrc2=size=640x360:rate=26:duration={secs}"))
        .args(["-c:v", "mpeg4", "-q:v", "8", "-pix_fmt", "yuv420p"])
        .arg(dir.join("drive.mp4"))
        .status()
        .unwrap();
    assert!(st.success());
    let mut log = String::from("timestamp_s,steering_deg\n");
    for i in 0..secs * 26 + 1 {
        let t = i as f64 / 26.0;
        log += &format!("{t:.5},{:.3}\n", 30.0 * (t * 0.7).sin());
    }
    std::fs::write(dir.join("drive.csv"), log).unwrap();
}

/// Runs prepare on `dir/drive.mp4`; returns (peak RssAnon in KiB, frames written).
fn peak_rss_anon_kib(dir: &Path) -> (u64, u64) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_steerlab"))
        .args(["-q", "--threads", "1", "prepare", "--input"])
        .arg(dir.join("drive.mp4"))
        .args(["--block-s", "2", "--out"])
        .arg(dir.join("out.steer"))
        .env("RAYON_NUM_THREADS", "2")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let status_path = format!("/proc/{}/status", child.id());
    let mut peak = 0;
    while child.try_wait().unwrap().is_none() {
        if let Ok(s) = std::fs::read_to_string(&status_path) {
            if let Some(kb) = s
                .lines()
                .find(|l| l.starts_with("RssAnon:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<u64>().ok())
            {
                peak = peak.max(kb);
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ds = steerlab_data::SteerDataset::open(dir.join("out.steer")).unwrap();
    (peak, ds.len() as u64)
}

#[test]
fn prepare_memory_does_not_grow_with_video_length() {
    if !have_ffmpeg() {
        eprintln!("ffmpeg/ffprobe not installed: skipped");
        return;
    }
    let root = tempfile::tempdir().unwrap();
    let (short, long) = (root.path().join("short"), root.path().join("long"));
    video(&short, 15);
    video(&long, 60);
    let (a, na) = peak_rss_anon_kib(&short);
    let (b, nb) = peak_rss_anon_kib(&long);
    eprintln!(
        "prepare peak RssAnon: {na} frames {:.1} MiB, {nb} frames {:.1} MiB",
        a as f64 / 1024.0,
        b as f64 / 1024.0
    );
    assert!(nb >= 4 * na - 8, "{na} vs {nb} frames");
    // 4× the frames: growth allowed only for the labels (33 bytes a frame) and noise.
    assert!(
        (b as f64) <= a as f64 * 1.15 + 8.0 * 1024.0,
        "peak RssAnon grew from {a} KiB ({na} frames) to {b} KiB ({nb} frames)"
    );
}
