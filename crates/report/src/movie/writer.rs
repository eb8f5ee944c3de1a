//! The H.264 writer of movies ([`VideoWriter`]): frames piped as raw RGB into `ffmpeg`,
//! which writes a temporary file beside the movie; renamed into place when ffmpeg succeeded.

use std::ffi::OsString;
use std::fs::{self, File};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStderr, ChildStdin, Command, Stdio};
use std::thread::JoinHandle;

use image::RgbImage;
use steerlab_data::process::{Program, STDERR_TAIL_BYTES, stderr_tail};

use super::MAX_SIDE;
use super::tool::tool_error;
use crate::error::{ReportError, Result};

/// How [`VideoWriter`] encodes, and where it and [`probe_with`](super::probe_with) look for
/// ffmpeg and ffprobe.
#[derive(Clone, Debug)]
pub struct VideoOptions {
    /// x264 constant rate factor, 0–51 (lower: better and larger). Default 23.
    pub crf: u8,
    /// x264 preset (`ultrafast` … `veryslow`). Default `veryfast`: for these frames (flat
    /// panel, smooth overlay) about 2.7× faster than `medium` for a file about 5 % larger.
    pub preset: String,
    /// Folders searched for the programs, in `PATH` syntax; `None` (the default): the `PATH`
    /// environment variable.
    pub search_path: Option<OsString>,
}

impl Default for VideoOptions {
    fn default() -> Self {
        Self {
            crf: 23,
            preset: "veryfast".into(),
            search_path: None,
        }
    }
}

/// x264's presets.
const PRESETS: [&str; 10] = [
    "ultrafast",
    "superfast",
    "veryfast",
    "faster",
    "fast",
    "medium",
    "slow",
    "slower",
    "veryslow",
    "placebo",
];

/// The ffmpeg muxer of a movie file name's extension.
fn muxer(path: &Path) -> Option<&'static str> {
    let ext = path.extension()?.to_str()?.to_ascii_lowercase();
    match ext.as_str() {
        "mp4" | "m4v" => Some("mp4"),
        "mov" => Some("mov"),
        "mkv" => Some("matroska"),
        _ => None,
    }
}

/// An H.264 movie being written: frames are piped as raw RGB into
/// `ffmpeg -f rawvideo -pix_fmt rgb24 -s W×H -r FPS -i - -c:v libx264 -preset veryfast -crf 23
/// -pix_fmt yuv420p` (quiet, errors only), which writes a temporary file beside the target;
/// [`VideoWriter::finish`] waits for ffmpeg and renames it into place. Dropped without
/// `finish`, ffmpeg is stopped and the temporary file removed.
///
/// ```no_run
/// use steerlab_report::movie::{MovieFrame, VideoWriter, compose};
/// # fn main() -> steerlab_report::Result<()> {
/// let rgb = vec![90u8; 200 * 66 * 3];
/// let img = compose(&MovieFrame::new(&rgb, 200, 66), 4)?;
/// let mut movie = VideoWriter::create("movie.mp4".as_ref(), img.width(), img.height(), 10.0)?;
/// movie.push(&img)?;
/// assert_eq!(movie.finish()?, 1);
/// # Ok(()) }
/// ```
pub struct VideoWriter {
    path: PathBuf,
    tmp: PathBuf,
    width: u32,
    height: u32,
    frames: usize,
    child: Option<Child>,
    stdin: Option<ChildStdin>,
    stderr: Option<JoinHandle<String>>,
    done: bool,
}

impl std::fmt::Debug for VideoWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VideoWriter")
            .field("path", &self.path)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("frames", &self.frames)
            .finish_non_exhaustive()
    }
}

impl VideoWriter {
    /// Starts writing the movie `path` (`.mp4`, `.m4v`, `.mov` or `.mkv`) of `width × height`
    /// frames at `fps` frames per second, with [`VideoOptions::default`]. Missing parent
    /// folders are created.
    ///
    /// # Errors
    ///
    /// [`ReportError`] naming `path`: [`ReportError::ToolMissing`] when `ffmpeg` is not on
    /// `PATH`; [`ReportError::Invalid`] for an odd or zero size (H.264 yuv420p needs even
    /// sides), a side over [`MAX_SIDE`], an `fps` that is not a positive finite number up to
    /// 1000, an unsupported extension; [`ReportError::Io`] when the folder cannot be created
    /// or written; [`ReportError::Tool`] when ffmpeg cannot be started.
    pub fn create(path: &Path, width: u32, height: u32, fps: f64) -> Result<Self> {
        Self::create_with(path, width, height, fps, &VideoOptions::default())
    }

    /// [`VideoWriter::create`] with `opts` (also invalid when `crf` is over 51 or `preset` is
    /// not one of x264's).
    pub fn create_with(
        path: &Path,
        width: u32,
        height: u32,
        fps: f64,
        opts: &VideoOptions,
    ) -> Result<Self> {
        let format = check_args(path, (width, height), fps, opts)?;
        let ffmpeg = Program::find("ffmpeg", opts.search_path.as_deref())
            .map_err(|e| tool_error(path, "ffmpeg", "write", e))?;
        create_folder(path)?;
        let tmp = steerlab_data::atomic::temp_path(path);
        // Created here, so an unwritable folder is our error, not a line of ffmpeg's.
        File::create(&tmp).map_err(io_err(path, "creating the temporary file beside it"))?;
        let mut cmd = encoder(&ffmpeg, (width, height), fps, opts, format, &tmp);
        let mut child = match ffmpeg.spawn(&mut cmd) {
            Ok(c) => c,
            Err(e) => {
                let _ = fs::remove_file(&tmp);
                return Err(tool_error(path, "ffmpeg", "write", e));
            }
        };
        let stdin = child.stdin.take();
        let stderr = child.stderr.take().map(collect_stderr);
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            width,
            height,
            frames: 0,
            child: Some(child),
            stdin,
            stderr,
            done: false,
        })
    }

    /// The movie being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Frames pushed so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Appends `frame`, which must be the movie's size.
    ///
    /// # Errors
    ///
    /// [`ReportError::Invalid`] for a frame of another size; [`ReportError::Tool`] naming the
    /// movie, with the end of ffmpeg's error output, when ffmpeg has died (the writer is then
    /// spent: later calls fail too, and nothing is left under the movie's name).
    pub fn push(&mut self, frame: &RgbImage) -> Result<()> {
        if frame.dimensions() != (self.width, self.height) {
            return Err(ReportError::Invalid {
                path: self.path.clone(),
                arg: "frame".into(),
                reason: format!(
                    "{} × {} differs from the movie's {} × {}",
                    frame.width(),
                    frame.height(),
                    self.width,
                    self.height
                ),
            });
        }
        let Some(stdin) = self.stdin.as_mut() else {
            return Err(self.failed("is no longer running".into(), String::new()));
        };
        if let Err(e) = stdin.write_all(frame.as_raw()) {
            let (status, stderr) = self.stop();
            let reason = match status {
                Some(s) => format!("stopped reading frames after {} ({e}) and {s}", self.frames),
                None => format!("stopped reading frames after {} ({e})", self.frames),
            };
            return Err(self.failed(reason, stderr));
        }
        self.frames += 1;
        Ok(())
    }

    /// Closes ffmpeg's input, waits for it, checks that it succeeded, and renames the
    /// temporary file to the movie's name. Returns the number of frames written.
    ///
    /// # Errors
    ///
    /// [`ReportError::Empty`] when no frame was pushed; [`ReportError::Tool`] with the end of
    /// ffmpeg's error output when it failed; [`ReportError::Io`] when the rename fails. On an
    /// error nothing is left under the movie's name.
    pub fn finish(mut self) -> Result<usize> {
        if self.frames == 0 {
            self.stop();
            return Err(ReportError::Empty {
                path: self.path.clone(),
                arg: "frames".into(),
            });
        }
        drop(self.stdin.take());
        let status = self.child.take().map(|mut c| c.wait());
        let stderr = self
            .stderr
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        match status {
            Some(Ok(s)) if s.success() => {}
            Some(Ok(s)) => return Err(self.failed(format!("{s}"), stderr)),
            Some(Err(e)) => {
                return Err(self.failed(format!("could not be waited for: {e}"), stderr));
            }
            None => return Err(self.failed("is no longer running".into(), stderr)),
        }
        File::open(&self.tmp)
            .and_then(|f| f.sync_all())
            .map_err(io_err(&self.path, "syncing the temporary file"))?;
        fs::rename(&self.tmp, &self.path).map_err(io_err(&self.path, "renaming into place"))?;
        self.done = true;
        Ok(self.frames)
    }

    /// Stops ffmpeg (closes its input, kills it if it still runs) and collects its status and
    /// error output; removes the temporary file.
    fn stop(&mut self) -> (Option<std::process::ExitStatus>, String) {
        drop(self.stdin.take());
        let status = self.child.take().and_then(|mut c| {
            // Exited already (it broke the pipe), or is stopped now.
            match c.try_wait() {
                Ok(Some(s)) => Some(s),
                _ => {
                    let _ = c.kill();
                    c.wait().ok()
                }
            }
        });
        let stderr = self
            .stderr
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        let _ = fs::remove_file(&self.tmp);
        (status, stderr)
    }

    fn failed(&self, reason: String, stderr: String) -> ReportError {
        let _ = fs::remove_file(&self.tmp);
        ReportError::Tool {
            path: self.path.clone(),
            tool: "ffmpeg",
            reason,
            stderr,
        }
    }
}

impl Drop for VideoWriter {
    fn drop(&mut self) {
        if !self.done {
            self.stop();
        }
    }
}

/// A [`ReportError::Invalid`] of the movie `path`.
fn invalid(path: &Path, arg: &str, reason: String) -> ReportError {
    ReportError::Invalid {
        path: path.to_path_buf(),
        arg: arg.into(),
        reason,
    }
}

/// A [`ReportError::Io`] of the movie `path` while doing `action`.
fn io_err(path: &Path, action: &'static str) -> impl FnOnce(std::io::Error) -> ReportError {
    let path = path.to_path_buf();
    move |source| ReportError::Io {
        path,
        action,
        source,
    }
}

/// Checks the size, the frame rate, the extension and `opts` of a movie `path`; its ffmpeg
/// muxer.
fn check_args(
    path: &Path,
    (width, height): (u32, u32),
    fps: f64,
    opts: &VideoOptions,
) -> Result<&'static str> {
    if width == 0 || height == 0 || width % 2 == 1 || height % 2 == 1 {
        return Err(invalid(
            path,
            "width/height",
            format!("{width} × {height}: H.264 in yuv420p needs even, non-zero sides"),
        ));
    }
    if width > MAX_SIDE || height > MAX_SIDE {
        return Err(invalid(
            path,
            "width/height",
            format!("{width} × {height}: a side is over {MAX_SIDE} pixels"),
        ));
    }
    if !fps.is_finite() || fps <= 0.0 || fps > 1000.0 {
        return Err(invalid(
            path,
            "fps",
            format!("{fps}: the frame rate must be a number in (0, 1000]"),
        ));
    }
    let Some(format) = muxer(path) else {
        return Err(invalid(
            path,
            "path",
            "unsupported extension: name the movie .mp4, .m4v, .mov or .mkv".into(),
        ));
    };
    if opts.crf > 51 {
        return Err(invalid(path, "crf", format!("{} is over 51", opts.crf)));
    }
    if !PRESETS.contains(&opts.preset.as_str()) {
        return Err(invalid(
            path,
            "preset",
            format!("{:?} is not one of {}", opts.preset, PRESETS.join(", ")),
        ));
    }
    Ok(format)
}

/// Creates the folder of the movie `path` (naming a file that stands in its way).
fn create_folder(path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        fs::create_dir_all(dir)
            .map_err(|e| match dir.ancestors().find(|a| a.is_file()) {
                // The OS says "File exists" or "Not a directory": name the culprit.
                Some(f) => std::io::Error::new(
                    e.kind(),
                    format!("{} is a file, not a folder", f.display()),
                ),
                None => e,
            })
            .map_err(io_err(path, "creating its folder"))?;
    }
    Ok(())
}

/// The ffmpeg command encoding raw RGB frames of `width × height` at `fps` from its input
/// into `tmp` with `format`'s muxer.
fn encoder(
    ffmpeg: &Program,
    (width, height): (u32, u32),
    fps: f64,
    opts: &VideoOptions,
    format: &str,
    tmp: &Path,
) -> Command {
    let mut cmd = ffmpeg.command();
    cmd.args(["-hide_banner", "-loglevel", "error", "-nostats"])
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24"])
        .arg("-s")
        .arg(format!("{width}x{height}"))
        .arg("-r")
        .arg(format!("{fps}"))
        .args(["-i", "-", "-an", "-c:v", "libx264", "-preset"])
        .arg(&opts.preset)
        .arg("-crf")
        .arg(opts.crf.to_string())
        .args(["-pix_fmt", "yuv420p"]);
    if format != "matroska" {
        cmd.args(["-movflags", "+faststart"]);
    }
    cmd.args(["-f", format, "-y"])
        .arg(tmp)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    cmd
}

/// A thread reading ffmpeg's error output to its end; its tail.
fn collect_stderr(mut s: ChildStderr) -> JoinHandle<String> {
    std::thread::spawn(move || {
        let mut buf = Vec::new();
        let _ = s.read_to_end(&mut buf);
        stderr_tail(&String::from_utf8_lossy(&buf), STDERR_TAIL_BYTES)
    })
}

#[cfg(test)]
mod tests {
    use std::ffi::OsString;

    use super::super::fixtures::{blob, road};
    use super::super::{MovieFrame, compose, find_program, probe, probe_with};
    use super::*;

    fn frames(n: usize) -> Vec<RgbImage> {
        let rgb = road();
        (0..n)
            .map(|i| {
                let map = blob(20.0 + 13.0 * i as f32, 40.0);
                compose(
                    &MovieFrame {
                        saliency: Some(&map),
                        predicted_deg: i as f64 * 3.0 - 15.0,
                        truth_deg: Some(0.0),
                        time_s: i as f64 / 10.0,
                        caption: "round trip",
                        ..MovieFrame::new(&rgb, 200, 66)
                    },
                    4,
                )
                .unwrap()
            })
            .collect()
    }

    #[test]
    fn test_round_trip_through_ffmpeg_and_ffprobe() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("sub").join("movie.mp4");
        let imgs = frames(12);
        let (w, h) = imgs[0].dimensions();
        let mut v = VideoWriter::create(&out, w, h, 10.0).unwrap();
        for img in &imgs {
            v.push(img).unwrap();
        }
        assert!(!out.exists(), "the movie appeared before finish");
        assert_eq!(v.finish().unwrap(), 12);
        let info = probe(&out).unwrap();
        assert_eq!(info.frames, 12);
        assert_eq!((info.width, info.height), (w, h));
        assert_eq!(info.codec, "h264");
        assert_eq!(info.pix_fmt, "yuv420p");
        assert!((info.fps.unwrap() - 10.0).abs() < 1e-6, "{info:?}");
        // Only the movie is left in the folder: no temporary file.
        let names: Vec<_> = fs::read_dir(out.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![OsString::from("movie.mp4")]);
    }

    #[test]
    fn test_missing_ffmpeg_and_ffprobe_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let empty = dir.path().join("empty-bin");
        fs::create_dir(&empty).unwrap();
        assert_eq!(find_program("ffmpeg", Some(empty.as_os_str())), None);
        assert!(
            find_program("ffmpeg", None).is_some(),
            "ffmpeg must be on PATH for the tests"
        );
        let out = dir.path().join("m.mp4");
        let opts = VideoOptions {
            search_path: Some(empty.clone().into_os_string()),
            ..VideoOptions::default()
        };
        let e = VideoWriter::create_with(&out, 800, 434, 10.0, &opts).unwrap_err();
        assert!(matches!(e, ReportError::ToolMissing { tool: "ffmpeg", .. }));
        let msg = e.to_string();
        assert!(
            msg.starts_with(
                "ffmpeg not found on PATH: install ffmpeg (apt install ffmpeg) to write "
            ) && msg.contains("m.mp4"),
            "{msg}"
        );
        assert_eq!(
            fs::read_dir(dir.path()).unwrap().count(),
            1,
            "a file was left"
        );
        let msg = probe_with(&out, Some(empty.as_os_str()))
            .unwrap_err()
            .to_string();
        assert!(
            msg.starts_with("ffprobe not found on PATH") && msg.contains("m.mp4"),
            "{msg}"
        );
    }

    #[test]
    fn test_bad_writer_arguments_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("m.mp4");
        let msg = |r: Result<VideoWriter>| r.unwrap_err().to_string();
        assert!(msg(VideoWriter::create(&out, 801, 434, 10.0)).contains("even"));
        assert!(msg(VideoWriter::create(&out, 0, 434, 10.0)).contains("even"));
        for fps in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let m = msg(VideoWriter::create(&out, 800, 434, fps));
            assert!(m.contains("`fps`") && m.contains("m.mp4"), "{m}");
        }
        assert!(
            msg(VideoWriter::create(
                &dir.path().join("m.gif"),
                800,
                434,
                10.0
            ))
            .contains("unsupported extension")
        );
        let bad = VideoOptions {
            preset: "ludicrous".into(),
            ..VideoOptions::default()
        };
        assert!(msg(VideoWriter::create_with(&out, 800, 434, 10.0, &bad)).contains("`preset`"));
        // A folder that cannot be made: its parent is a file.
        let file = dir.path().join("plain.txt");
        fs::write(&file, "x").unwrap();
        let m = msg(VideoWriter::create(&file.join("m.mp4"), 800, 434, 10.0));
        assert!(
            m.contains("plain.txt is a file, not a folder") && m.contains("creating its folder"),
            "{m}"
        );
        // Wrong frame size, and finishing without frames.
        let mut v = VideoWriter::create(&out, 64, 48, 10.0).unwrap();
        let e = v.push(&RgbImage::new(32, 48)).unwrap_err().to_string();
        assert!(e.contains("32 × 48") && e.contains("m.mp4"), "{e}");
        let e = v.finish().unwrap_err().to_string();
        assert!(e.contains("frames") && e.contains("empty"), "{e}");
        assert!(!out.exists());
        assert_eq!(
            fs::read_dir(dir.path()).unwrap().count(),
            1,
            "a temporary file was left"
        );
    }

    /// An ffmpeg that fails: its error output is in the message and no movie is left.
    #[cfg(unix)]
    #[test]
    fn test_failing_ffmpeg_is_reported_with_its_output() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let bin = dir.path().join("bin");
        fs::create_dir(&bin).unwrap();
        let fake = bin.join("ffmpeg");
        fs::write(
            &fake,
            "#!/bin/sh\necho 'Unknown encoder libx264 (fake)' >&2\nexit 3\n",
        )
        .unwrap();
        fs::set_permissions(&fake, fs::Permissions::from_mode(0o755)).unwrap();
        let opts = VideoOptions {
            search_path: Some(bin.into_os_string()),
            ..VideoOptions::default()
        };
        let out = dir.path().join("m.mp4");
        let mut v = VideoWriter::create_with(&out, 800, 434, 10.0, &opts).unwrap();
        let frame = RgbImage::new(800, 434);
        // The pipe may take a frame or two before ffmpeg's exit breaks it.
        let mut err = None;
        for _ in 0..50 {
            if let Err(e) = v.push(&frame) {
                err = Some(e);
                break;
            }
        }
        let e = match err {
            Some(e) => e,
            None => v.finish().unwrap_err(),
        };
        let m = e.to_string();
        assert!(m.contains("m.mp4") && m.contains("ffmpeg"), "{m}");
        assert!(m.contains("Unknown encoder libx264 (fake)"), "{m}");
        assert!(m.contains("exit status: 3"), "{m}");
        assert!(!out.exists());
        assert_eq!(
            fs::read_dir(dir.path()).unwrap().count(),
            1,
            "a temporary file was left"
        );
    }
}
