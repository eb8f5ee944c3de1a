//! A folder of image frames with no label file: an unlabelled recording (only read by
//! [`super::read_unlabelled`], `steerlab prepare --unlabelled`).
//!
//! The frames are the image files directly in the folder (extensions [`IMAGE_EXTENSIONS`],
//! any case) in the natural order of their file names ([`natural_cmp`]: `frame2.jpg` before
//! `frame10.jpg`). Nothing says when a frame was taken, so frame `i` of that order is at
//! `i / fps` seconds, `fps` being [`ReaderOptions::source_fps`] (required). Steering is 0.0 for
//! every frame and the recording is marked unlabelled ([`Recording::labelled`]).

use std::cmp::Ordering;
use std::path::{Path, PathBuf};

use super::{Format, ImageRef, ReaderOptions, Recording, Sample, sequence_infos};
use crate::error::{DataError, Result};

/// Extensions of the image files taken as frames (the image formats steerlab decodes).
pub const IMAGE_EXTENSIONS: [&str; 3] = ["jpg", "jpeg", "png"];

/// Whether `path` has an image file extension ([`IMAGE_EXTENSIONS`]).
pub fn is_image(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// Natural order of two file names: runs of ASCII digits compare as numbers (`2` < `10`,
/// leading zeros ignored), everything else character by character; names equal that way are
/// ordered by their plain text, so the order is total.
///
/// ```
/// use std::cmp::Ordering;
/// use steerlab_data::readers::frames::natural_cmp;
/// assert_eq!(natural_cmp("frame2.jpg", "frame10.jpg"), Ordering::Less);
/// assert_eq!(natural_cmp("b1.png", "a9.png"), Ordering::Greater);
/// ```
pub fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (x, y) = (a.as_bytes(), b.as_bytes());
    let (mut i, mut j) = (0, 0);
    while i < x.len() && j < y.len() {
        if x[i].is_ascii_digit() && y[j].is_ascii_digit() {
            let run = |s: &[u8], mut k: usize| {
                let start = k;
                while k < s.len() && s[k].is_ascii_digit() {
                    k += 1;
                }
                (start, k)
            };
            let ((xs, xe), (ys, ye)) = (run(x, i), run(y, j));
            // Leading zeros do not count (but a run of zeros keeps its last one).
            let first = |s: &[u8], start: usize, end: usize| {
                let mut k = start;
                while k + 1 < end && s[k] == b'0' {
                    k += 1;
                }
                k
            };
            let (dx, dy) = (&x[first(x, xs, xe)..xe], &y[first(y, ys, ye)..ye]);
            let o = dx.len().cmp(&dy.len()).then_with(|| dx.cmp(dy));
            if o != Ordering::Equal {
                return o;
            }
            i = xe;
            j = ye;
        } else {
            if x[i] != y[j] {
                return x[i].cmp(&y[j]);
            }
            i += 1;
            j += 1;
        }
    }
    (x.len() - i).cmp(&(y.len() - j)).then_with(|| a.cmp(b))
}

/// The image files directly in `dir` ([`is_image`]), in natural order of their names.
pub fn images_in(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| DataError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && is_image(p))
        .collect();
    v.sort_by(|a, b| {
        let name = |p: &Path| {
            p.file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned()
        };
        natural_cmp(&name(a), &name(b))
    });
    Ok(v)
}

/// Reads the folder `dir` of image frames as an unlabelled recording; see the module docs.
pub fn read(dir: &Path, opts: &ReaderOptions) -> Result<Recording> {
    if !dir.is_dir() {
        return Err(DataError::io(
            dir,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such folder"),
        ));
    }
    let Some(fps) = opts.source_fps else {
        return Err(DataError::Invalid(format!(
            "{}: a folder of image frames without labels has no timestamps; pass --fps F to \
             time frame i (in file-name order) at i / F seconds",
            dir.display()
        )));
    };
    if !(fps.is_finite() && fps > 0.0) {
        return Err(DataError::option(
            "reader.source_fps",
            fps,
            "must be a positive number of frames per second",
        ));
    }
    let images = images_in(dir)?;
    if images.is_empty() {
        return Err(DataError::Format {
            path: dir.into(),
            message: format!(
                "no image frames in this folder (files ending in .{})",
                IMAGE_EXTENSIONS.join(", .")
            ),
        });
    }
    let samples: Vec<Sample> = images
        .into_iter()
        .enumerate()
        .map(|(i, p)| Sample {
            image: ImageRef::File(p),
            steering_deg: 0.0,
            timestamp_s: i as f64 / fps,
            sequence_id: 0,
            speed_mps: None,
            lanes: None,
            line: 0,
        })
        .collect();
    Ok(Recording {
        format: Format::Frames,
        label_file: dir.into(),
        description: format!(
            "unlabelled image frames {} ({} frames in file-name order at {fps} FPS, no steering)",
            dir.display(),
            samples.len()
        ),
        sequences: sequence_infos(&samples, &[]),
        samples,
        skipped: Vec::new(),
        video: None,
        labelled: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order() {
        let mut v = vec![
            "f10.jpg",
            "f2.jpg",
            "f1.jpg",
            "f002.png",
            "f0010.jpg",
            "g1.jpg",
            "f.jpg",
            "F3.jpg",
        ];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(
            v,
            [
                "F3.jpg",
                "f.jpg",
                "f1.jpg",
                "f2.jpg",
                "f002.png",
                "f0010.jpg",
                "f10.jpg",
                "g1.jpg"
            ]
        );
        assert_eq!(natural_cmp("a", "a"), Ordering::Equal);
        assert_eq!(natural_cmp("a1", "a1b"), Ordering::Less);
        assert_eq!(
            natural_cmp("99999999999999999999999", "100000000000000000000000"),
            Ordering::Less
        );
    }

    #[test]
    fn frames_timed_in_name_order() {
        let d = tempfile::tempdir().unwrap();
        for name in ["img10.png", "img9.png", "img1.png", "notes.txt"] {
            std::fs::write(d.path().join(name), b"x").unwrap();
        }
        let o = ReaderOptions {
            source_fps: Some(4.0),
            ..ReaderOptions::default()
        };
        let r = read(d.path(), &o).unwrap();
        assert!(!r.labelled);
        assert_eq!(r.format, Format::Frames);
        let names: Vec<String> = r
            .samples
            .iter()
            .map(|s| match &s.image {
                ImageRef::File(p) => p.file_name().unwrap().to_string_lossy().into_owned(),
                ImageRef::VideoFrame(_) => unreachable!(),
            })
            .collect();
        assert_eq!(names, ["img1.png", "img9.png", "img10.png"]);
        let ts: Vec<f64> = r.samples.iter().map(|s| s.timestamp_s).collect();
        assert_eq!(ts, [0.0, 0.25, 0.5]);
        assert!(r.samples.iter().all(|s| s.steering_deg == 0.0));

        let e = read(d.path(), &ReaderOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("--fps"), "{e}");
        let bad = ReaderOptions {
            source_fps: Some(0.0),
            ..ReaderOptions::default()
        };
        let e = read(d.path(), &bad).unwrap_err().to_string();
        assert!(e.contains("source_fps") && e.contains('0'), "{e}");
        let empty = tempfile::tempdir().unwrap();
        let e = read(empty.path(), &o).unwrap_err().to_string();
        assert!(e.contains("no image frames"), "{e}");
    }
}
