//! `timings.json`: the seconds of every job and the critical path.

use std::path::Path;

use steerlab_data::atomic::write_atomic;
use steerlab_study::jobs::Graph;
use steerlab_study::layout::files;
use steerlab_study::markers::{self, JobState};

use crate::error::Result;

/// `timings.json`: every finished job's seconds and host, and the critical path (the longest
/// chain of dependent jobs: the least wall time any number of workers could reach).
pub(crate) fn write_timings(graph: &Graph, dir: &Path) -> Result<()> {
    // One read of each job's markers.
    let done: Vec<Option<markers::Done>> = graph
        .jobs
        .iter()
        .map(|j| match markers::state(dir, j) {
            JobState::Done(d) => Some(d),
            _ => None,
        })
        .collect();
    let seconds_of = |i: usize| done[i].as_ref().map_or(0.0, |d| d.seconds);
    let (path, critical) = graph.critical_path(|j| {
        graph
            .jobs
            .iter()
            .position(|x| x.id == j.id)
            .map_or(0.0, seconds_of)
    });
    let jobs: Vec<serde_json::Value> = graph
        .jobs
        .iter()
        .zip(&done)
        .filter_map(|(j, d)| {
            let d = d.as_ref()?;
            Some(serde_json::json!({
                "stage": j.id,
                "seconds": d.seconds,
                "host": d.host,
                "critical_path": path.contains(&j.id),
            }))
        })
        .collect();
    let total: f64 = (0..graph.jobs.len()).map(seconds_of).sum();
    let json = serde_json::json!({
        "jobs": jobs,
        "job_seconds_total": total,
        "critical_path": path,
        "critical_path_seconds": critical,
    });
    write_atomic(
        &dir.join(files::TIMINGS_JSON),
        (serde_json::to_string_pretty(&json)? + "\n").as_bytes(),
    )?;
    Ok(())
}
