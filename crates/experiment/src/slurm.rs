//! The study's job graph on a Slurm cluster (`steerlab experiment --launcher slurm`).
//!
//! [`submit`] hands every job of a [`Graph`] that is not finished to `sbatch`, in graph order,
//! each depending (`--dependency=afterok:…`) on the Slurm jobs of its unfinished
//! dependencies; [`wait`] then follows them with `squeue` and the jobs' own marker files
//! ([`markers`]) until all are done or one fails. Each Slurm job runs one generated batch
//! script, `DIR/jobs/slurm/<id>.sh`, which execs
//!
//! ```text
//! EXE experiment run-job DIR JOB_ID --device DEVICE
//! ```
//!
//! on the experiment folder `DIR`, which every node must see at the same (absolute) path: a
//! shared folder. `run-job` writes the job's started / done / failed markers itself, so no
//! lock is ever shared between nodes. The job's output (stdout and stderr) goes to its log,
//! `DIR/jobs/logs/<id>.log` (appended: a rerun's output follows the earlier attempt's).
//! `sbatch` passes the submitting environment on (its default `--export=ALL`), so the
//! libtorch environment of the submitting shell reaches the jobs.
//!
//! ```text
//! DIR/jobs/slurm/
//!   <id>.sh           the batch script of job <id>
//!   submitted.json    the last submission: each job's id, Slurm job id and hash
//! ```
//!
//! Submitting again resumes: finished jobs are skipped, and jobs of the previous submission
//! that are still queued or running in Slurm with the same hash are kept (adopted, not
//! submitted twice). A job still queued or running from a submission with other inputs, or
//! running in a local run, is a collision: [`submit`] refuses and names it.
//!
//! Every Slurm job is submitted with `--kill-on-invalid-dep=yes`: when a dependency fails,
//! Slurm cancels its dependants (state `CANCELLED`, reason `DependencyNeverSatisfied`) instead
//! of leaving them pending forever (without the flag they stay `PENDING` with that reason on a
//! cluster whose `DependencyParameters` lacks `kill_invalid_depend`); [`wait`] cancels them
//! itself too, so nothing is left pending either way.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result, anyhow, bail};
use serde::{Deserialize, Serialize};
use steerlab_data::atomic::write_atomic;
use steerlab_study::jobs::{Graph, Job};
use steerlab_study::markers::{self, JobState};

/// How [`submit`] hands jobs to Slurm.
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmOptions {
    /// The steerlab executable the jobs run (`EXE experiment run-job …`); made absolute.
    pub exe: PathBuf,
    /// `--device` of every job (`cpu`, `cuda`, …).
    pub device: String,
    /// `--cpus-per-task` of every job (the study's `threads_per_job`); at least 1.
    pub cpus_per_task: usize,
    /// Whether every job that runs a model (train, eval, saliency) asks for one GPU
    /// (`--gres=gpu:1`, for `--device cuda`); data and report jobs never do.
    pub gpu: bool,
    /// Flags passed to every `sbatch` after steerlab's own (so they can override them):
    /// `--partition=…`, `--account=…`, `--time=…`.
    pub extra: Vec<String>,
    /// The `sbatch` program: a name looked up on `PATH` (default `sbatch`) or a path.
    /// `squeue` and `scancel` are taken from the same folder when it is a path.
    pub sbatch: String,
}

impl SlurmOptions {
    /// Options for `exe` on `device`: one CPU per task, no GPU, no extra flags, `sbatch` from
    /// `PATH`.
    pub fn new(exe: impl Into<PathBuf>, device: impl Into<String>) -> Self {
        Self {
            exe: exe.into(),
            device: device.into(),
            cpus_per_task: 1,
            gpu: false,
            extra: Vec::new(),
            sbatch: "sbatch".into(),
        }
    }
}

/// What [`submit`] handed to Slurm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Submission {
    /// `(job id, Slurm job id)` of every unfinished job, in graph order (submitted now, or
    /// adopted from the previous submission).
    pub jobs: Vec<(String, String)>,
    /// The ids (of `jobs`) that were adopted: still queued or running from the previous
    /// submission, with the same hash.
    #[serde(default)]
    pub adopted: Vec<String>,
    /// The `squeue` program [`wait`] polls.
    pub squeue: String,
    /// The `scancel` program [`wait`] cancels with.
    pub scancel: String,
}

impl Submission {
    /// The Slurm job id of job `id`.
    pub fn slurm_id(&self, id: &str) -> Option<&str> {
        self.jobs
            .iter()
            .find(|(j, _)| j == id)
            .map(|(_, s)| s.as_str())
    }
}

/// `DIR/jobs/slurm/`: the batch scripts and `submitted.json`.
pub fn slurm_dir(dir: &Path) -> PathBuf {
    markers::jobs_dir(dir).join("slurm")
}

/// `DIR/jobs/slurm/submitted.json`.
pub fn submitted_path(dir: &Path) -> PathBuf {
    slurm_dir(dir).join("submitted.json")
}

/// `DIR/jobs/slurm/<id>.sh`.
pub fn script_path(dir: &Path, id: &str) -> PathBuf {
    slurm_dir(dir).join(format!("{id}.sh"))
}

/// `submitted.json` as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SubmittedFile {
    /// The experiment folder (absolute).
    dir: String,
    /// When, seconds since the Unix epoch.
    submitted_unix_s: f64,
    /// `squeue` program.
    squeue: String,
    /// `scancel` program.
    scancel: String,
    /// One entry per job of the submission.
    jobs: Vec<SubmittedJob>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SubmittedJob {
    id: String,
    slurm_id: String,
    hash: String,
    adopted: bool,
}

/// The last submission recorded in `DIR/jobs/slurm/submitted.json` (for `status`), or `None`
/// when there is none.
pub fn read_submission(dir: &Path) -> Result<Option<Submission>> {
    Ok(read_submitted(dir)?.map(|f| Submission {
        jobs: f
            .jobs
            .iter()
            .map(|j| (j.id.clone(), j.slurm_id.clone()))
            .collect(),
        adopted: f
            .jobs
            .iter()
            .filter(|j| j.adopted)
            .map(|j| j.id.clone())
            .collect(),
        squeue: f.squeue,
        scancel: f.scancel,
    }))
}

fn read_submitted(dir: &Path) -> Result<Option<SubmittedFile>> {
    let p = submitted_path(dir);
    match std::fs::read_to_string(&p) {
        Ok(text) => serde_json::from_str(&text)
            .map(Some)
            .with_context(|| format!("reading {}", p.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("reading {}", p.display())),
    }
}

/// Submits every job of `graph` that is not done ([`markers::is_done`]), in graph order: each
/// with `--dependency=afterok:` on the Slurm jobs of its unfinished dependencies,
/// `--job-name=steerlab-<id>`, `--output` its log, `--chdir` the (absolute) experiment folder,
/// `--cpus-per-task`, `--gres=gpu:1` with [`SlurmOptions::gpu`] for the jobs that run a model,
/// `--kill-on-invalid-dep=yes`,
/// then [`SlurmOptions::extra`], and its batch script `jobs/slurm/<id>.sh` (written
/// atomically), which execs `EXE experiment run-job DIR ID --device DEVICE`. Jobs of the
/// previous submission still queued or running with the same hash are adopted instead of
/// submitted again. Records the submission in `jobs/slurm/submitted.json`.
///
/// Errors: `sbatch` missing (naming the program: Slurm is not installed or not on `PATH`); a
/// collision (a job still queued / running in Slurm with other inputs, or in a local run);
/// an `sbatch` that fails (its message; the jobs this call submitted are cancelled again) or
/// prints no job id; paths that are not UTF-8 or job ids that are not file- and Slurm-safe.
pub fn submit(dir: &Path, graph: &Graph, opts: &SlurmOptions) -> Result<Submission> {
    let sbatch = find_program(&opts.sbatch).ok_or_else(|| {
        anyhow!(
            "`{}` not found{}: Slurm is not installed here, or its programs are not on PATH \
             (--launcher slurm needs sbatch, squeue and scancel)",
            opts.sbatch,
            if opts.sbatch.contains('/') {
                ""
            } else {
                " on PATH"
            }
        )
    })?;
    let squeue = sibling(&opts.sbatch, "squeue");
    let scancel = sibling(&opts.sbatch, "scancel");
    let dir =
        std::path::absolute(dir).with_context(|| format!("making {} absolute", dir.display()))?;
    let exe = std::path::absolute(&opts.exe)
        .with_context(|| format!("making {} absolute", opts.exe.display()))?;
    let dir_s = utf8(&dir)?.to_string();
    let exe_s = utf8(&exe)?.to_string();
    for job in &graph.jobs {
        if !is_safe_id(&job.id) {
            bail!(
                "job id {:?} is not file- and Slurm-safe (letters, digits, '-', '_', '.')",
                job.id
            );
        }
    }

    // What is pending: not done, in graph order.
    let pending: Vec<&Job> = graph
        .jobs
        .iter()
        .filter(|j| !markers::is_done(&dir, j))
        .collect();

    // A job running in a local run is a collision.
    for job in &pending {
        if let JobState::Started(s) = markers::state(&dir, job) {
            if s.launcher == "local" && markers::process_alive(&s) == Some(true) {
                bail!(
                    "job {} is running in a local run (pid {} on {}): wait for that run to \
                     finish or stop it, then submit again",
                    job.id,
                    s.pid,
                    s.host
                );
            }
        }
    }

    // The previous submission's jobs that are still in Slurm.
    let previous = read_submitted(&dir).unwrap_or(None);
    let mut adopt: HashMap<String, String> = HashMap::new();
    let mut stale_blocked: Vec<String> = Vec::new();
    if let Some(prev) = &previous {
        let ids: Vec<String> = prev.jobs.iter().map(|j| j.slurm_id.clone()).collect();
        let states = query_squeue(&squeue, &ids)?;
        let pending_ids: HashSet<&str> = pending.iter().map(|j| j.id.as_str()).collect();
        for job in &pending {
            let Some(old) = prev.jobs.iter().find(|o| o.id == job.id) else {
                continue;
            };
            match phase(states.get(&old.slurm_id)) {
                Phase::Queued | Phase::Running => {
                    let deps_adopted = job
                        .deps
                        .iter()
                        .filter(|d| pending_ids.contains(d.as_str()))
                        .all(|d| adopt.contains_key(d));
                    if old.hash != job.hash {
                        bail!(
                            "job {} is still queued or running in Slurm as job {} from an \
                             earlier submission with other inputs: wait for it to finish or \
                             cancel it (`scancel {}`), then submit again",
                            job.id,
                            old.slurm_id,
                            old.slurm_id
                        );
                    } else if deps_adopted {
                        adopt.insert(job.id.clone(), old.slurm_id.clone());
                    } else {
                        // It waits on a job that is submitted anew: cancel and resubmit it.
                        stale_blocked.push(old.slurm_id.clone());
                    }
                }
                Phase::NeverRuns => stale_blocked.push(old.slurm_id.clone()),
                Phase::Completed | Phase::Ended(_) | Phase::Unknown => {}
            }
        }
    }
    if !stale_blocked.is_empty() {
        // Their dependencies failed (or are resubmitted): they can never run as they are.
        cancel(&scancel, &stale_blocked)?;
    }

    let sdir = slurm_dir(&dir);
    std::fs::create_dir_all(&sdir).with_context(|| format!("creating {}", sdir.display()))?;
    let logs = markers::log_path(&dir, "x")
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| markers::jobs_dir(&dir));
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;

    let mut submitted: Vec<(String, String)> = Vec::new();
    let mut new_ids: Vec<String> = Vec::new();
    let mut adopted: Vec<String> = Vec::new();
    let result = (|| -> Result<()> {
        for job in &pending {
            if let Some(sid) = adopt.get(&job.id) {
                submitted.push((job.id.clone(), sid.clone()));
                adopted.push(job.id.clone());
                continue;
            }
            let deps: Vec<String> = job
                .deps
                .iter()
                .filter_map(|d| {
                    submitted
                        .iter()
                        .find(|(id, _)| id == d)
                        .map(|(_, s)| s.clone())
                })
                .collect();
            for d in &job.deps {
                let dj = graph.get(d).ok_or_else(|| {
                    anyhow!("job {} depends on {d}, which is not in the graph", job.id)
                })?;
                if !markers::is_done(&dir, dj) && !submitted.iter().any(|(id, _)| id == d) {
                    bail!(
                        "job {} comes before its dependency {d} in the graph",
                        job.id
                    );
                }
            }
            let script = script_path(&dir, &job.id);
            let text = batch_script(
                &exe_s,
                &dir_s,
                &job.id,
                &opts.device,
                crate::scheduler::deterministic_flag().is_some(),
            );
            write_atomic(&script, text.as_bytes())
                .with_context(|| format!("writing {}", script.display()))?;
            let log = markers::log_path(&dir, &job.id);
            let gpu = opts.gpu && job.run().is_some();
            let args = sbatch_args(
                &job.id,
                utf8(&script)?,
                utf8(&log)?,
                &dir_s,
                &deps,
                gpu,
                opts,
            );
            let out = Command::new(&sbatch)
                .args(&args)
                .output()
                .with_context(|| format!("running {}", sbatch.display()))?;
            if !out.status.success() {
                bail!(
                    "sbatch failed for job {} ({}): {}\n  command: {} {}",
                    job.id,
                    out.status,
                    String::from_utf8_lossy(&out.stderr).trim(),
                    sbatch.display(),
                    args.join(" ")
                );
            }
            let sid = parse_sbatch_output(&String::from_utf8_lossy(&out.stdout))
                .with_context(|| format!("sbatch for job {}", job.id))?;
            new_ids.push(sid.clone());
            submitted.push((job.id.clone(), sid));
        }
        Ok(())
    })();
    if let Err(e) = result {
        // A part of the graph is of no use: take it back.
        let undo = if new_ids.is_empty() {
            String::new()
        } else {
            match cancel(&scancel, &new_ids) {
                Ok(()) => format!(
                    "\n  the {} Slurm job(s) submitted before were cancelled again ({})",
                    new_ids.len(),
                    new_ids.join(", ")
                ),
                Err(c) => format!(
                    "\n  cancelling the Slurm jobs submitted before ({}) failed too: {c:#}",
                    new_ids.join(", ")
                ),
            }
        };
        return Err(e.context(format!("submitting the study in {dir_s} to Slurm{undo}")));
    }

    let record = SubmittedFile {
        dir: dir_s,
        submitted_unix_s: SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64()),
        squeue: squeue.clone(),
        scancel: scancel.clone(),
        jobs: submitted
            .iter()
            .map(|(id, sid)| SubmittedJob {
                id: id.clone(),
                slurm_id: sid.clone(),
                hash: graph.get(id).map(|j| j.hash.clone()).unwrap_or_default(),
                adopted: adopted.contains(id),
            })
            .collect(),
    };
    let p = submitted_path(&dir);
    let text = serde_json::to_string_pretty(&record).expect("plain struct") + "\n";
    write_atomic(&p, text.as_bytes()).with_context(|| format!("writing {}", p.display()))?;
    Ok(Submission {
        jobs: submitted,
        adopted,
        squeue,
        scancel,
    })
}

/// How long a job Slurm reports finished (or no longer knows) may lack its done marker
/// before it counts as failed: marker files on a shared (NFS) folder can take a while to show
/// on the submitting machine.
const MARKER_GRACE: Duration = Duration::from_secs(120);

/// How long `squeue` may keep failing (the controller busy or restarting) before [`wait`]
/// gives up.
const SQUEUE_PATIENCE: Duration = Duration::from_secs(300);

/// Polls `squeue` and the markers every `poll` until every job of `sub` is done (then `Ok`),
/// or one failed: then its dependants that are still queued are cancelled (`scancel`; they
/// can never run) and the error names the job, its Slurm job id, its log, the failure (its
/// failure marker's error, or Slurm's state), and says that running the same command again
/// resumes (finished jobs are skipped). Jobs that do not depend on the failed one are left to
/// run; a resubmission adopts them.
///
/// `on_progress(done, running, waiting)` is called on every poll, counting the jobs of the
/// whole `graph`: done (including those finished before the submission), running in Slurm,
/// and the rest (queued).
///
/// A job that Slurm reports finished, or no longer knows, without a done marker counts as
/// failed after two minutes (markers on NFS can be late). `squeue` failing for five minutes
/// in a row is an error.
pub fn wait(
    dir: &Path,
    graph: &Graph,
    sub: &Submission,
    poll: Duration,
    on_progress: &mut dyn FnMut(usize, usize, usize),
) -> Result<()> {
    let dir =
        std::path::absolute(dir).with_context(|| format!("making {} absolute", dir.display()))?;
    let mut unconfirmed: HashMap<String, Instant> = HashMap::new();
    let mut squeue_failing: Option<(Instant, String)> = None;
    loop {
        let open: Vec<&(String, String)> = sub
            .jobs
            .iter()
            .filter(|(id, _)| graph.get(id).is_some_and(|j| !markers::is_done(&dir, j)))
            .collect();
        if open.is_empty() {
            let n = graph.jobs.len();
            on_progress(n, 0, 0);
            return Ok(());
        }
        // Slurm first, the markers second: a job seen running and then marked done is done.
        let ids: Vec<String> = open.iter().map(|(_, s)| s.clone()).collect();
        let states = match query_squeue(&sub.squeue, &ids) {
            Ok(s) => {
                squeue_failing = None;
                s
            }
            Err(e) => {
                let since = squeue_failing.get_or_insert_with(|| (Instant::now(), String::new()));
                since.1 = format!("{e:#}");
                if since.0.elapsed() >= SQUEUE_PATIENCE {
                    bail!(
                        "squeue has failed for {} s: {}; the Slurm jobs ({}) may still run: \
                         running the same command again resumes (finished jobs are skipped)",
                        since.0.elapsed().as_secs(),
                        since.1,
                        ids.join(", ")
                    );
                }
                std::thread::sleep(poll);
                continue;
            }
        };
        let mut running = 0;
        let mut failed: Vec<(String, String, String)> = Vec::new(); // id, slurm id, what
        let mut never_runs: Vec<(String, String)> = Vec::new();
        for (id, sid) in &open {
            let Some(job) = graph.get(id) else {
                continue;
            };
            let state = markers::state(&dir, job);
            if matches!(state, JobState::Done(_)) {
                continue;
            }
            let p = phase(states.get(sid));
            match &p {
                Phase::Queued => {
                    unconfirmed.remove(id);
                }
                Phase::Running => {
                    unconfirmed.remove(id);
                    running += 1;
                }
                Phase::NeverRuns => never_runs.push((id.clone(), sid.clone())),
                Phase::Ended(what) => {
                    let what = match &state {
                        JobState::Failed(f) => format!("{} (Slurm: {what})", first_line(&f.error)),
                        _ => format!("Slurm reports {what}"),
                    };
                    failed.push((id.clone(), sid.clone(), what));
                }
                Phase::Completed | Phase::Unknown => {
                    if let JobState::Failed(f) = &state {
                        failed.push((id.clone(), sid.clone(), first_line(&f.error).to_string()));
                        continue;
                    }
                    let since = *unconfirmed.entry(id.clone()).or_insert_with(Instant::now);
                    if since.elapsed() >= MARKER_GRACE {
                        let what = if p == Phase::Completed {
                            "Slurm reports it completed, but it left no done marker"
                        } else {
                            "Slurm no longer knows it, and it left no done marker"
                        };
                        failed.push((id.clone(), sid.clone(), what.to_string()));
                    } else if p == Phase::Completed {
                        running += 1;
                    }
                }
            }
        }
        let done = graph
            .jobs
            .iter()
            .filter(|j| markers::is_done(&dir, j))
            .count();
        on_progress(
            done,
            running,
            graph.jobs.len().saturating_sub(done + running),
        );

        if failed.is_empty() && never_runs.is_empty() {
            std::thread::sleep(poll);
            continue;
        }
        if failed.is_empty() {
            // Blocked jobs whose failed dependency is not seen (yet): give it the grace time.
            let (id, sid) = &never_runs[0];
            let since = *unconfirmed
                .entry(format!("never:{id}"))
                .or_insert_with(Instant::now);
            if since.elapsed() < MARKER_GRACE {
                std::thread::sleep(poll);
                continue;
            }
            let blocked: Vec<String> = never_runs.iter().map(|(_, s)| s.clone()).collect();
            let cancelled = cancel(&sub.scancel, &blocked);
            bail!(
                "job {id} (Slurm job {sid}) can never run: a dependency of it failed in Slurm{}\n  \
                 running the same command again resumes (finished jobs are skipped)",
                match cancelled {
                    Ok(()) => format!("; cancelled {} blocked job(s)", blocked.len()),
                    Err(e) => format!("; cancelling the blocked jobs failed: {e:#}"),
                }
            );
        }

        // The dependants of the failed jobs (transitively) can never run: cancel them.
        let mut dead: HashSet<String> = failed.iter().map(|(id, _, _)| id.clone()).collect();
        let mut to_cancel: Vec<String> = Vec::new();
        let mut cancelled_ids: Vec<String> = Vec::new();
        for job in &graph.jobs {
            if dead.contains(&job.id) {
                continue;
            }
            if job.deps.iter().any(|d| dead.contains(d)) {
                dead.insert(job.id.clone());
                if let Some(sid) = sub.slurm_id(&job.id) {
                    to_cancel.push(sid.to_string());
                    cancelled_ids.push(job.id.clone());
                }
            }
        }
        for (id, sid) in &never_runs {
            if !to_cancel.contains(sid) {
                to_cancel.push(sid.clone());
                cancelled_ids.push(id.clone());
            }
        }
        let cancel_note = if to_cancel.is_empty() {
            String::new()
        } else {
            match cancel(&sub.scancel, &to_cancel) {
                Ok(()) => format!(
                    "\n  cancelled {} job(s) that depended on it: {}",
                    cancelled_ids.len(),
                    summarize(&cancelled_ids)
                ),
                Err(e) => format!(
                    "\n  cancelling the {} job(s) that depended on it failed: {e:#}",
                    cancelled_ids.len()
                ),
            }
        };
        let still: Vec<String> = open
            .iter()
            .filter(|(id, _)| !dead.contains(id))
            .filter(|(_, sid)| matches!(phase(states.get(sid)), Phase::Queued | Phase::Running))
            .map(|(id, _)| id.clone())
            .collect();
        let still_note = if still.is_empty() {
            String::new()
        } else {
            format!(
                "\n  {} independent job(s) still queued or running in Slurm go on ({}); a rerun \
                 keeps them",
                still.len(),
                summarize(&still)
            )
        };
        let (id, sid, what) = &failed[0];
        let others = if failed.len() > 1 {
            let rest: Vec<String> = failed[1..]
                .iter()
                .map(|(i, s, _)| format!("{i} (Slurm job {s})"))
                .collect();
            format!("\n  also failed: {}", rest.join(", "))
        } else {
            String::new()
        };
        bail!(
            "job {id} (Slurm job {sid}) failed: {what}\n  its log: {}{others}{cancel_note}\
             {still_note}\n  running the same command again resumes (finished jobs are skipped)",
            markers::log_path(&dir, id).display()
        );
    }
}

/// The first line of `s` (a failure marker's error with its causes).
fn first_line(s: &str) -> &str {
    s.lines().next().unwrap_or(s)
}

/// At most five ids, then a count.
fn summarize(ids: &[String]) -> String {
    if ids.len() <= 5 {
        ids.join(", ")
    } else {
        format!("{}, … ({} in all)", ids[..5].join(", "), ids.len())
    }
}

/// What a Slurm job's `squeue` state means for [`wait`].
#[derive(Debug, Clone, PartialEq)]
enum Phase {
    /// Waiting to start (pending, or held, suspended, requeued).
    Queued,
    /// Running (or configuring its node, or completing).
    Running,
    /// Ended with exit status 0.
    Completed,
    /// Ended otherwise: the state (and reason).
    Ended(String),
    /// Pending or cancelled because a dependency failed: it can never run.
    NeverRuns,
    /// Not (or no longer) in `squeue`'s list: finished more than `MinJobAge` ago.
    Unknown,
}

/// The phase of `squeue`'s `(state, reason)` of a job (`None`: not listed).
fn phase(s: Option<&(String, String)>) -> Phase {
    let Some((state, reason)) = s else {
        return Phase::Unknown;
    };
    if reason == "DependencyNeverSatisfied" && matches!(state.as_str(), "PENDING" | "CANCELLED") {
        return Phase::NeverRuns;
    }
    match state.as_str() {
        "PENDING" | "REQUEUED" | "REQUEUE_HOLD" | "REQUEUE_FED" | "SUSPENDED" | "STOPPED"
        | "RESV_DEL_HOLD" | "SPECIAL_EXIT" => Phase::Queued,
        "RUNNING" | "CONFIGURING" | "COMPLETING" | "RESIZING" | "SIGNALING" | "STAGE_OUT" => {
            Phase::Running
        }
        "COMPLETED" => Phase::Completed,
        other if reason.is_empty() || reason == "None" => Phase::Ended(other.to_string()),
        other => Phase::Ended(format!("{other}, reason {reason}")),
    }
}

/// `squeue`'s `(state, reason)` of each of `ids` it still lists (of every state).
fn query_squeue(squeue: &str, ids: &[String]) -> Result<HashMap<String, (String, String)>> {
    if ids.is_empty() {
        return Ok(HashMap::new());
    }
    let out = Command::new(squeue)
        .args(squeue_args(ids))
        .output()
        .with_context(|| format!("running {squeue}"))?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        // One id that Slurm has forgotten: "slurm_load_jobs error: Invalid job id specified".
        if stderr.contains("Invalid job id") {
            return Ok(HashMap::new());
        }
        bail!("{squeue} failed ({}): {}", out.status, stderr.trim());
    }
    Ok(parse_squeue(&String::from_utf8_lossy(&out.stdout)))
}

/// `squeue`'s arguments for `ids`: every state (`-t all`: without it, finished jobs are not
/// listed), no header, `id|state|reason`.
fn squeue_args(ids: &[String]) -> Vec<String> {
    vec![
        "-h".into(),
        "-t".into(),
        "all".into(),
        "-j".into(),
        ids.join(","),
        "-o".into(),
        "%i|%T|%r".into(),
    ]
}

/// Parses `squeue -o '%i|%T|%r'` lines into id → (state, reason).
fn parse_squeue(text: &str) -> HashMap<String, (String, String)> {
    text.lines()
        .filter_map(|l| {
            let mut f = l.trim().splitn(3, '|');
            let id = f.next()?.trim();
            let state = f.next()?.trim();
            let reason = f.next().unwrap_or("").trim();
            (!id.is_empty()).then(|| (id.to_string(), (state.to_string(), reason.to_string())))
        })
        .collect()
}

/// Cancels the Slurm jobs `ids`.
fn cancel(scancel: &str, ids: &[String]) -> Result<()> {
    if ids.is_empty() {
        return Ok(());
    }
    let out: Output = Command::new(scancel)
        .args(ids)
        .output()
        .with_context(|| format!("running {scancel}"))?;
    if !out.status.success() {
        bail!(
            "{scancel} {} failed ({}): {}",
            ids.join(" "),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

/// The batch script of job `id`: execs `exe experiment run-job dir id --device device`
/// (with `--deterministic` when `deterministic`: libtorch's deterministic mode, as this
/// process runs), every word single-quoted for `sh`.
fn batch_script(exe: &str, dir: &str, id: &str, device: &str, deterministic: bool) -> String {
    let extra = if deterministic {
        " --deterministic"
    } else {
        ""
    };
    format!(
        "#!/bin/sh\n\
         # steerlab job {id} of the experiment in {dir}, submitted to Slurm by\n\
         # `steerlab experiment --launcher slurm` (which rewrites this file on every submission).\n\
         exec {} experiment run-job {} {} --device {}{extra}\n",
        shell_quote(exe),
        shell_quote(dir),
        shell_quote(id),
        shell_quote(device),
    )
}

/// The arguments of `sbatch` for job `id`, with `deps` the Slurm ids it waits for and `gpu`
/// whether it asks for a GPU.
fn sbatch_args(
    id: &str,
    script: &str,
    log: &str,
    dir: &str,
    deps: &[String],
    gpu: bool,
    opts: &SlurmOptions,
) -> Vec<String> {
    let mut a = vec![
        "--parsable".to_string(),
        format!("--job-name=steerlab-{id}"),
        format!("--output={log}"),
        "--open-mode=append".to_string(),
        format!("--chdir={dir}"),
        "--ntasks=1".to_string(),
        format!("--cpus-per-task={}", opts.cpus_per_task.max(1)),
        "--kill-on-invalid-dep=yes".to_string(),
    ];
    if gpu {
        a.push("--gres=gpu:1".into());
    }
    if !deps.is_empty() {
        a.push(format!("--dependency=afterok:{}", deps.join(":")));
    }
    a.extend(opts.extra.iter().cloned());
    a.push(script.to_string());
    a
}

/// The Slurm job id in `sbatch --parsable`'s output: `1234` or `1234;cluster`.
fn parse_sbatch_output(stdout: &str) -> Result<String> {
    let line = stdout
        .lines()
        .map(str::trim)
        .rfind(|l| !l.is_empty())
        .ok_or_else(|| anyhow!("sbatch printed no job id"))?;
    let id = line.split(';').next().unwrap_or("").trim();
    if id.is_empty() || !id.bytes().all(|b| b.is_ascii_digit()) {
        bail!("sbatch printed {line:?}, not a job id");
    }
    Ok(id.to_string())
}

/// `s` single-quoted for `sh` (`'` becomes `'\''`).
fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Letters, digits, `-`, `_`, `.`; not empty, not starting with `.` or `-`.
fn is_safe_id(id: &str) -> bool {
    !id.is_empty()
        && !id.starts_with(['.', '-'])
        && id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.'))
}

/// `p` as UTF-8 (Slurm's options and the batch script are text).
fn utf8(p: &Path) -> Result<&str> {
    p.to_str()
        .ok_or_else(|| anyhow!("path {} is not UTF-8, which Slurm cannot take", p.display()))
}

/// `name` (the program `sbatch` names) found: as a path if it has a `/`, else on `PATH`.
fn find_program(name: &str) -> Option<PathBuf> {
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
fn sibling(sbatch: &str, name: &str) -> String {
    match Path::new(sbatch).parent() {
        Some(parent) if sbatch.contains('/') => parent.join(name).display().to_string(),
        _ => name.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use steerlab_study::jobs::JobKind;

    fn opts() -> SlurmOptions {
        SlurmOptions::new("/opt/steer lab/steerlab", "cpu")
    }

    #[test]
    fn the_batch_script_execs_run_job_with_quoted_words() {
        let s = batch_script(
            "/opt/steer lab/steerlab",
            "/shared/it's here",
            "report",
            "cuda",
            false,
        );
        assert!(s.starts_with("#!/bin/sh\n"));
        let last = s.lines().last().unwrap();
        assert_eq!(
            last,
            r"exec '/opt/steer lab/steerlab' experiment run-job '/shared/it'\''s here' 'report' --device 'cuda'"
        );
        // A deterministic experiment's tasks run deterministic too.
        let s = batch_script("steerlab", "/d", "report", "cuda", true);
        assert!(
            s.trim_end().ends_with("--device 'cuda' --deterministic"),
            "{s}"
        );
    }

    #[test]
    fn a_quoted_word_survives_sh() {
        let word = "a b'c\"$HOME`x`\\";
        let out = Command::new("sh")
            .arg("-c")
            .arg(format!("printf %s {}", shell_quote(word)))
            .output()
            .unwrap();
        assert_eq!(String::from_utf8_lossy(&out.stdout), word);
    }

    #[test]
    fn sbatch_gets_the_dependencies_resources_and_extra_flags_last_but_the_script() {
        let mut o = opts();
        o.cpus_per_task = 3;
        o.gpu = true;
        o.extra = vec!["--partition=gpu".into(), "--time=2:00:00".into()];
        let a = sbatch_args(
            "eval-pilotnet-source-s1",
            "/d/jobs/slurm/eval-pilotnet-source-s1.sh",
            "/d/jobs/logs/eval-pilotnet-source-s1.log",
            "/d",
            &["12".into(), "15".into()],
            o.gpu,
            &o,
        );
        assert_eq!(
            a,
            [
                "--parsable",
                "--job-name=steerlab-eval-pilotnet-source-s1",
                "--output=/d/jobs/logs/eval-pilotnet-source-s1.log",
                "--open-mode=append",
                "--chdir=/d",
                "--ntasks=1",
                "--cpus-per-task=3",
                "--kill-on-invalid-dep=yes",
                "--gres=gpu:1",
                "--dependency=afterok:12:15",
                "--partition=gpu",
                "--time=2:00:00",
                "/d/jobs/slurm/eval-pilotnet-source-s1.sh",
            ]
        );
        // A data job asks for no GPU even with --device cuda.
        let b = sbatch_args("data-source", "/s.sh", "/l.log", "/d", &[], false, &o);
        assert!(
            !b.iter()
                .any(|x| x.starts_with("--dependency") || x.starts_with("--gres"))
        );
        let c = sbatch_args("data-source", "/s.sh", "/l.log", "/d", &[], false, &opts());
        assert!(c.contains(&"--cpus-per-task=1".to_string()));
    }

    #[test]
    fn parsable_output_gives_the_job_id() {
        assert_eq!(parse_sbatch_output("1234\n").unwrap(), "1234");
        assert_eq!(parse_sbatch_output("1234;cluster\n").unwrap(), "1234");
        assert_eq!(
            parse_sbatch_output("sbatch: note: something\n77;c\n").unwrap(),
            "77"
        );
        assert!(parse_sbatch_output("").is_err());
        assert!(parse_sbatch_output("Submitted batch job 12\n").is_err());
        assert!(parse_sbatch_output(";cluster").is_err());
    }

    #[test]
    fn squeue_lines_and_states_become_phases() {
        let m = parse_squeue(
            "1|COMPLETED|None\n2|PENDING|Dependency\n3|PENDING|DependencyNeverSatisfied\n\
             4|FAILED|NonZeroExitCode\n5|CANCELLED|DependencyNeverSatisfied\n6|RUNNING|None\n\
             7|TIMEOUT|TimeLimit\n8|CANCELLED|None\n",
        );
        assert_eq!(m.len(), 8);
        let ph = |id: &str| phase(m.get(id));
        assert_eq!(ph("1"), Phase::Completed);
        assert_eq!(ph("2"), Phase::Queued);
        assert_eq!(ph("3"), Phase::NeverRuns);
        assert_eq!(
            ph("4"),
            Phase::Ended("FAILED, reason NonZeroExitCode".into())
        );
        assert_eq!(ph("5"), Phase::NeverRuns);
        assert_eq!(ph("6"), Phase::Running);
        assert_eq!(ph("7"), Phase::Ended("TIMEOUT, reason TimeLimit".into()));
        assert_eq!(ph("8"), Phase::Ended("CANCELLED".into()));
        assert_eq!(ph("9"), Phase::Unknown);
        assert_eq!(
            squeue_args(&["1".into(), "2".into()]),
            ["-h", "-t", "all", "-j", "1,2", "-o", "%i|%T|%r"]
        );
    }

    #[test]
    fn ids_programs_and_siblings() {
        assert!(is_safe_id("train-pilotnet-source-flipped-s1"));
        assert!(is_safe_id("report"));
        assert!(!is_safe_id("a b") && !is_safe_id("-x") && !is_safe_id("a/b") && !is_safe_id(""));
        assert_eq!(sibling("sbatch", "squeue"), "squeue");
        assert_eq!(
            sibling("/opt/slurm/bin/sbatch", "scancel"),
            "/opt/slurm/bin/scancel"
        );
        assert!(find_program("sh").is_some());
        assert!(find_program("steerlab-no-such-program").is_none());
    }

    #[test]
    fn a_missing_sbatch_is_a_clear_error() {
        let tmp = tempfile::tempdir().unwrap();
        let graph = Graph {
            jobs: vec![job("a", &[])],
        };
        let mut o = opts();
        o.sbatch = "steerlab-no-such-sbatch".into();
        let e = format!("{:#}", submit(tmp.path(), &graph, &o).unwrap_err());
        assert!(
            e.contains("`steerlab-no-such-sbatch` not found on PATH"),
            "{e}"
        );
        assert!(e.contains("Slurm is not installed"), "{e}");
    }

    fn job(id: &str, deps: &[&str]) -> Job {
        Job {
            id: id.into(),
            kind: JobKind::Report,
            deps: deps.iter().map(|d| d.to_string()).collect(),
            hash: format!("hash-{id}"),
        }
    }

    /// The fake `steerlab` of the Slurm test: `experiment run-job DIR ID --device DEV` writes
    /// the done marker of ID (hash `hash-ID`), or, when `DIR/fail-ID` exists, the failure
    /// marker and exits 1. It records Slurm's view of the job in `DIR/env-ID`.
    const FAKE_EXE: &str = r#"#!/bin/sh
set -eu
[ "$1 $2" = "experiment run-job" ] && [ "$5" = "--device" ] || { echo "bad args: $*" >&2; exit 2; }
dir=$3 id=$4
echo "job=$SLURM_JOB_NAME cpus=${SLURM_CPUS_PER_TASK:-} pwd=$(pwd) device=$6" > "$dir/env-$id"
echo "running $id"
if [ -e "$dir/fail-$id" ]; then
    mkdir -p "$dir/jobs/failed"
    printf '{"hash":"hash-%s","error":"told to fail","log":"x"}\n' "$id" > "$dir/jobs/failed/.$id.tmp"
    mv "$dir/jobs/failed/.$id.tmp" "$dir/jobs/failed/$id.json"
    exit 1
fi
mkdir -p "$dir/jobs/done"
printf '{"hash":"hash-%s","seconds":0.1,"host":"%s"}\n' "$id" "$(hostname)" > "$dir/jobs/done/.$id.tmp"
mv "$dir/jobs/done/.$id.tmp" "$dir/jobs/done/$id.json"
"#;

    /// Stops the test cluster when dropped (also when the test panics).
    struct Cluster {
        script: PathBuf,
        state: PathBuf,
    }

    impl Drop for Cluster {
        fn drop(&mut self) {
            let _ = Command::new("bash")
                .arg(&self.script)
                .arg("stop")
                .arg(&self.state)
                .status();
        }
    }

    /// Against a real one-node Slurm (scripts/slurm-cluster.sh): runs only when `sbatch` is on
    /// PATH and `STEERLAB_SLURM_TEST=1` (it needs root to start the daemons).
    #[test]
    fn a_real_slurm_runs_the_graph_reports_a_failure_and_resumes() {
        if std::env::var("STEERLAB_SLURM_TEST").as_deref() != Ok("1")
            || find_program("sbatch").is_none()
        {
            eprintln!("skipped: needs sbatch on PATH and STEERLAB_SLURM_TEST=1");
            return;
        }
        let tmp = tempfile::tempdir().unwrap();
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/slurm-cluster.sh");
        let state = tmp.path().join("slurm");
        let out = Command::new("bash")
            .arg(&script)
            .arg("start")
            .arg(&state)
            .output()
            .unwrap();
        let cluster = Cluster {
            script,
            state: state.clone(),
        };
        assert!(
            out.status.success(),
            "starting the cluster: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let conf = state.join("slurm.conf");
        let with_conf = |name: &str| -> String {
            // A wrapper that points the Slurm program at the test cluster.
            let w = tmp.path().join(format!("bin/{name}"));
            std::fs::create_dir_all(w.parent().unwrap()).unwrap();
            std::fs::write(
                &w,
                format!(
                    "#!/bin/sh\nSLURM_CONF={} exec {name} \"$@\"\n",
                    shell_quote(conf.to_str().unwrap())
                ),
            )
            .unwrap();
            make_executable(&w);
            w.display().to_string()
        };
        let sbatch = with_conf("sbatch");
        with_conf("squeue");
        with_conf("scancel");

        let exe = tmp.path().join("fake-steerlab");
        std::fs::write(&exe, FAKE_EXE).unwrap();
        make_executable(&exe);
        let mut o = SlurmOptions::new(&exe, "cpu");
        o.sbatch = sbatch;
        o.extra = vec!["--time=10".into()];

        // a → (b, c) → d; b fails the first time.
        let graph = Graph {
            jobs: vec![
                job("a", &[]),
                job("b", &["a"]),
                job("c", &["a"]),
                job("d", &["b", "c"]),
            ],
        };
        let dir = tmp.path().join("exp");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("fail-b"), "").unwrap();
        let t0 = Instant::now();
        let sub = submit(&dir, &graph, &o).unwrap();
        assert_eq!(sub.jobs.len(), 4);
        assert!(script_path(&dir, "d").exists() && submitted_path(&dir).exists());
        let mut polls = 0;
        let err = wait(
            &dir,
            &graph,
            &sub,
            Duration::from_millis(300),
            &mut |_, _, _| polls += 1,
        )
        .unwrap_err();
        let e = format!("{err:#}");
        let b_sid = sub.slurm_id("b").unwrap();
        assert!(
            e.contains(&format!("job b (Slurm job {b_sid}) failed")),
            "{e}"
        );
        assert!(e.contains("told to fail"), "{e}");
        assert!(
            e.contains(&markers::log_path(&dir, "b").display().to_string()),
            "{e}"
        );
        assert!(e.contains("again resumes"), "{e}");
        eprintln!(
            "failure after {:.1} s, {polls} polls:\n{e}",
            t0.elapsed().as_secs_f64()
        );
        let log = std::fs::read_to_string(markers::log_path(&dir, "b")).unwrap();
        assert!(log.contains("running b"), "{log}");
        let env_a = std::fs::read_to_string(dir.join("env-a")).unwrap();
        assert!(env_a.contains("job=steerlab-a cpus=1"), "{env_a}");
        assert!(env_a.contains(&format!("pwd={}", dir.display())), "{env_a}");

        // d can never run: it was cancelled, nothing is left pending.
        let d_sid = sub.slurm_id("d").unwrap();
        let squeue = &sub.squeue;
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let st = query_squeue(squeue, &[d_sid.to_string()]).unwrap();
            match st.get(d_sid).map(|(s, _)| s.as_str()) {
                Some("CANCELLED") | None => break,
                s => assert!(Instant::now() < deadline, "d is {s:?}"),
            }
            std::thread::sleep(Duration::from_millis(300));
        }
        assert!(!dir.join("env-d").exists(), "d ran");
        // c ran (it does not depend on b) or still runs; let it finish before resuming.
        let c = graph.get("c").unwrap();
        let deadline = Instant::now() + Duration::from_secs(60);
        while !markers::is_done(&dir, c) {
            assert!(Instant::now() < deadline, "c never finished");
            std::thread::sleep(Duration::from_millis(300));
        }

        // Resubmitting after the fix runs b and d only.
        std::fs::remove_file(dir.join("fail-b")).unwrap();
        let sub2 = submit(&dir, &graph, &o).unwrap();
        let ids: Vec<&str> = sub2.jobs.iter().map(|(j, _)| j.as_str()).collect();
        assert_eq!(ids, ["b", "d"]);
        assert!(
            sub2.adopted.is_empty(),
            "b and d of the first submission ended"
        );
        // A second submission while they are queued or running keeps them (no double run)…
        let sub3 = submit(&dir, &graph, &o).unwrap();
        assert_eq!(sub3.jobs, sub2.jobs);
        assert_eq!(sub3.adopted, ["b", "d"]);
        // …but one with other inputs for a queued job refuses, naming it.
        let mut changed = graph.clone();
        changed.jobs[3].hash = "hash-d-changed".into();
        let e = format!("{:#}", submit(&dir, &changed, &o).unwrap_err());
        let d2 = sub2.slurm_id("d").unwrap();
        assert!(
            e.contains(&format!(
                "job d is still queued or running in Slurm as job {d2}"
            )),
            "{e}"
        );
        let mut last = (0, 0, 0);
        wait(
            &dir,
            &graph,
            &sub2,
            Duration::from_millis(300),
            &mut |d, r, w| last = (d, r, w),
        )
        .unwrap();
        assert_eq!(last, (4, 0, 0));
        assert!(graph.jobs.iter().all(|j| markers::is_done(&dir, j)));
        eprintln!("whole test {:.1} s", t0.elapsed().as_secs_f64());
        drop(cluster);
    }

    fn make_executable(p: &Path) {
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
    }
}
