//! The run folder's other files: the `metrics.csv` and `timings.csv` rows, `provenance.json`
//! (one entry per session), and the temporaries a killed session left.

use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use tch::Device;

use super::{ALIGN_HEADER, METRICS_HEADER, TIMINGS_HEADER, files};
use crate::error::{NnError, Result};
use crate::safetensors::write_bytes_atomic;

/// Writes `header` and `rows`, a line each, to the CSV file `path`, atomically.
pub(super) fn write_rows(path: &Path, header: &str, rows: &[String]) -> Result<()> {
    let mut text = String::with_capacity(64 * (rows.len() + 1));
    text.push_str(header);
    text.push('\n');
    for r in rows {
        text.push_str(r);
        text.push('\n');
    }
    write_bytes_atomic(path, text.as_bytes())
}

/// The per-epoch rows of a run folder's CSV files, one line each without the header.
#[derive(Debug, Default)]
pub(super) struct EpochRows {
    /// `metrics.csv`.
    pub(super) metrics: Vec<String>,
    /// `timings.csv`.
    pub(super) timings: Vec<String>,
    /// `align.csv` (CORAL and DANN runs; empty for others).
    pub(super) align: Vec<String>,
}

/// The rows of `metrics.csv`, `timings.csv` and `align.csv` in `run_dir` of the first
/// `completed` epochs (`metrics.csv` must have them; the others may be short or missing).
pub(super) fn read_epoch_rows(run_dir: &Path, completed: usize) -> Result<EpochRows> {
    let metrics_rows = read_rows(
        &run_dir.join(files::METRICS),
        METRICS_HEADER,
        completed,
        true,
    )?;
    let timings_rows = read_rows(
        &run_dir.join(files::TIMINGS),
        TIMINGS_HEADER,
        completed,
        false,
    )?;
    let align = read_rows(&run_dir.join(files::ALIGN), ALIGN_HEADER, completed, false)?;
    Ok(EpochRows {
        metrics: metrics_rows,
        timings: timings_rows,
        align,
    })
}

/// The first `keep` data rows of a CSV written by [`write_rows`] (rows past the checkpoint's
/// epoch are dropped: they come from an epoch whose `last` was not written). With `required`,
/// fewer rows than `keep` (or no file) is an error.
fn read_rows(path: &Path, header: &str, keep: usize, required: bool) -> Result<Vec<String>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound && (!required || keep == 0) => {
            return Ok(Vec::new());
        }
        Err(e) => return Err(NnError::io(path, e)),
    };
    let mut lines = text.lines();
    if lines.next() != Some(header) && required {
        return Err(NnError::RunFolder {
            path: path.into(),
            reason: format!("line 1: expected the header {header:?}"),
        });
    }
    let rows: Vec<String> = lines.take(keep).map(str::to_string).collect();
    if required && rows.len() < keep {
        return Err(NnError::RunFolder {
            path: path.into(),
            reason: format!(
                "has {} epoch rows, but the last checkpoint is after epoch {keep}",
                rows.len()
            ),
        });
    }
    Ok(rows)
}

/// Removes the temporary files a killed session left in `run_dir` (the names of
/// [`steerlab_data::atomic::temp_path`], `.NAME.tmp-PID-N`, and steerlab 0.1's `.NAME.tmp-PID`,
/// recognised by [`steerlab_data::atomic::temp_owner`]): they never replaced a file, so nothing
/// of the run is in them. Temporaries of this process are kept.
pub(super) fn remove_stale_temporaries(run_dir: &Path) -> Result<()> {
    let removed =
        steerlab_data::atomic::remove_stale_temps(run_dir).map_err(|e| NnError::io(run_dir, e))?;
    for p in removed {
        tracing::info!(file = %p.display(), "removed a stale temporary file");
    }
    Ok(())
}

/// `cpu`, `cuda:N`, `mps`, `vulkan`.
pub fn device_name(device: Device) -> String {
    match device {
        Device::Cpu => "cpu".into(),
        Device::Cuda(n) => format!("cuda:{n}"),
        Device::Mps => "mps".into(),
        Device::Vulkan => "vulkan".into(),
    }
}

fn cpu_model() -> Option<String> {
    let info = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    info.lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_string())
}

/// Appends this session to `provenance.json` (atomically).
pub(super) fn write_provenance(run_dir: &Path, kind: &str, device: Device) -> Result<()> {
    let path = run_dir.join(files::PROVENANCE);
    // An unreadable record is started afresh rather than blocking training.
    let mut provenance = steerlab_spec::run::Provenance::read(&path).unwrap_or_default();
    let host = std::fs::read_to_string("/etc/hostname")
        .ok()
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty());
    provenance.sessions.push(steerlab_spec::run::Session {
        kind: kind.to_string(),
        unix_time_s: SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .ok()
            .map(|d| d.as_secs()),
        host,
        cpu: cpu_model(),
        cpus: std::thread::available_parallelism()
            .ok()
            .map(|n| n.get() as u64),
        torch_threads: Some(i64::from(tch::get_num_threads())),
        device: Some(device_name(device)),
        gpu: crate::backend::gpu_description(device),
        deterministic: crate::backend::deterministic().then_some(true),
        steerlab_version: Some(env!("CARGO_PKG_VERSION").to_string()),
    });
    let text = provenance.to_json();
    write_bytes_atomic(&path, text.as_bytes())
}
