//! Reading a movie back ([`probe`]): the one ffprobe probe of `steerlab_data::process`, with
//! the frames counted by decoding, its errors in the report's texts.

use std::ffi::OsStr;
use std::fs::File;
use std::path::Path;

use steerlab_data::process::{
    FrameCount, ProbeError, Program, STDERR_TAIL_BYTES, VideoInfo, probe_video, stderr_tail,
};

use super::tool::tool_error;
use crate::error::{ReportError, Result};

/// Reads the first video stream of the movie `path` with `ffprobe -count_frames`.
///
/// # Errors
///
/// [`ReportError`] naming `path`: [`ReportError::ToolMissing`] when `ffprobe` is not on
/// `PATH`, [`ReportError::Io`] when the file cannot be read, [`ReportError::Tool`] when
/// ffprobe fails or finds no video stream.
pub fn probe(path: &Path) -> Result<VideoInfo> {
    probe_with(path, None)
}

/// [`probe`], looking for `ffprobe` in `search_path` (`PATH` syntax; `None`: `PATH`).
pub fn probe_with(path: &Path, search_path: Option<&OsStr>) -> Result<VideoInfo> {
    let ffprobe = Program::find("ffprobe", search_path)
        .map_err(|e| tool_error(path, "ffprobe", "read", e))?;
    File::open(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        action: "opening the movie",
        source,
    })?;
    probe_video(&ffprobe, path, FrameCount::Decoded).map_err(|e| match e {
        ProbeError::Command(e) => tool_error(path, "ffprobe", "read", e),
        ProbeError::Output { problem, stderr } => ReportError::Tool {
            path: path.to_path_buf(),
            tool: "ffprobe",
            reason: problem.to_string(),
            stderr: stderr_tail(&stderr, STDERR_TAIL_BYTES),
        },
    })
}
