//! External programs (ffmpeg, ffprobe, sbatch, …): the one place that finds them
//! ([`find_program`], [`Program::find`]), starts them ([`Program::spawn`],
//! [`Program::output`]) and says what went wrong ([`CommandError`]: not found, could not be
//! started, exited with a failure status and its error output), and the one `ffprobe` probe of
//! a video ([`probe_video`], [`VideoInfo`]).
//!
//! Libraries map a [`CommandError`] into their own error types, with the texts their users
//! know (e.g. `ffmpeg not found on PATH: install ffmpeg …`); this module's own texts are for
//! callers that have none.
//!
//! ## How a program is found
//!
//! [`find_program`] resolves `name` like this:
//!
//! 1. an empty name is not found;
//! 2. a name holding a path separator (`/`, and `\` on Windows), e.g. `/opt/slurm/bin/sbatch`
//!    or `./fake/ffmpeg`, is that path, found when it is an executable file (the search path is
//!    not consulted, nothing is appended);
//! 3. any other name is looked up in the folders of `search_path` (`PATH` syntax; `None`: the
//!    `PATH` environment variable, and nothing is found when it is unset), in order: the first
//!    `FOLDER/NAME` followed by the platform's executable suffix (`.exe` on Windows, nothing
//!    elsewhere) that is an executable file. **Empty entries are skipped**: an empty entry
//!    means the current folder to a POSIX shell, and a program is never taken from the current
//!    folder by accident.
//!
//! "Executable" is a regular file with an execute bit on Unix, any regular file elsewhere.
//!
//! This is the lookup the report's movie writer had (rule 3, with a `search_path` for tests),
//! with rule 2 added for the Slurm launcher, whose own lookup took a name with a `/` as a
//! path. The Slurm lookup differed from this one in rule 3: it did not skip empty `PATH`
//! entries (an empty entry became a lookup of `NAME` relative to the current folder), it added
//! no executable suffix and it always read `PATH`; this module keeps the report's rule, which
//! skips them. `find_program(name, None)` serves the launcher: names with a `/` behave as they
//! did, bare names are found on `PATH` as before except through an empty entry.
//!
//! ## Reference
//!
//! - ripgrep's `grep-cli` crate, `process.rs` (`CommandError`: a typed error of a child
//!   process with its error output) and `decompress.rs` (resolving a program once).

mod probe;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output};

pub use probe::{FrameCount, ProbeError, StreamProblem, VideoInfo, probe_video};

/// How many bytes of a program's error output an error message keeps ([`stderr_tail`]).
pub const STDERR_TAIL_BYTES: usize = 2000;

/// The executable `name` (see the [module docs](self) for the rule): a path when `name` holds
/// a path separator, else the first `FOLDER/NAME` (plus the platform's executable suffix) in
/// the folders of `search_path` (`PATH` syntax; `None`: the `PATH` environment variable),
/// skipping empty entries. `None` when there is none.
pub fn find_program(name: &str, search_path: Option<&OsStr>) -> Option<PathBuf> {
    if name.is_empty() {
        return None;
    }
    if name.chars().any(std::path::is_separator) {
        let p = PathBuf::from(name);
        return is_executable(&p).then_some(p);
    }
    let env;
    let path = match search_path {
        Some(p) => p,
        None => {
            env = std::env::var_os("PATH")?;
            env.as_os_str()
        }
    };
    std::env::split_paths(path)
        .filter(|d| !d.as_os_str().is_empty())
        .map(|d| d.join(format!("{name}{}", std::env::consts::EXE_SUFFIX)))
        .find(|p| is_executable(p))
}

#[cfg(unix)]
fn is_executable(p: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

#[cfg(not(unix))]
fn is_executable(p: &Path) -> bool {
    p.is_file()
}

/// At most the last `max` bytes of `s` (from a line start when the cut falls inside a line
/// and a later line starts within them), trimmed.
pub fn stderr_tail(s: &str, max: usize) -> String {
    let s = s.trim();
    if s.len() <= max {
        return s.to_string();
    }
    let mut start = s.len() - max;
    while !s.is_char_boundary(start) {
        start += 1;
    }
    let t = &s[start..];
    t.find('\n').map_or(t, |i| &t[i + 1..]).to_string()
}

/// Why an external program could not do its work.
#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    /// [`find_program`] found no such program.
    #[error("{program} not found on PATH")]
    NotFound {
        /// The name looked for, e.g. `ffmpeg`.
        program: String,
    },
    /// The program was found but could not be started.
    #[error("{program} ({}) could not be started: {source}", path.display())]
    Start {
        /// The name, e.g. `ffmpeg`.
        program: String,
        /// Where it was found.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The program ran and exited with a failure status.
    #[error("{program} failed ({status}){}", fmt_stderr(stderr))]
    Exited {
        /// The name, e.g. `ffprobe`.
        program: String,
        /// Its exit status.
        status: ExitStatus,
        /// Its error output, whole (the message shows the last [`STDERR_TAIL_BYTES`]).
        stderr: String,
    },
}

fn fmt_stderr(stderr: &str) -> String {
    let s = stderr_tail(stderr, STDERR_TAIL_BYTES);
    if s.is_empty() {
        String::new()
    } else {
        format!(": {s}")
    }
}

impl CommandError {
    /// The program's name, e.g. `ffmpeg`.
    pub fn program(&self) -> &str {
        match self {
            CommandError::NotFound { program }
            | CommandError::Start { program, .. }
            | CommandError::Exited { program, .. } => program,
        }
    }
}

/// A program found once ([`Program::find`]) and run as often as needed; its failures come
/// back as [`CommandError`]s naming it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Program {
    name: String,
    path: PathBuf,
}

impl Program {
    /// Finds `name` with [`find_program`].
    ///
    /// # Errors
    ///
    /// [`CommandError::NotFound`] when there is no such program.
    pub fn find(name: &str, search_path: Option<&OsStr>) -> Result<Self, CommandError> {
        match find_program(name, search_path) {
            Some(path) => Ok(Self {
                name: name.to_string(),
                path,
            }),
            None => Err(CommandError::NotFound {
                program: name.to_string(),
            }),
        }
    }

    /// The name it was found by, e.g. `ffmpeg`.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Where it was found.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A [`Command`] running this program, to add the arguments to.
    pub fn command(&self) -> Command {
        Command::new(&self.path)
    }

    /// Starts `cmd` (made by [`Program::command`]).
    ///
    /// # Errors
    ///
    /// [`CommandError::Start`] when it cannot be started.
    pub fn spawn(&self, cmd: &mut Command) -> Result<Child, CommandError> {
        cmd.spawn().map_err(|e| self.start_error(e))
    }

    /// Runs `cmd` (made by [`Program::command`]) to its end, collecting its output (standard
    /// output and error as `cmd` sets them; captured by default).
    ///
    /// # Errors
    ///
    /// [`CommandError::Start`] when it cannot be started, [`CommandError::Exited`] (with its
    /// error output) when it exits with a failure status.
    pub fn output(&self, cmd: &mut Command) -> Result<Output, CommandError> {
        let out = cmd.output().map_err(|e| self.start_error(e))?;
        if !out.status.success() {
            return Err(self.exited(out.status, &out.stderr));
        }
        Ok(out)
    }

    /// The [`CommandError::Exited`] of this program with `status` and error output `stderr`
    /// (for callers that wait for a spawned child themselves).
    pub fn exited(&self, status: ExitStatus, stderr: &[u8]) -> CommandError {
        CommandError::Exited {
            program: self.name.clone(),
            status,
            stderr: String::from_utf8_lossy(stderr).into_owned(),
        }
    }

    fn start_error(&self, source: std::io::Error) -> CommandError {
        CommandError::Start {
            program: self.name.clone(),
            path: self.path.clone(),
            source,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(unix)]
    fn executable(path: &Path) {
        use std::os::unix::fs::PermissionsExt;
        std::fs::write(path, "#!/bin/sh\nexit 0\n").unwrap();
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755)).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn test_find_program_searches_the_given_path_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        std::fs::create_dir(&a).unwrap();
        std::fs::create_dir(&b).unwrap();
        executable(&b.join("tool"));
        // Not executable: passed over.
        std::fs::write(a.join("tool"), "x").unwrap();
        let path = std::env::join_paths([&a, &b]).unwrap();
        assert_eq!(find_program("tool", Some(&path)), Some(b.join("tool")));
        executable(&a.join("tool"));
        assert_eq!(find_program("tool", Some(&path)), Some(a.join("tool")));
        assert_eq!(find_program("other", Some(&path)), None);
        assert_eq!(find_program("", Some(&path)), None);
        // A folder is not a program.
        std::fs::create_dir(b.join("dir")).unwrap();
        assert_eq!(find_program("dir", Some(&path)), None);
    }

    #[cfg(unix)]
    #[test]
    fn test_find_program_takes_a_name_with_a_slash_as_a_path() {
        let dir = tempfile::tempdir().unwrap();
        let tool = dir.path().join("tool");
        executable(&tool);
        let name = tool.to_str().unwrap();
        let empty = std::ffi::OsString::new();
        assert_eq!(find_program(name, Some(&empty)), Some(tool.clone()));
        assert_eq!(find_program(&format!("{name}-missing"), None), None);
        assert!(find_program("sh", None).is_some());
    }

    #[cfg(unix)]
    #[test]
    fn test_find_program_skips_empty_path_entries() {
        let dir = tempfile::tempdir().unwrap();
        // Only an empty entry (the current folder to a shell) and a folder without it.
        let path = std::env::join_paths([Path::new(""), dir.path()]).unwrap();
        assert_eq!(find_program("Cargo.toml", Some(&path)), None);
    }

    #[cfg(unix)]
    #[test]
    fn test_program_errors_name_the_program() {
        let e = Program::find("steerlab-no-such-program", None).unwrap_err();
        assert!(matches!(e, CommandError::NotFound { .. }));
        assert_eq!(e.to_string(), "steerlab-no-such-program not found on PATH");
        let sh = Program::find("sh", None).unwrap();
        assert_eq!(sh.name(), "sh");
        let out = sh
            .output(sh.command().args(["-c", "echo out; echo oops >&2; exit 3"]))
            .unwrap_err();
        assert_eq!(out.program(), "sh");
        let CommandError::Exited { status, stderr, .. } = &out else {
            panic!("{out:?}");
        };
        assert_eq!(status.code(), Some(3));
        assert_eq!(stderr, "oops\n");
        assert_eq!(out.to_string(), "sh failed (exit status: 3): oops");
        let ok = sh.output(sh.command().args(["-c", "echo fine"])).unwrap();
        assert_eq!(ok.stdout, b"fine\n");
        let dir = tempfile::tempdir().unwrap();
        let gone = Program {
            name: "gone".into(),
            path: dir.path().join("gone"),
        };
        let e = gone.spawn(&mut gone.command()).unwrap_err();
        assert!(matches!(e, CommandError::Start { .. }), "{e:?}");
        assert!(e.to_string().starts_with("gone ("), "{e}");
    }

    #[test]
    fn test_stderr_tail_keeps_the_end_from_a_line_start() {
        assert_eq!(stderr_tail("  short \n", 10), "short");
        let long = format!("{}\nlast line", "x".repeat(50));
        assert_eq!(stderr_tail(&long, 20), "last line");
        assert_eq!(stderr_tail("ééééé", 3), "é");
    }
}
