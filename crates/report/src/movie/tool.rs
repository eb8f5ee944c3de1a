//! The report's errors of the external programs its movies need (ffmpeg, ffprobe): a
//! [`CommandError`] in the texts users know.

use std::path::Path;

use steerlab_data::process::{CommandError, STDERR_TAIL_BYTES, stderr_tail};

use crate::error::ReportError;

/// `e`, an error of `tool` while writing or reading (`action`) the movie `path`:
/// [`ReportError::ToolMissing`] when it is not found, else [`ReportError::Tool`] with what
/// happened and the end of its error output.
pub(super) fn tool_error(
    path: &Path,
    tool: &'static str,
    action: &'static str,
    e: CommandError,
) -> ReportError {
    let path = path.to_path_buf();
    match e {
        CommandError::NotFound { .. } => ReportError::ToolMissing { path, tool, action },
        CommandError::Start {
            path: program,
            source,
            ..
        } => ReportError::Tool {
            path,
            tool,
            reason: format!("({}) could not be started: {source}", program.display()),
            stderr: String::new(),
        },
        CommandError::Exited { status, stderr, .. } => ReportError::Tool {
            path,
            tool,
            reason: format!("{status}"),
            stderr: stderr_tail(&stderr, STDERR_TAIL_BYTES),
        },
    }
}
