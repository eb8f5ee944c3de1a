//! The one way steerlab writes a file: into a temporary file beside it, synced to disk, then
//! renamed over the destination. A reader, or a later run after a crash or a `kill -9`, sees
//! the old file or the new one, never a part of either.
//!
//! Temporary names are `.NAME.tmp-PID-N`: hidden, unique per process (`PID`) and per write
//! (`N`, a process-wide counter), so two writers of one process or of two processes never
//! share a temporary file. [`temp_owner`] recognises the names, so a resumed job can remove
//! what a killed one left behind ([`remove_stale_temps`]).
//!
//! ```
//! let dir = tempfile::tempdir().unwrap();
//! let p = dir.path().join("results.json");
//! steerlab_data::atomic::write_atomic(&p, b"{}\n").unwrap();
//! assert_eq!(std::fs::read(&p).unwrap(), b"{}\n");
//! ```

use std::ffi::OsString;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// A failed atomic write: the destination, what was being done and the I/O error.
#[derive(Debug, thiserror::Error)]
#[error("writing {}: {action}: {source}", path.display())]
pub struct AtomicWriteError {
    /// The destination file.
    pub path: PathBuf,
    /// The step that failed (`creating the temporary file`, `syncing`, `renaming into place`…).
    pub action: &'static str,
    /// The cause.
    #[source]
    pub source: io::Error,
}

/// The marker between a file name and the owner's process id in a temporary name.
pub const TEMP_MARKER: &str = ".tmp-";

static SEQ: AtomicU64 = AtomicU64::new(0);

/// A fresh temporary path beside `path`: `.NAME.tmp-PID-N` in the same folder (so the final
/// rename never crosses file systems).
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| OsString::from("file"), |n| n.to_os_string());
    let n = SEQ.fetch_add(1, Ordering::Relaxed);
    let mut tmp = OsString::from(".");
    tmp.push(name);
    tmp.push(format!("{TEMP_MARKER}{}-{n}", std::process::id()));
    path.with_file_name(tmp)
}

/// The process id that owns `file_name` if it is one of [`temp_path`]'s names, else `None`.
///
/// ```
/// use steerlab_data::atomic::temp_owner;
/// assert_eq!(temp_owner(".best.tmp-4242-0"), Some(4242));
/// assert_eq!(temp_owner(".best.tmp-4242"), Some(4242));
/// assert_eq!(temp_owner("best"), None);
/// assert_eq!(temp_owner(".notes.tmp-x"), None);
/// ```
pub fn temp_owner(file_name: &str) -> Option<u32> {
    if !file_name.starts_with('.') {
        return None;
    }
    let (_, rest) = file_name.rsplit_once(TEMP_MARKER)?;
    // `PID-N`, or `PID` alone as steerlab 0.1's checkpoints named them.
    let (pid, n) = rest.split_once('-').unwrap_or((rest, "0"));
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    (digits(pid) && digits(n))
        .then(|| pid.parse().ok())
        .flatten()
}

/// Removes the temporaries in `dir` that another process left ([`temp_owner`] is some other
/// pid): they never replaced a file, so nothing is lost. Returns the removed paths.
pub fn remove_stale_temps(dir: &Path) -> io::Result<Vec<PathBuf>> {
    let me = std::process::id();
    let mut removed = Vec::new();
    for entry in std::fs::read_dir(dir)?.flatten() {
        let name = entry.file_name();
        let Some(owner) = name.to_str().and_then(temp_owner) else {
            continue;
        };
        if owner != me {
            let p = entry.path();
            std::fs::remove_file(&p)?;
            removed.push(p);
        }
    }
    Ok(removed)
}

/// Removes the file `path` if it exists: a missing file is not an error (the remove of a stale
/// output before a new run writes it).
pub fn remove_if_exists(path: &Path) -> io::Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
        r => r,
    }
}

/// Writes `bytes` to `path` atomically (see the module docs). The folder must exist.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), AtomicWriteError> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes).map_err(|source| AtomicWriteError {
        path: path.to_path_buf(),
        action: "writing the temporary file",
        source,
    })?;
    f.commit()
}

/// A file being written atomically: write into it (it buffers), then [`AtomicFile::commit`]
/// it into place. Dropped without a commit, the temporary file is removed and the destination
/// is untouched.
#[derive(Debug)]
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Starts writing `path` (creates the temporary file beside it).
    pub fn create(path: &Path) -> Result<Self, AtomicWriteError> {
        let tmp = temp_path(path);
        let file = File::create(&tmp).map_err(|source| AtomicWriteError {
            path: path.to_path_buf(),
            action: "creating the temporary file",
            source,
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            file: Some(BufWriter::new(file)),
        })
    }

    /// The destination.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The temporary file's path.
    pub fn temp(&self) -> &Path {
        &self.tmp
    }

    /// The underlying file (after flushing the buffer), e.g. to seek or to memory-map it.
    pub fn file_mut(&mut self) -> io::Result<&mut File> {
        let w = self.file.as_mut().expect("not committed");
        w.flush()?;
        Ok(w.get_mut())
    }

    /// Flushes, syncs and renames the file into place, then syncs the folder (where the
    /// platform can open one) so the rename itself is durable.
    pub fn commit(mut self) -> Result<(), AtomicWriteError> {
        let err = |action| {
            let path = self.path.clone();
            move |source| AtomicWriteError {
                path,
                action,
                source,
            }
        };
        let w = self.file.take().expect("commit once");
        let file = w
            .into_inner()
            .map_err(|e| e.into_error())
            .map_err(err("writing the temporary file"))?;
        file.sync_all().map_err(err("syncing"))?;
        drop(file);
        std::fs::rename(&self.tmp, &self.path).map_err(err("renaming into place"))?;
        if let Some(dir) = self.path.parent() {
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            if let Ok(d) = File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.file.as_mut().expect("not committed").write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file.as_mut().expect("not committed").flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_replace_and_leave_no_temporary() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.txt");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        let names: Vec<_> = std::fs::read_dir(d.path()).unwrap().flatten().collect();
        assert_eq!(names.len(), 1);
    }

    #[test]
    fn an_uncommitted_file_leaves_the_destination_alone() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.txt");
        write_atomic(&p, b"old").unwrap();
        {
            let mut f = AtomicFile::create(&p).unwrap();
            f.write_all(b"new, half written").unwrap();
            assert!(f.temp().exists());
        }
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
    }

    #[test]
    fn temp_names_are_unique_and_recognised() {
        let p = Path::new("/x/best");
        let (a, b) = (temp_path(p), temp_path(p));
        assert_ne!(a, b);
        let name = a.file_name().unwrap().to_str().unwrap();
        assert_eq!(temp_owner(name), Some(std::process::id()));
    }

    #[test]
    fn stale_temps_of_other_processes_are_removed_own_kept() {
        let d = tempfile::tempdir().unwrap();
        let stale = d.path().join(".best.tmp-999999999-3");
        std::fs::write(&stale, b"x").unwrap();
        let own = temp_path(&d.path().join("last"));
        std::fs::write(&own, b"y").unwrap();
        let keep = d.path().join("notes.tmp-12-1");
        std::fs::write(&keep, b"z").unwrap();
        let removed = remove_stale_temps(d.path()).unwrap();
        assert_eq!(removed, vec![stale.clone()]);
        assert!(!stale.exists() && own.exists() && keep.exists());
    }

    #[test]
    fn a_missing_folder_is_an_error_naming_the_file() {
        let e = write_atomic(Path::new("/nonexistent-dir-steerlab/x.json"), b"1").unwrap_err();
        assert!(e.to_string().contains("x.json"), "{e}");
    }
}
