//! The one `ffprobe` call: size, codec, pixel format, frame rates and frame count of a video's
//! first video stream ([`probe_video`]), used by the video reader
//! ([`crate::readers::video::probe`]) and by the report's movie check
//! (`steerlab_report::movie::probe`).

use std::path::{Path, PathBuf};
use std::process::Stdio;

use super::{CommandError, Program};

/// What [`probe_video`] reads from a video's first video stream.
#[derive(Clone, Debug, PartialEq)]
pub struct VideoInfo {
    /// The video file.
    pub path: PathBuf,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Codec name, e.g. `h264` (empty when ffprobe does not say).
    pub codec: String,
    /// Pixel format, e.g. `yuv420p` (empty when ffprobe does not say).
    pub pix_fmt: String,
    /// Average frame rate (`avg_frame_rate`), when the container states one.
    pub fps: Option<f64>,
    /// The stream's base frame rate (`r_frame_rate`), when ffprobe states one.
    pub base_fps: Option<f64>,
    /// Frames, counted as [`FrameCount`] says (0 when packets are counted and ffprobe gives
    /// no count).
    pub frames: usize,
}

impl VideoInfo {
    /// The frame rate to time frames by: the average rate, else the base rate.
    pub fn frame_rate(&self) -> Option<f64> {
        self.fps.or(self.base_fps)
    }
}

/// How [`probe_video`] counts a video's frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameCount {
    /// Count the packets (`-count_packets`: demuxing only, fast); no count is 0.
    Packets,
    /// Count decoded frames (`-count_frames`: decodes the whole stream, exact); no count is
    /// an error.
    Decoded,
}

impl FrameCount {
    fn flag(self) -> &'static str {
        match self {
            FrameCount::Packets => "-count_packets",
            FrameCount::Decoded => "-count_frames",
        }
    }

    fn key(self) -> &'static str {
        match self {
            FrameCount::Packets => "nb_read_packets",
            FrameCount::Decoded => "nb_read_frames",
        }
    }
}

/// What is wrong with the output of an ffprobe that succeeded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StreamProblem {
    /// Its output is not JSON.
    #[error("printed output that is not JSON: {0}")]
    NotJson(String),
    /// The file has no video stream.
    #[error("found no video stream")]
    NoStream,
    /// A field the probe needs is missing (or not a number): `width`, `height` or
    /// `nb_read_frames`.
    #[error("reported no `{0}` for the video stream")]
    NoField(&'static str),
}

/// Why [`probe_video`] failed.
#[derive(Debug, thiserror::Error)]
pub enum ProbeError {
    /// ffprobe could not be started or failed (its error output in the error).
    #[error(transparent)]
    Command(#[from] CommandError),
    /// ffprobe succeeded but did not describe a video stream.
    #[error("ffprobe {problem}")]
    Output {
        /// What is missing.
        problem: StreamProblem,
        /// ffprobe's error output, whole (warnings; may be empty).
        stderr: String,
    },
}

/// Reads the first video stream of `path` with `ffprobe` (`-v error -select_streams v:0`,
/// `-count_packets` or `-count_frames` as `count` says, JSON output), the program found by
/// the caller (so that a missing ffprobe is reported before anything else).
///
/// # Errors
///
/// [`ProbeError::Command`] when ffprobe cannot be started or fails (e.g. the file is not a
/// video); [`ProbeError::Output`] when it finds no video stream, or no width, height or (for
/// [`FrameCount::Decoded`]) frame count.
pub fn probe_video(
    ffprobe: &Program,
    path: &Path,
    count: FrameCount,
) -> Result<VideoInfo, ProbeError> {
    let entries = format!(
        "stream=codec_name,width,height,pix_fmt,avg_frame_rate,r_frame_rate,{}",
        count.key()
    );
    let out = ffprobe.output(
        ffprobe
            .command()
            .args(["-v", "error", "-select_streams", "v:0", count.flag()])
            .args(["-show_entries", &entries, "-of", "json"])
            .arg(path)
            .stdin(Stdio::null()),
    )?;
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    parse(path, &out.stdout, count).map_err(|problem| ProbeError::Output { problem, stderr })
}

/// The [`VideoInfo`] of ffprobe's JSON output `stdout`.
fn parse(path: &Path, stdout: &[u8], count: FrameCount) -> Result<VideoInfo, StreamProblem> {
    let json: serde_json::Value =
        serde_json::from_slice(stdout).map_err(|e| StreamProblem::NotJson(e.to_string()))?;
    let Some(s) = json["streams"].get(0) else {
        return Err(StreamProblem::NoStream);
    };
    // Numbers come as JSON numbers (width, height) or as strings (the counts).
    let num = |k: &str| -> Option<u64> {
        s[k].as_u64()
            .or_else(|| s[k].as_str().and_then(|v| v.parse().ok()))
    };
    let frames = match count {
        FrameCount::Decoded => Some(num(count.key()).ok_or(StreamProblem::NoField(count.key()))?),
        FrameCount::Packets => num(count.key()),
    };
    let side = |k: &'static str| {
        num(k)
            .and_then(|v| u32::try_from(v).ok())
            .ok_or(StreamProblem::NoField(k))
    };
    let (width, height) = (side("width")?, side("height")?);
    let text = |k: &str| s[k].as_str().unwrap_or_default().to_string();
    Ok(VideoInfo {
        path: path.to_path_buf(),
        width,
        height,
        codec: text("codec_name"),
        pix_fmt: text("pix_fmt"),
        fps: rate(s["avg_frame_rate"].as_str()),
        base_fps: rate(s["r_frame_rate"].as_str()),
        frames: frames.unwrap_or(0) as usize,
    })
}

/// A frame rate `A/B` (or `A`) when both are positive.
fn rate(s: Option<&str>) -> Option<f64> {
    let s = s?;
    let (a, b) = s.split_once('/').unwrap_or((s, "1"));
    let (a, b) = (a.parse::<f64>().ok()?, b.parse::<f64>().ok()?);
    (b > 0.0 && a > 0.0).then_some(a / b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_parse_reads_the_stream_and_names_what_is_missing() {
        let json = br#"{"programs": [], "streams": [{"codec_name": "h264", "width": 800,
            "height": 434, "pix_fmt": "yuv420p", "r_frame_rate": "20/1",
            "avg_frame_rate": "10/1", "nb_read_frames": "12"}]}"#;
        let p = Path::new("m.mp4");
        let info = parse(p, json, FrameCount::Decoded).unwrap();
        assert_eq!(
            info,
            VideoInfo {
                path: p.into(),
                width: 800,
                height: 434,
                codec: "h264".into(),
                pix_fmt: "yuv420p".into(),
                fps: Some(10.0),
                base_fps: Some(20.0),
                frames: 12,
            }
        );
        // Packets are not in this output: a packet count of 0.
        assert_eq!(parse(p, json, FrameCount::Packets).unwrap().frames, 0);
        let none = br#"{"streams": []}"#;
        assert_eq!(
            parse(p, none, FrameCount::Packets),
            Err(StreamProblem::NoStream)
        );
        let no_height = br#"{"streams": [{"width": 8, "avg_frame_rate": "0/0"}]}"#;
        assert_eq!(
            parse(p, no_height, FrameCount::Packets),
            Err(StreamProblem::NoField("height"))
        );
        assert_eq!(
            parse(p, no_height, FrameCount::Decoded),
            Err(StreamProblem::NoField("nb_read_frames"))
        );
        assert!(matches!(
            parse(p, b"nope", FrameCount::Packets),
            Err(StreamProblem::NotJson(_))
        ));
        assert_eq!(rate(Some("0/0")), None);
        assert_eq!(rate(Some("30000/1001")), Some(30000.0 / 1001.0));
        assert_eq!(rate(Some("25")), Some(25.0));
    }
}
