//! A video file and a steering log: the form of most real recordings (the paper's 26 FPS
//! Australian drives).
//!
//! The video is decoded by the `ffmpeg` program as a subprocess (raw RGB frames over a pipe;
//! `ffprobe` gives size and frame rate). Frame `i` is at `i / fps` seconds (constant frame
//! rate, the rate ffprobe reports as average). The log is a CSV with the header
//! `timestamp_s,steering_deg` (seconds from the start of the video; steering-wheel degrees,
//! positive = left). Each frame's angle is linearly interpolated between the log samples around
//! it; frames whose nearest log sample is farther than `--max-gap-s` (default 0.1 s), or that
//! lie outside the log, are dropped and counted.
//!
//! The input is the video file (log: `--steering-log`, else `<stem>.csv` beside it) or a folder
//! holding one video (log: `--steering-log`, `<stem>.csv` or `steering.csv`).
//!
//! Without a log, [`read_unlabelled`] reads every frame as an unlabelled recording
//! (`steerlab prepare --unlabelled`): same decoding and timing, steering 0.0.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};

use image::RgbImage;

use super::{Format, ImageRef, ReaderOptions, Recording, Sample, Skipped, parse_angle};
use crate::error::{DataError, Result};
use crate::process::{CommandError, FrameCount, ProbeError, Program, StreamProblem, probe_video};

/// What ffprobe says of a video ([`probe`]): the one [`crate::process::VideoInfo`].
pub use crate::process::VideoInfo;

/// Video files in a folder, sorted.
pub fn videos_in(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| DataError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && super::is_video(p))
        .collect();
    v.sort();
    Ok(v)
}

/// The error of an external program (`ffmpeg`, `ffprobe`) that is missing or cannot be
/// started: the install hint when it is not there, else the operating system's error.
fn external(e: CommandError) -> DataError {
    let program = e.program().to_string();
    let message = match e {
        CommandError::Start { source, .. } if source.kind() != std::io::ErrorKind::NotFound => {
            source.to_string()
        }
        CommandError::NotFound { .. } | CommandError::Start { .. } => format!(
            "`{program}` is not installed or not on PATH; video input needs it (e.g. `apt-get install ffmpeg`)"
        ),
        e @ CommandError::Exited { .. } => e.to_string(),
    };
    DataError::External { program, message }
}

/// A video that cannot be read.
fn bad_video(path: &Path, message: &str) -> DataError {
    DataError::Image {
        path: path.into(),
        message: message.into(),
        referenced_by: None,
    }
}

/// The reader's text of a failed [`probe_video`].
fn probe_error(path: &Path, e: ProbeError) -> DataError {
    match e {
        ProbeError::Command(CommandError::Exited { stderr, .. }) => bad_video(
            path,
            &format!("ffprobe cannot read this video: {}", stderr.trim()),
        ),
        ProbeError::Command(e) => external(e),
        ProbeError::Output {
            problem: StreamProblem::NoField("height"),
            ..
        } => bad_video(path, "no video stream (height unknown)"),
        ProbeError::Output { .. } => bad_video(path, "no video stream (width unknown)"),
    }
}

/// Runs ffprobe on `path` (frames counted as packets: 0 when ffprobe gives no count); the
/// video must state a frame rate ([`VideoInfo::frame_rate`]).
pub fn probe(path: &Path) -> Result<VideoInfo> {
    let ffprobe = Program::find("ffprobe", None).map_err(external)?;
    let info =
        probe_video(&ffprobe, path, FrameCount::Packets).map_err(|e| probe_error(path, e))?;
    frame_rate(&info)?;
    Ok(info)
}

/// The frame rate frame `i` is timed by (`i / fps` seconds).
fn frame_rate(info: &VideoInfo) -> Result<f64> {
    info.frame_rate()
        .ok_or_else(|| bad_video(&info.path, "frame rate unknown"))
}

/// Sequential decoder of a video's frames as RGB images.
pub struct VideoFrames {
    child: Child,
    width: u32,
    height: u32,
    next: u64,
    path: PathBuf,
}

impl VideoFrames {
    /// Starts `ffmpeg` decoding `info.path`.
    pub fn open(info: &VideoInfo) -> Result<Self> {
        let ffmpeg = Program::find("ffmpeg", None).map_err(external)?;
        let mut cmd = ffmpeg.command();
        cmd.args(["-v", "error", "-nostdin", "-i"])
            .arg(&info.path)
            .args([
                "-map",
                "0:v:0",
                "-vsync",
                "passthrough",
                "-f",
                "rawvideo",
                "-pix_fmt",
                "rgb24",
                "-",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let child = ffmpeg.spawn(&mut cmd).map_err(external)?;
        Ok(Self {
            child,
            width: info.width,
            height: info.height,
            next: 0,
            path: info.path.clone(),
        })
    }

    /// The next frame (index, image), or `None` at the end of the video.
    pub fn next_frame(&mut self) -> Result<Option<(u64, RgbImage)>> {
        let n = self.width as usize * self.height as usize * 3;
        let mut buf = vec![0u8; n];
        let out = self.child.stdout.as_mut().expect("piped");
        let mut got = 0;
        while got < n {
            match out.read(&mut buf[got..]) {
                Ok(0) => break,
                Ok(k) => got += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(DataError::io(&self.path, e)),
            }
        }
        if got == 0 {
            let status = self
                .child
                .wait()
                .map_err(|e| DataError::io(&self.path, e))?;
            if !status.success() {
                let mut err = String::new();
                if let Some(mut e) = self.child.stderr.take() {
                    let _ = e.read_to_string(&mut err);
                }
                return Err(DataError::External {
                    program: "ffmpeg".into(),
                    message: format!("decoding {} failed: {}", self.path.display(), err.trim()),
                });
            }
            return Ok(None);
        }
        if got < n {
            return Err(DataError::Image {
                path: self.path.clone(),
                message: format!("frame {} is truncated ({got} of {n} bytes)", self.next),
                referenced_by: None,
            });
        }
        let i = self.next;
        self.next += 1;
        Ok(Some((
            i,
            RgbImage::from_raw(self.width, self.height, buf).expect("size"),
        )))
    }
}

impl Drop for VideoFrames {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn find_log(input: &Path, video: &Path, opts: &ReaderOptions) -> Result<PathBuf> {
    if let Some(p) = &opts.steering_log {
        return Ok(p.clone());
    }
    let stem_csv = video.with_extension("csv");
    let mut tried = vec![stem_csv.clone()];
    if stem_csv.is_file() {
        return Ok(stem_csv);
    }
    if input.is_dir() {
        let s = input.join("steering.csv");
        if s.is_file() {
            return Ok(s);
        }
        tried.push(s);
    }
    Err(DataError::Format {
        path: video.into(),
        message: format!(
            "no steering log found (tried {}); pass --steering-log FILE (CSV timestamp_s,steering_deg), \
             or --unlabelled to prepare the video without steering labels",
            tried
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    })
}

/// Reads the steering log `timestamp_s,steering_deg`, sorted and checked.
pub fn read_log(path: &Path) -> Result<Vec<(f64, f64)>> {
    let text = crate::csv_text::CsvText::read(path)?;
    let mut rdr = text.reader(csv::ReaderBuilder::new().trim(csv::Trim::All));
    let h = rdr
        .headers()
        .map_err(|e| DataError::parse(path, 1, e.to_string()))?
        .clone();
    let (Some(tc), Some(sc)) = (
        h.iter().position(|c| c == "timestamp_s"),
        h.iter().position(|c| c == "steering_deg"),
    ) else {
        return Err(DataError::parse(
            path,
            1,
            format!(
                "header is {:?}; a steering log needs the columns timestamp_s,steering_deg",
                h.iter().collect::<Vec<_>>().join(",")
            ),
        ));
    };
    let mut out: Vec<(f64, f64)> = Vec::new();
    for rec in rdr.records() {
        let rec =
            rec.map_err(|e| DataError::parse(path, text.line(e.position()), e.to_string()))?;
        let line = text.line(rec.position());
        let t =
            parse_angle(&rec[tc], "timestamp_s").map_err(|m| DataError::parse(path, line, m))?;
        let s =
            parse_angle(&rec[sc], "steering_deg").map_err(|m| DataError::parse(path, line, m))?;
        super::check_deg(s, "steering_deg", &rec[sc])
            .map_err(|m| DataError::parse(path, line, m))?;
        if let Some(&(prev, _)) = out.last() {
            if t <= prev {
                return Err(DataError::parse(
                    path,
                    line,
                    format!("timestamp_s {t} is not after {prev}: the log must be in time order"),
                ));
            }
        }
        out.push((t, s));
    }
    if out.is_empty() {
        return Err(DataError::parse(path, 1, "the steering log has no rows"));
    }
    Ok(out)
}

/// Interpolates the log at `t`: `None` when `t` lies outside the log or farther than
/// `max_gap_s` from the nearest sample.
pub fn interpolate(log: &[(f64, f64)], t: f64, max_gap_s: f64) -> Option<f64> {
    let k = log.partition_point(|&(lt, _)| lt <= t);
    let nearest = |i: usize| (log[i].0 - t).abs();
    let gap = match (k.checked_sub(1), (k < log.len()).then_some(k)) {
        (Some(a), Some(b)) => nearest(a).min(nearest(b)),
        (Some(a), None) => nearest(a),
        (None, Some(b)) => nearest(b),
        (None, None) => return None,
    };
    if gap > max_gap_s {
        return None;
    }
    // Outside the log but within the gap of its first / last sample: hold that value.
    if k == 0 {
        return Some(log[0].1);
    }
    if k == log.len() {
        return Some(log[k - 1].1);
    }
    let (t0, s0) = log[k - 1];
    let (t1, s1) = log[k];
    Some(s0 + (s1 - s0) * (t - t0) / (t1 - t0))
}

/// The video of `input`: the file itself, or the one video in a folder.
fn video_of(input: &Path) -> Result<PathBuf> {
    let video = if input.is_dir() {
        let v = videos_in(input)?;
        match v.len() {
            1 => v[0].clone(),
            0 => {
                return Err(DataError::Format {
                    path: input.into(),
                    message: "no video file in this folder".into(),
                });
            }
            _ => {
                return Err(DataError::Format {
                    path: input.into(),
                    message: format!(
                        "several videos ({}); pass the one to read as --input",
                        v.iter()
                            .map(|p| p.display().to_string())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                });
            }
        }
    } else {
        input.to_path_buf()
    };
    if !video.is_file() {
        return Err(DataError::io(
            &video,
            std::io::Error::new(std::io::ErrorKind::NotFound, "video not found"),
        ));
    }
    Ok(video)
}

/// [`probe`], counting the frames by decoding when the container does not say; with the
/// frame rate ([`frame_rate`]).
fn probe_counted(video: &Path) -> Result<(VideoInfo, f64)> {
    let mut info = probe(video)?;
    let fps = frame_rate(&info)?;
    if info.frames == 0 {
        let mut dec = VideoFrames::open(&info)?;
        while dec.next_frame()?.is_some() {
            info.frames += 1;
        }
    }
    Ok((info, fps))
}

/// Reads a video without a steering log as an unlabelled recording: every frame, frame `i`
/// at `i / fps` seconds, steering 0.0, [`Recording::labelled`] `false`. `input` is the video
/// file or a folder holding one video.
pub fn read_unlabelled(input: &Path) -> Result<Recording> {
    let video = video_of(input)?;
    let (info, fps) = probe_counted(&video)?;
    if info.frames == 0 {
        return Err(DataError::Image {
            path: video,
            message: "the video has no frames".into(),
            referenced_by: None,
        });
    }
    let samples: Vec<Sample> = (0..info.frames as u64)
        .map(|i| Sample {
            image: ImageRef::VideoFrame(i),
            steering_deg: 0.0,
            timestamp_s: i as f64 / fps,
            sequence_id: 0,
            speed_mps: None,
            lanes: None,
            line: 0,
        })
        .collect();
    Ok(Recording {
        format: Format::Video,
        label_file: video.clone(),
        description: format!(
            "unlabelled video {} ({}×{}, {:.3} FPS, no steering log)",
            video.display(),
            info.width,
            info.height,
            fps
        ),
        sequences: super::sequence_infos(&samples, &[]),
        samples,
        skipped: Vec::new(),
        video: Some(info),
        labelled: false,
    })
}

/// Reads a video recording.
pub fn read(input: &Path, opts: &ReaderOptions) -> Result<Recording> {
    let video = video_of(input)?;
    let log_path = find_log(input, &video, opts)?;
    let log = read_log(&log_path)?;
    let (info, fps) = probe_counted(&video)?;
    let mut skipped: Vec<Skipped> = Vec::new();
    let mut samples = Vec::new();
    for i in 0..info.frames as u64 {
        let t = i as f64 / fps;
        match interpolate(&log, t, opts.max_gap_s) {
            Some(s) => samples.push(Sample {
                image: ImageRef::VideoFrame(i),
                steering_deg: s as f32,
                timestamp_s: t,
                sequence_id: 0,
                speed_mps: None,
                lanes: None,
                line: 0,
            }),
            None => skipped.push(Skipped {
                path: video.clone(),
                line: 0,
                reason: format!(
                    "frame {i} at {t:.3} s: no log sample within --max-gap-s {}",
                    opts.max_gap_s
                ),
            }),
        }
    }
    Ok(Recording {
        format: Format::Video,
        label_file: log_path.clone(),
        description: format!(
            "video {} ({}×{}, {:.3} FPS) with steering log {}",
            video.display(),
            info.width,
            info.height,
            fps,
            log_path.display()
        ),
        sequences: super::sequence_infos(&samples, &[]),
        samples,
        skipped,
        video: Some(info),
        labelled: true,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reader's texts of missing programs and failed probes (what users see).
    #[test]
    fn program_errors_keep_their_texts() {
        let e = external(CommandError::NotFound {
            program: "ffprobe".into(),
        });
        assert_eq!(
            e.to_string(),
            "ffprobe: `ffprobe` is not installed or not on PATH; video input needs it (e.g. `apt-get install ffmpeg`)"
        );
        let denied = || std::io::Error::from(std::io::ErrorKind::PermissionDenied);
        let e = external(CommandError::Start {
            program: "ffmpeg".into(),
            path: "/x/ffmpeg".into(),
            source: denied(),
        });
        assert_eq!(e.to_string(), format!("ffmpeg: {}", denied()));
        let p = Path::new("v.mp4");
        let output = |problem| ProbeError::Output {
            problem,
            stderr: String::new(),
        };
        assert_eq!(
            probe_error(p, output(StreamProblem::NoField("height"))).to_string(),
            "v.mp4: no video stream (height unknown)"
        );
        assert_eq!(
            probe_error(p, output(StreamProblem::NoStream)).to_string(),
            "v.mp4: no video stream (width unknown)"
        );
        #[cfg(unix)]
        {
            use std::os::unix::process::ExitStatusExt;
            let failed = ProbeError::Command(CommandError::Exited {
                program: "ffprobe".into(),
                status: std::process::ExitStatus::from_raw(256),
                stderr: "v.mp4: Invalid data found\n".into(),
            });
            assert_eq!(
                probe_error(p, failed).to_string(),
                "v.mp4: ffprobe cannot read this video: v.mp4: Invalid data found"
            );
        }
    }

    #[test]
    fn interpolation_and_gaps() {
        let log = [(0.0, 0.0), (0.1, 10.0), (0.2, 20.0), (1.0, 0.0)];
        assert!((interpolate(&log, 0.05, 0.1).unwrap() - 5.0).abs() < 1e-9);
        assert!((interpolate(&log, 0.2, 0.1).unwrap() - 20.0).abs() < 1e-9);
        assert_eq!(interpolate(&log, 0.6, 0.1), None); // 0.4 s from both neighbours
        assert_eq!(interpolate(&log, -1.0, 0.1), None);
        assert_eq!(interpolate(&log, 1.05, 0.1), Some(0.0));
        assert_eq!(interpolate(&log, 2.0, 0.1), None);
    }
}
