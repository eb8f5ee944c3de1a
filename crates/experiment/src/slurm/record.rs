//! `DIR/jobs/slurm/submitted.json`: the last submission, read back to adopt its jobs (and for
//! `status`), written after every submission.

use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use steerlab_data::atomic::write_atomic;
use steerlab_study::jobs::Graph;

use super::{Submission, submitted_path};
use crate::error::{Result, ResultExt};

/// `submitted.json` as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct SubmittedFile {
    /// The experiment folder (absolute).
    dir: String,
    /// When, seconds since the Unix epoch.
    submitted_unix_s: f64,
    /// `squeue` program.
    squeue: String,
    /// `scancel` program.
    scancel: String,
    /// One entry per job of the submission.
    pub(super) jobs: Vec<SubmittedJob>,
}

/// One job of `submitted.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct SubmittedJob {
    pub(super) id: String,
    pub(super) slurm_id: String,
    pub(super) hash: String,
    adopted: bool,
}

impl SubmittedFile {
    /// The submission it records.
    pub(super) fn submission(self) -> Submission {
        Submission {
            jobs: self
                .jobs
                .iter()
                .map(|j| (j.id.clone(), j.slurm_id.clone()))
                .collect(),
            adopted: self
                .jobs
                .iter()
                .filter(|j| j.adopted)
                .map(|j| j.id.clone())
                .collect(),
            squeue: self.squeue,
            scancel: self.scancel,
        }
    }
}

/// The `submitted.json` of `dir`, or `None` when there is none.
pub(super) fn read_submitted(dir: &Path) -> Result<Option<SubmittedFile>> {
    let p = submitted_path(dir);
    match std::fs::read_to_string(&p) {
        Ok(text) => serde_json::from_str(&text)
            .map(Some)
            .with_context(|| format!("reading {}", p.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("reading {}", p.display())),
    }
}

/// Writes `sub` (of the experiment folder `dir_s`, the hashes from `graph`) as the
/// `submitted.json` of `dir`.
pub(super) fn write_submitted(
    dir: &Path,
    dir_s: String,
    graph: &Graph,
    sub: &Submission,
) -> Result<()> {
    let record = SubmittedFile {
        dir: dir_s,
        submitted_unix_s: SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64()),
        squeue: sub.squeue.clone(),
        scancel: sub.scancel.clone(),
        jobs: sub
            .jobs
            .iter()
            .map(|(id, sid)| SubmittedJob {
                id: id.clone(),
                slurm_id: sid.clone(),
                hash: graph.get(id).map(|j| j.hash.clone()).unwrap_or_default(),
                adopted: sub.adopted.contains(id),
            })
            .collect(),
    };
    let p = submitted_path(dir);
    let text = serde_json::to_string_pretty(&record).expect("plain struct") + "\n";
    write_atomic(&p, text.as_bytes()).with_context(|| format!("writing {}", p.display()))?;
    Ok(())
}
