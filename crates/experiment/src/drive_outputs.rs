//! The outputs of `steerlab drive` checked before the drive: the folder is created and
//! writable, and ffmpeg is there when a movie is asked for.

use std::path::Path;

use crate::error::{Result, ResultExt, bail};

/// Creates `out` and checks that it is writable, and, with `video`, that ffmpeg is on PATH
/// (so that a drive does not fail at its end).
pub fn check_outputs(out: &Path, video: Option<&Path>) -> Result<()> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("creating the output folder {}", out.display()))?;
    let probe = out.join(".steerlab-write-test");
    std::fs::write(&probe, b"")
        .with_context(|| format!("the output folder {} is not writable", out.display()))?;
    let _ = std::fs::remove_file(&probe);
    if let Some(v) = video
        && steerlab_report::movie::find_program("ffmpeg", None).is_none()
    {
        bail!(
            "ffmpeg not found on PATH: install ffmpeg (apt install ffmpeg) to write {}",
            v.display()
        );
    }
    Ok(())
}
