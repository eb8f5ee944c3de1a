//! Where the Slurm programs are: `sbatch` as given (a path, or a name on `PATH`), `squeue`
//! and `scancel` beside it.

use std::path::{Path, PathBuf};

/// `name` (the program `sbatch` names) found: as a path if it has a `/`, else on `PATH`
/// ([`steerlab_data::process::find_program`], the one lookup of every external program).
pub(super) fn find_program(name: &str) -> Option<PathBuf> {
    steerlab_data::process::find_program(name, None)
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
