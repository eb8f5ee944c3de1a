//! Opening a run folder given on the command line: its checkpoint, or, for a folder that is
//! not a run but holds runs (a study cell such as `runs/pilotnet-finetuned-flipped`, with
//! `seed-1/`, `seed-2/`, …), an error that says so and lists them.

use std::path::{Path, PathBuf};

use crate::error::{NnError, Result};

/// Which checkpoint of a run (`--checkpoint`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Checkpoint {
    /// Lowest validation MSE (`best.safetensors`).
    #[default]
    Best,
    /// The latest epoch (`last.safetensors`).
    Last,
}

impl Checkpoint {
    /// The names of `--checkpoint`, each with its help.
    pub const CHOICES: &'static [(&'static str, &'static str)] = &[
        ("best", "Lowest validation MSE"),
        ("last", "The latest epoch"),
    ];

    /// `best` or `last`.
    pub fn name(self) -> &'static str {
        match self {
            Checkpoint::Best => "best",
            Checkpoint::Last => "last",
        }
    }

    /// File of this checkpoint in the run folder `run` ([`run_checkpoint`]: a folder of runs
    /// is an error listing them).
    pub fn path(self, run: &Path) -> Result<PathBuf> {
        run_checkpoint(run, &format!("{}.safetensors", self.name()))
    }
}

impl std::str::FromStr for Checkpoint {
    type Err = NnError;

    /// `best` or `last`.
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "best" => Ok(Checkpoint::Best),
            "last" => Ok(Checkpoint::Last),
            _ => Err(NnError::UnknownOption {
                what: "checkpoint".into(),
                name: s.into(),
                expected: "best or last".into(),
            }),
        }
    }
}

/// The checkpoint `file_name` (`best.safetensors`, `last.safetensors`) of the run folder
/// `run`. A folder without it whose sub-folders hold it is refused as a study cell, naming
/// the runs inside; otherwise the path is returned as it is (a missing file is then the
/// loader's "No such file" error, naming it).
pub fn run_checkpoint(run: &Path, file_name: &str) -> Result<PathBuf> {
    let path = run.join(file_name);
    if path.exists() || !run.is_dir() {
        return Ok(path);
    }
    let runs = runs_inside(run, file_name);
    if runs.is_empty() {
        return Ok(path);
    }
    let listed: Vec<String> = runs.iter().map(|r| r.display().to_string()).collect();
    Err(NnError::RunFolder {
        path: run.to_path_buf(),
        reason: format!(
            "not a run (no {file_name}) but a folder holding runs (a study cell): {}; give one \
             of them",
            listed.join(", ")
        ),
    })
}

/// The sub-folders of `dir` that hold `file_name`, sorted.
fn runs_inside(dir: &Path, file_name: &str) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut runs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join(file_name).is_file())
        .collect();
    runs.sort();
    runs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_study_cell_lists_its_runs_and_a_run_is_its_checkpoint() {
        let d = tempfile::tempdir().unwrap();
        let cell = d.path().join("pilotnet-source");
        for s in ["seed-2", "seed-1"] {
            std::fs::create_dir_all(cell.join(s)).unwrap();
            std::fs::write(cell.join(s).join("best.safetensors"), b"x").unwrap();
        }
        std::fs::create_dir_all(cell.join("logs")).unwrap();
        let e = run_checkpoint(&cell, "best.safetensors")
            .unwrap_err()
            .to_string();
        let one = cell.join("seed-1").display().to_string();
        let two = cell.join("seed-2").display().to_string();
        assert!(
            e.contains("not a run") && e.contains(&format!("(a study cell): {one}, {two};")),
            "{e}"
        );
        assert!(!e.contains("logs"), "{e}");
        let run = cell.join("seed-1");
        assert_eq!(
            run_checkpoint(&run, "best.safetensors").unwrap(),
            run.join("best.safetensors")
        );
        // No runs inside: the path as it is, for the loader to name.
        let empty = d.path().join("empty");
        std::fs::create_dir_all(&empty).unwrap();
        assert_eq!(
            run_checkpoint(&empty, "last.safetensors").unwrap(),
            empty.join("last.safetensors")
        );
    }
}
