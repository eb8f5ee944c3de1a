//! Where the Slurm programs are: `sbatch` as given (a path, or a name on `PATH`), `squeue`
//! and `scancel` beside it.

use std::path::{Path, PathBuf};

/// `name` (the program `sbatch` names) found: as a path if it has a `/`, else on `PATH`.
pub(super) fn find_program(name: &str) -> Option<PathBuf> {
    if name.is_empty() {
        return None;
    }
    if name.contains('/') {
        let p = PathBuf::from(name);
        return is_executable(&p).then_some(p);
    }
    let paths = std::env::var_os("PATH")?;
    std::env::split_paths(&paths)
        .map(|d| d.join(name))
        .find(|p| is_executable(p))
}

fn is_executable(p: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        p.metadata()
            .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
    }
    #[cfg(not(unix))]
    {
        p.is_file()
    }
}

/// `squeue` / `scancel` beside `sbatch` when that is a path, else the bare name.
pub(super) fn sibling(sbatch: &str, name: &str) -> String {
    match Path::new(sbatch).parent() {
        Some(parent) if sbatch.contains('/') => parent.join(name).display().to_string(),
        _ => name.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn programs_and_siblings() {
        assert_eq!(sibling("sbatch", "squeue"), "squeue");
        assert_eq!(
            sibling("/opt/slurm/bin/sbatch", "scancel"),
            "/opt/slurm/bin/scancel"
        );
        assert!(find_program("sh").is_some());
        assert!(find_program("steerlab-no-such-program").is_none());
    }
}
