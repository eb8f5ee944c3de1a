//! Fixtures for tests and benchmarks (cargo feature `test-util`): small synthetic `.steer`
//! files written with [`SteerWriter`], one builder instead of a copy per test suite.
//!
//! [`TinySteer`] writes `frames` frames of `3 × height × width` bytes (default 3×66×200, the
//! models' input) at `fps` frames per second (default 10: frame `i` at `i · 0.1` s), one sequence, no speed,
//! no lanes, split with [`SplitOptions::default`] unless [`TinySteer::split`] says otherwise.
//! Each frame's pixels and steering angle come from functions of the frame index (defaults:
//! [`default_pixel`] and [`default_steering_deg`]); [`TinySteer::records`] replaces every label.
//! The same builder gives the same bytes, so checksums are stable between runs.
//!
//! ```
//! use steerlab_data::test_util::{TinySteer, tiny_steer};
//! let dir = tempfile::tempdir().unwrap();
//! // 40 frames, default everything.
//! let h = tiny_steer(&dir.path().join("a.steer"), 40);
//! assert_eq!(h.count, 40);
//! // 30 frames with every split present (0.5 s blocks), a steering ramp.
//! let ds = TinySteer::new(30)
//!     .split([0.6, 0.2, 0.2], 0.5)
//!     .steering(|i, _| i as f32 * 0.5)
//!     .open(&dir.path().join("b.steer"));
//! assert_eq!(ds.frame(4, false).steering_deg, 2.0);
//! ```
//!
//! Writing panics on an error (with the path in the message): these are fixtures, where a
//! failure is the test's failure.

use std::path::{Path, PathBuf};

use crate::preprocess::PreprocessConfig;
use crate::split::SplitOptions;
use crate::steer::{DatasetMeta, FrameRecord, SteerDataset, SteerHeader, SteerWriter};

/// Byte `k` (planar `[C][H][W]` index) of frame `i` by default: `(31·k + 97·i) mod 251`,
/// distinct per frame and position.
pub fn default_pixel(i: usize, k: usize) -> u8 {
    ((k * 31 + i * 97) % 251) as u8
}

/// The steering angle of frame `i` by default: `(i mod 7) − 3` degrees.
pub fn default_steering_deg(i: usize) -> f32 {
    (i % 7) as f32 - 3.0
}

type ImageFn<'a> = Box<dyn FnMut(usize, &mut [u8]) + 'a>;
type SteeringFn<'a> = Box<dyn FnMut(usize, &[u8]) -> f32 + 'a>;
type RecordFn<'a> = Box<dyn FnMut(usize, &[u8]) -> FrameRecord + 'a>;

/// A builder of a small synthetic `.steer` file; see the module docs.
pub struct TinySteer<'a> {
    frames: usize,
    width: u32,
    height: u32,
    fps: f64,
    split: SplitOptions,
    source: String,
    has_lanes: bool,
    image: ImageFn<'a>,
    steering: SteeringFn<'a>,
    records: Option<RecordFn<'a>>,
}

impl<'a> TinySteer<'a> {
    /// `frames` frames with the defaults of the module docs.
    pub fn new(frames: usize) -> Self {
        Self {
            frames,
            width: PreprocessConfig::default().width,
            height: PreprocessConfig::default().height,
            fps: 10.0,
            split: SplitOptions::default(),
            source: "test fixture".into(),
            has_lanes: false,
            image: Box::new(|i, img| {
                for (k, b) in img.iter_mut().enumerate() {
                    *b = default_pixel(i, k);
                }
            }),
            steering: Box::new(|i, _| default_steering_deg(i)),
            records: None,
        }
    }

    /// Frames of `width` × `height` pixels (3 channels).
    pub fn size(mut self, width: u32, height: u32) -> Self {
        self.width = width;
        self.height = height;
        self
    }

    /// Frame rate: frame `i` is at `i · (1 / fps)` seconds, so at 10 FPS the times are
    /// `i · 0.1` exactly as a loop `i as f64 * 0.1` gives them (ignored with
    /// [`TinySteer::records`]).
    pub fn fps(mut self, fps: f64) -> Self {
        self.fps = fps;
        self
    }

    /// Train / val / test `fractions` by blocks of `block_s` seconds.
    pub fn split(mut self, fractions: [f64; 3], block_s: f64) -> Self {
        self.split = SplitOptions { fractions, block_s };
        self
    }

    /// The header's source description (default `test fixture`).
    pub fn source(mut self, source: impl Into<String>) -> Self {
        self.source = source.into();
        self
    }

    /// Whether the file has a lanes section (the lanes come from [`TinySteer::records`]).
    pub fn has_lanes(mut self, has_lanes: bool) -> Self {
        self.has_lanes = has_lanes;
        self
    }

    /// Pixels of frame `i`: `f(i, image)` fills the zeroed planar `[C][H][W]` buffer.
    pub fn image(mut self, f: impl FnMut(usize, &mut [u8]) + 'a) -> Self {
        self.image = Box::new(f);
        self
    }

    /// Steering angle (degrees) of frame `i`: `f(i, image)`, given the frame's pixels.
    pub fn steering(mut self, f: impl FnMut(usize, &[u8]) -> f32 + 'a) -> Self {
        self.steering = Box::new(f);
        self
    }

    /// Every label of frame `i` (steering, time, sequence, speed, lanes): `f(i, image)`;
    /// replaces [`TinySteer::steering`] and [`TinySteer::fps`].
    pub fn records(mut self, f: impl FnMut(usize, &[u8]) -> FrameRecord + 'a) -> Self {
        self.records = Some(Box::new(f));
        self
    }

    /// Writes the file (its folder is created) and returns its header.
    ///
    /// # Panics
    ///
    /// When the writer fails (the message names `path`).
    pub fn write(mut self, path: &Path) -> SteerHeader {
        let prep = PreprocessConfig {
            width: self.width,
            height: self.height,
            ..PreprocessConfig::default()
        };
        let mut meta = DatasetMeta::yuv(prep, self.source.clone());
        meta.split = self.split.clone();
        meta.has_lanes = self.has_lanes;
        let mut img = vec![0u8; meta.frame_bytes()];
        let mut w = SteerWriter::create(path, meta).unwrap_or_else(|e| fail(path, e));
        for i in 0..self.frames {
            img.fill(0);
            (self.image)(i, &mut img);
            let rec = match self.records.as_mut() {
                Some(f) => f(i, &img),
                None => FrameRecord {
                    steering_deg: (self.steering)(i, &img),
                    timestamp_s: i as f64 * (1.0 / self.fps),
                    sequence_id: 0,
                    speed_mps: None,
                    lanes: None,
                },
            };
            w.push(&img, &rec).unwrap_or_else(|e| fail(path, e));
        }
        w.finish().unwrap_or_else(|e| fail(path, e))
    }

    /// Writes the file like [`TinySteer::write`] and opens it (fully verified).
    pub fn open(self, path: &Path) -> SteerDataset {
        self.write(path);
        SteerDataset::open(path).unwrap_or_else(|e| fail(path, e))
    }

    /// Writes the file as `name` in a new temporary folder and opens it; the folder lives as
    /// long as the returned guard.
    pub fn open_in_temp_dir(self, name: &str) -> (tempfile::TempDir, SteerDataset) {
        let dir = tempfile::tempdir().expect("a temporary folder");
        let ds = self.open(&dir.path().join(name));
        (dir, ds)
    }
}

fn fail(path: &Path, e: crate::DataError) -> ! {
    panic!("test fixture {}: {e}", path.display())
}

/// `frames` frames with every default of [`TinySteer`], written to `path`.
pub fn tiny_steer(path: &Path, frames: usize) -> SteerHeader {
    TinySteer::new(frames).write(path)
}

/// A fresh fixture folder `parent/prefix-<this process id>` for a test binary's shared
/// fixture (a `OnceLock` that no test can clean up after): any earlier folder of that name
/// is removed, and so is every `prefix-<pid>` folder (and its `.toml` sibling) left by a test
/// process that no longer runs (and their `prefix-<pid>.*` files), so repeated `cargo test` runs do not fill the disk with
/// studies of gigabytes each. Folders of processes still running are left alone.
pub fn fixture_dir(parent: &Path, prefix: &str) -> PathBuf {
    let own = std::process::id();
    if let Ok(entries) = std::fs::read_dir(parent) {
        for entry in entries.flatten() {
            let name = entry.file_name();
            let Some(rest) = name.to_str().and_then(|n| n.strip_prefix(prefix)) else {
                continue;
            };
            let Some(pid) = rest.strip_prefix('-') else {
                continue;
            };
            // `quick-123`, `quick-123.toml`, `quick-123.changed.toml`.
            let Ok(pid) = pid.split('.').next().unwrap_or(pid).parse::<u32>() else {
                continue;
            };
            if pid != own && !Path::new(&format!("/proc/{pid}")).exists() {
                let path = entry.path();
                let _ = std::fs::remove_dir_all(&path).or_else(|_| std::fs::remove_file(&path));
            }
        }
    }
    let dir = parent.join(format!("{prefix}-{own}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_and_options_reach_the_file() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.steer");
        let h = tiny_steer(&p, 12);
        assert_eq!((h.count, h.meta.width, h.meta.height), (12, 200, 66));
        let ds = SteerDataset::open(&p).unwrap();
        let f = ds.frame(9, false);
        assert_eq!(f.steering_deg, default_steering_deg(9));
        assert!((f.timestamp_s - 0.9).abs() < 1e-12);
        assert_eq!(f.image[5], default_pixel(9, 5));
        let bytes = std::fs::read(&p).unwrap();
        tiny_steer(&p, 12);
        assert_eq!(std::fs::read(&p).unwrap(), bytes, "deterministic");

        let ds = TinySteer::new(4)
            .size(8, 6)
            .fps(2.0)
            .split([1.0, 0.0, 0.0], 1.0)
            .source("custom")
            .image(|i, img| img[0] = i as u8 + 1)
            .steering(|_, img| f32::from(img[0]))
            .open(&d.path().join("b.steer"));
        assert_eq!(ds.meta().source, "custom");
        let f = ds.frame(3, false);
        assert_eq!((f.image.len(), f.image[0], f.image[1]), (144, 4, 0));
        assert_eq!((f.steering_deg, f.timestamp_s), (4.0, 1.5));
    }

    #[test]
    fn fixture_dir_removes_folders_of_finished_processes_only() {
        let d = tempfile::tempdir().unwrap();
        // pid 1 always runs; u32::MAX - 1 never does (above any pid_max).
        let live = d.path().join("quick-1");
        let dead = d.path().join(format!("quick-{}", u32::MAX - 1));
        let dead_toml = d
            .path()
            .join(format!("quick-{}.changed.toml", u32::MAX - 1));
        let other = d.path().join(format!("quicker-{}", u32::MAX - 1));
        for dir in [&live, &dead, &other] {
            std::fs::create_dir_all(dir.join("runs")).unwrap();
        }
        std::fs::write(&dead_toml, "x").unwrap();
        let own = fixture_dir(d.path(), "quick");
        assert_eq!(own, d.path().join(format!("quick-{}", std::process::id())));
        assert!(live.exists() && other.exists());
        assert!(!dead.exists() && !dead_toml.exists());
    }
}
