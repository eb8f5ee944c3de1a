//! The local scheduler: runs the study's job graph on this machine, up to `jobs` ready jobs at
//! once, each in its own process (`steerlab experiment run-job DIR ID`) with
//! `threads_per_job` libtorch threads — or, with [`Executor::InProcess`], one job at a time in
//! this process. Either way every job computes the same bytes, so `results.json` does not
//! depend on `--jobs`.
//!
//! Finished jobs (done-marker with the current hash) are skipped; a job killed half-way is
//! redone (a training run resumes from its last checkpoint). A second experiment on a folder
//! whose scheduler or jobs are alive is refused, naming the job it would collide on.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::error::{Result, ResultExt, bail};
use serde::{Deserialize, Serialize};
use steerlab_data::atomic::write_atomic;
use steerlab_study::jobs::{Graph, Job};
use steerlab_study::markers::{self, JobState};
use steerlab_study::{ExperimentConfig, Results};

use crate::Event;
use crate::replicate_progress::{ReplicateProgress, replicate_progress};

/// How the local scheduler runs a job.
#[derive(Debug, Clone)]
pub enum Executor {
    /// In this process, one job at a time (progress of each training run is reported).
    InProcess,
    /// In up to `jobs` other processes; a job's output goes to `DIR/jobs/logs/ID.log`. On one
    /// device, `jobs` long-lived `EXE experiment run-job DIR - --device DEVICE` processes run the
    /// jobs they are sent one after another ([`crate::workers`]). With `device` `cuda` on a
    /// machine with several GPUs, each job is an `EXE experiment run-job DIR ID` process with
    /// its own `cuda:N` (the least busy GPU; [`GpuPool`]).
    Subprocess {
        /// The steerlab binary.
        exe: PathBuf,
        /// The device argument passed on (`cpu`, `cuda`, `cuda:N`).
        device: String,
        /// Jobs at once (≥ 1).
        jobs: usize,
    },
}

/// The process that drives an experiment folder (`jobs/scheduler.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Scheduler {
    host: String,
    pid: u32,
    launcher: String,
}

fn scheduler_path(dir: &Path) -> PathBuf {
    markers::jobs_dir(dir).join("scheduler.json")
}

/// Claims `dir` for this process: refuses when another live scheduler or job uses it (naming
/// the job), then writes `jobs/config.toml`, `jobs/graph.json` and `jobs/scheduler.json`.
pub fn prepare(cfg: &ExperimentConfig, dir: &Path, launcher: &str) -> Result<Graph> {
    std::fs::create_dir_all(markers::jobs_dir(dir))
        .with_context(|| format!("creating {}", markers::jobs_dir(dir).display()))?;
    // A job process of a scheduler killed a moment ago may still be exiting: look again for a
    // few seconds before refusing.
    let t = Instant::now();
    while let Err(e) = refuse_if_busy(dir, launcher) {
        if t.elapsed() > Duration::from_secs(3) {
            return Err(e);
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let graph = Graph::of(cfg);
    // The jobs read this copy (on any node): `precision = "auto"` is resolved here, once.
    write_atomic(
        &markers::config_path(dir),
        cfg.resolved().to_toml().as_bytes(),
    )?;
    write_atomic(&markers::graph_path(dir), graph.to_json().as_bytes())?;
    let me = Scheduler {
        host: markers::host_name(),
        pid: std::process::id(),
        launcher: launcher.into(),
    };
    write_atomic(
        &scheduler_path(dir),
        (serde_json::to_string_pretty(&me)? + "\n").as_bytes(),
    )?;
    Ok(graph)
}

/// An error when a live process of another experiment works in `dir`. A Slurm submission
/// does not refuse the live jobs of an earlier Slurm submission: [`crate::slurm::submit`]
/// adopts those with the same inputs and names those with other inputs.
fn refuse_if_busy(dir: &Path, launcher: &str) -> Result<()> {
    let live = markers::live_starts(dir)
        .into_iter()
        .find(|(_, s)| !(launcher == "slurm" && s.launcher == "slurm"));
    if let Some((id, s)) = live {
        bail!(
            "{}: job {id} is running (pid {} on {}) for another steerlab experiment on this folder; wait for it to finish or stop it, then run again",
            dir.display(),
            s.pid,
            s.host
        );
    }
    let p = scheduler_path(dir);
    if let Some(s) = std::fs::read_to_string(&p)
        .ok()
        .and_then(|t| serde_json::from_str::<Scheduler>(&t).ok())
    {
        let alive = s.host == markers::host_name()
            && s.pid != std::process::id()
            && Path::new(&format!("/proc/{}", s.pid)).exists()
            && std::fs::read_to_string(format!("/proc/{}/cmdline", s.pid))
                .is_ok_and(|c| c.contains("steerlab") || c.contains("experiment"));
        if alive {
            bail!(
                "{}: another steerlab experiment (pid {} on {}, {} launcher) is running on this folder; wait for it to finish or stop it, then run again",
                dir.display(),
                s.pid,
                s.host,
                s.launcher
            );
        }
    }
    Ok(())
}

/// Where [`launch`] runs the jobs.
#[derive(Debug, Clone)]
pub enum Launch {
    /// This machine: `jobs` at once (default: cores ÷ `threads_per_job`); 1 runs them in this
    /// process ([`Executor::InProcess`]), more as job processes ([`Executor::Subprocess`]).
    Local {
        /// Jobs at once.
        jobs: Option<usize>,
    },
    /// A Slurm cluster ([`run_slurm`]), `extra` flags passed to every `sbatch`.
    Slurm {
        /// Extra sbatch flags (partition, account, time, …).
        extra: Vec<String>,
    },
}

/// Runs (or continues) the experiment `cfg` in `dir` where `how` says, the jobs calling `exe`
/// (the steerlab binary) with `--device device_arg` when they run as their own processes.
#[allow(clippy::too_many_arguments)]
pub fn launch(
    cfg: &ExperimentConfig,
    dir: &Path,
    device: tch::Device,
    device_arg: &str,
    exe: &Path,
    stop: &'static AtomicBool,
    how: Launch,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<Results> {
    match how {
        Launch::Slurm { extra } => {
            let opts = crate::slurm::SlurmOptions {
                cpus_per_task: cfg.threads_per_job,
                gpu: device.is_cuda(),
                extra,
                ..crate::slurm::SlurmOptions::new(exe, device_arg)
            };
            run_slurm(cfg, dir, &opts, on_event)
        }
        Launch::Local { jobs } => {
            let jobs = jobs.unwrap_or_else(|| default_jobs(cfg, device_arg));
            let executor = if jobs <= 1 {
                Executor::InProcess
            } else {
                Executor::Subprocess {
                    exe: exe.to_path_buf(),
                    device: device_arg.into(),
                    jobs,
                }
            };
            run_local(cfg, dir, device, stop, &executor, on_event)
        }
    }
}

/// A job's cost before any is measured, in rough seconds, for the order jobs start in
/// ([`Graph::by_priority`]): training by its image passes (ResNet-18's about 4× PilotNet's),
/// the other stages by their test images. Only the order depends on it, never a result.
pub(crate) fn static_cost(cfg: &ExperimentConfig, job: &steerlab_study::jobs::Job) -> f64 {
    let Some(r) = job.run() else {
        return 1.0;
    };
    let per_image = match r.arch {
        steerlab_nn::Arch::PilotNet => 1e-3,
        steerlab_nn::Arch::ResNet18 => 4e-3,
    };
    let frames = |c: &steerlab_study::DataConfig| c.select.unwrap_or(c.frames) as f64;
    match job.stage() {
        "train" => {
            let side = match r.data {
                steerlab_study::Side::Source => &cfg.source,
                steerlab_study::Side::Target => &cfg.target,
            };
            r.hyper.epochs as f64 * frames(side) * per_image
        }
        "saliency" => cfg.attention.samples as f64 * 50.0 * per_image,
        _ => frames(&cfg.target) * per_image / 3.0 + 1.0,
    }
}

/// Jobs run at once on this machine when `--jobs` is not given: one per GPU on a machine of
/// several (with `device_arg` plain `cuda`), else cores ÷ `threads_per_job`.
pub fn default_jobs(cfg: &ExperimentConfig, device_arg: &str) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    match GpuPool::of_machine(device_arg) {
        Some(pool) => pool.len(),
        None => (cores / cfg.threads_per_job).max(1),
    }
}

/// Runs (or continues) the experiment `cfg` in `dir` on this machine and returns its
/// `results.json`. `stop`, once set (Ctrl-C), starts no new job, lets running ones checkpoint
/// and returns an error saying how to continue.
pub fn run_local(
    cfg: &ExperimentConfig,
    dir: &Path,
    device: tch::Device,
    stop: &'static AtomicBool,
    executor: &Executor,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<Results> {
    let graph = prepare(cfg, dir, "local")?;
    match executor {
        Executor::InProcess => {
            let mut tracker = Tracker::new(&graph, cfg, dir, 1);
            for job in &graph.jobs {
                if tracker.is_done(&job.id) {
                    continue;
                }
                if stop.load(Ordering::Relaxed) {
                    bail!("interrupted; run the same command again to continue");
                }
                on_event(Event::JobStarted { id: &job.id });
                tracker.running.insert(job.id.clone(), Instant::now());
                tracker.report(on_event);
                let t = Instant::now();
                crate::job::run_job(dir, &job.id, device, stop, on_event)?;
                tracker.finished(job, t.elapsed().as_secs_f64());
                on_event(Event::JobFinished {
                    id: &job.id,
                    seconds: t.elapsed().as_secs_f64(),
                });
            }
        }
        Executor::Subprocess { exe, device, jobs } => {
            // One device: long-lived workers (`crate::workers`); GPUs shared out: a process
            // a job.
            let run = if GpuPool::of_machine(device).is_none() {
                crate::workers::run_workers
            } else {
                run_subprocesses
            };
            let launch = LocalRun {
                graph: &graph,
                dir,
                exe,
                device,
                n: (*jobs).max(1),
                cfg,
                stop,
            };
            run(&launch, on_event)?;
        }
    }
    crate::jobs::report::write_timings(&graph, dir)?;
    Ok(Results::read(dir)?)
}

/// What the two executors of `--jobs N` processes run: `graph`'s jobs in `dir`, each by
/// `exe` on `device`, at most `n` at a time, until `stop`.
#[derive(Clone, Copy)]
pub(crate) struct LocalRun<'a> {
    pub(crate) graph: &'a Graph,
    pub(crate) dir: &'a Path,
    pub(crate) exe: &'a Path,
    pub(crate) device: &'a str,
    pub(crate) n: usize,
    pub(crate) cfg: &'a ExperimentConfig,
    pub(crate) stop: &'static AtomicBool,
}

/// Runs `launch` with a `run-job` process per job (GPUs shared out between them).
fn run_subprocesses(launch: &LocalRun<'_>, on_event: &mut dyn FnMut(Event<'_>)) -> Result<()> {
    let LocalRun {
        graph,
        dir,
        exe,
        device,
        n,
        cfg,
        stop,
    } = *launch;
    let mut running: Vec<(String, Child, Instant)> = Vec::new();
    let mut failed: Option<(String, String)> = None;
    let mut gpus = GpuPool::of_machine(device);
    let mut tracker = Tracker::new(graph, cfg, dir, n);
    let order = graph.by_priority(|j| static_cost(cfg, j));
    // Job processes the stop was forwarded to.
    let mut signalled: HashSet<u32> = HashSet::new();
    loop {
        forward_stop(stop, running.iter().map(|r| r.1.id()), &mut signalled);
        let mut k = 0;
        while k < running.len() {
            if let Some(status) = running[k].1.try_wait()? {
                let (id, _, t) = running.remove(k);
                if let Some(pool) = &mut gpus {
                    pool.release(&id);
                }
                let ended = Ended { dir, stop };
                ended.record(
                    &mut tracker,
                    &id,
                    status.success(),
                    t,
                    &mut failed,
                    on_event,
                );
            } else {
                k += 1;
            }
        }
        let halt = failed.is_some() || stop.load(Ordering::Relaxed);
        if !halt {
            for job in order.iter().map(|&i| &graph.jobs[i]) {
                if running.len() >= n {
                    break;
                }
                if tracker.ready(job) {
                    let dev = match &mut gpus {
                        Some(pool) => pool.take(&job.id),
                        None => device.to_string(),
                    };
                    let child = spawn(dir, exe, &dev, job, cfg.threads_per_job)?;
                    on_event(Event::JobStarted { id: &job.id });
                    tracker.running.insert(job.id.clone(), Instant::now());
                    running.push((job.id.clone(), child, Instant::now()));
                }
            }
        }
        tracker.report(on_event);
        if running.is_empty() {
            return finished(graph, dir, &tracker, failed, stop);
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// What the local executors need to record a job process's end.
pub(crate) struct Ended<'a> {
    /// The experiment folder.
    pub(crate) dir: &'a Path,
    /// The stop flag: a job that ended after a stop is not a failure.
    pub(crate) stop: &'a AtomicBool,
}

impl Ended<'_> {
    /// Job `id`, started at `t`, ended (`ok`: its process reported success): done when its
    /// marker says so (an event and its time for the ETA), else the first failure, unless a
    /// stop ended it.
    pub(crate) fn record(
        &self,
        tracker: &mut Tracker<'_>,
        id: &str,
        ok: bool,
        t: Instant,
        failed: &mut Option<(String, String)>,
        on_event: &mut dyn FnMut(Event<'_>),
    ) {
        let job = tracker.graph.get(id).expect("a job of the graph");
        tracker.running.remove(id);
        if ok && markers::is_done(self.dir, job) {
            let secs = t.elapsed().as_secs_f64();
            tracker.finished(job, secs);
            on_event(Event::JobFinished { id, seconds: secs });
        } else if !self.stop.load(Ordering::Relaxed) && failed.is_none() {
            *failed = Some((id.to_string(), last_error(self.dir, job)));
        }
    }
}

/// How [`run_subprocesses`] ends once no job runs: the first failure, the stop, success when
/// every job is done, else the dependency that blocks the rest.
pub(crate) fn finished(
    graph: &Graph,
    dir: &Path,
    tracker: &Tracker<'_>,
    failed: Option<(String, String)>,
    stop: &AtomicBool,
) -> Result<()> {
    if let Some((id, why)) = failed {
        let log = markers::log_path(dir, &id);
        bail!(
            "job {id} failed: {why}\n  its log: {}\n  run the same command again to continue (finished jobs are kept)",
            log.display()
        );
    }
    if stop.load(Ordering::Relaxed) {
        bail!("interrupted; run the same command again to continue");
    }
    if graph.jobs.iter().all(|j| tracker.is_done(&j.id)) {
        return Ok(());
    }
    bail!(
        "no job can start: a dependency did not finish (see `steerlab experiment status {}`)",
        dir.display()
    );
}

/// Once `stop` is set, sends the signal that set it (SIGTERM when it was set otherwise) to
/// every running job process not sent it yet: each checkpoints and stops. The jobs run in
/// process groups of their own ([`spawn`]), so a terminal's Ctrl-C reaches them only through
/// this copy and none of them counts a second signal (which would make it exit at once).
pub(crate) fn forward_stop(
    stop: &AtomicBool,
    pids: impl Iterator<Item = u32>,
    signalled: &mut HashSet<u32>,
) {
    if !stop.load(Ordering::Relaxed) {
        return;
    }
    let sig = steerlab_data::stop::received().unwrap_or(steerlab_data::stop::SIGTERM);
    for pid in pids {
        if signalled.insert(pid)
            && let Err(e) = steerlab_data::stop::send(pid, sig)
        {
            tracing::debug!("job process {pid}: forwarding signal {sig}: {e}");
        }
    }
}

/// The GPUs of a machine shared out to job processes, one job per GPU while there are free
/// ones, then the least busy: `None` unless the device asked for is plain `cuda` and the
/// machine has more than one GPU (`cuda:N` pins every job to that GPU; one GPU needs no
/// sharing out).
#[derive(Debug)]
pub struct GpuPool {
    /// Jobs running on each GPU.
    load: Vec<usize>,
    /// The GPU of each running job.
    of: HashMap<String, usize>,
}

impl GpuPool {
    /// The pool for the device argument `device` on a machine with `count` GPUs.
    pub fn new(device: &str, count: usize) -> Option<Self> {
        (device == "cuda" && count > 1).then(|| Self {
            load: vec![0; count],
            of: HashMap::new(),
        })
    }

    /// [`GpuPool::new`] with this machine's GPU count.
    pub fn of_machine(device: &str) -> Option<Self> {
        if device != "cuda" {
            return None;
        }
        Self::new(device, tch::Cuda::device_count().max(0) as usize)
    }

    /// GPUs in the pool.
    pub fn len(&self) -> usize {
        self.load.len()
    }

    /// Whether the pool has no GPU (never: a pool has at least two).
    pub fn is_empty(&self) -> bool {
        self.load.is_empty()
    }

    /// The device argument of job `id`: `cuda:N` of the least busy GPU (lowest N on ties).
    pub fn take(&mut self, id: &str) -> String {
        let n = (0..self.load.len())
            .min_by_key(|&i| (self.load[i], i))
            .expect("a pool has GPUs");
        self.load[n] += 1;
        self.of.insert(id.to_string(), n);
        format!("cuda:{n}")
    }

    /// Job `id` ended: its GPU is free again.
    pub fn release(&mut self, id: &str) {
        if let Some(n) = self.of.remove(id) {
            self.load[n] -= 1;
        }
    }
}

/// Why a job's process ended without its done marker: its failure marker, else its log's
/// last line.
pub(crate) fn last_error(dir: &Path, job: &Job) -> String {
    if let JobState::Failed(f) = markers::state(dir, job) {
        return f.error;
    }
    std::fs::read_to_string(markers::log_path(dir, &job.id))
        .ok()
        .and_then(|l| {
            l.lines()
                .rev()
                .find(|l| !l.trim().is_empty())
                .map(str::to_string)
        })
        .unwrap_or_else(|| "it exited without finishing".into())
}

/// `--deterministic` when this process runs in libtorch's deterministic mode: its jobs run
/// in it too (local processes and Slurm tasks alike).
pub(crate) fn deterministic_flag() -> Option<&'static str> {
    steerlab_nn::backend::deterministic().then_some("--deterministic")
}

fn spawn(dir: &Path, exe: &Path, device: &str, job: &Job, threads: usize) -> Result<Child> {
    let log = markers::log_path(dir, &job.id);
    if let Some(p) = log.parent() {
        std::fs::create_dir_all(p).with_context(|| format!("creating {}", p.display()))?;
    }
    let out = std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
    let err = out.try_clone()?;
    let mut cmd = job_command(exe, threads);
    cmd.arg("experiment")
        .arg("run-job")
        .arg(dir)
        .arg(&job.id)
        .arg("--device")
        .arg(device)
        .args(deterministic_flag())
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err);
    cmd.spawn()
        .with_context(|| format!("starting {} for job {}", exe.display(), job.id))
}

/// `exe` as a job process (or worker) is started: `threads` libtorch threads, its own process
/// group, and killed with this process.
pub(crate) fn job_command(exe: &Path, threads: usize) -> Command {
    let mut cmd = Command::new(exe);
    cmd.env("OMP_NUM_THREADS", threads.to_string())
        .env("MKL_NUM_THREADS", threads.to_string())
        .env_remove("STEERLAB_THREADS");
    // A process group of its own: a terminal's Ctrl-C reaches the job only as the copy
    // `forward_stop` sends (one signal, not two).
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    // SAFETY: prctl is async-signal-safe; the closure only makes the child die with this
    // process (a killed scheduler leaves no job running; the next run redoes it).
    #[cfg(target_os = "linux")]
    #[allow(unsafe_code)]
    unsafe {
        use std::os::unix::process::CommandExt;
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            Ok(())
        });
    }
    cmd
}

/// Done / running / waiting counts and an ETA from measured job times.
pub(crate) struct Tracker<'g> {
    graph: &'g Graph,
    cfg: &'g ExperimentConfig,
    dir: PathBuf,
    workers: usize,
    /// Seconds of finished jobs per cost class.
    measured: HashMap<String, Vec<f64>>,
    /// Jobs done (read from the markers once, then kept up to date by [`Tracker::finished`]).
    done: HashSet<String>,
    pub(crate) running: BTreeMap<String, Instant>,
    last: Option<Instant>,
    /// Replicates done and what they can detect (recomputed when a job finishes).
    replicates: Vec<ReplicateProgress>,
}

impl<'g> Tracker<'g> {
    pub(crate) fn new(
        graph: &'g Graph,
        cfg: &'g ExperimentConfig,
        dir: &Path,
        workers: usize,
    ) -> Self {
        let mut measured: HashMap<String, Vec<f64>> = HashMap::new();
        let mut done = HashSet::new();
        for j in &graph.jobs {
            if let JobState::Done(d) = markers::state(dir, j) {
                measured.entry(j.cost_class()).or_default().push(d.seconds);
                done.insert(j.id.clone());
            }
        }
        let mut t = Self {
            graph,
            cfg,
            dir: dir.to_path_buf(),
            workers,
            measured,
            done,
            running: BTreeMap::new(),
            last: None,
            replicates: Vec::new(),
        };
        t.update_replicates();
        t
    }

    fn update_replicates(&mut self) {
        let done = &self.done;
        self.replicates = replicate_progress(self.cfg, &self.dir, self.graph, &|j: &Job| {
            done.contains(&j.id)
        });
    }

    pub(crate) fn finished(&mut self, job: &Job, seconds: f64) {
        self.running.remove(&job.id);
        self.done.insert(job.id.clone());
        self.measured
            .entry(job.cost_class())
            .or_default()
            .push(seconds);
        if matches!(
            job.stage(),
            "eval" | "train" | "saliency" | "drive" | "shift"
        ) {
            self.update_replicates();
        }
    }

    fn is_done(&self, id: &str) -> bool {
        self.done.contains(id)
    }

    /// Whether `job` can start: not done, not running, its dependencies done.
    pub(crate) fn ready(&self, job: &Job) -> bool {
        !self.is_done(&job.id)
            && !self.running.contains_key(&job.id)
            && job.deps.iter().all(|d| self.is_done(d))
    }

    fn estimate(&self, job: &Job) -> Option<f64> {
        let v = self.measured.get(&job.cost_class())?;
        Some(v.iter().sum::<f64>() / v.len() as f64)
    }

    pub(crate) fn report(&mut self, on_event: &mut dyn FnMut(Event<'_>)) {
        if self
            .last
            .is_some_and(|t| t.elapsed() < Duration::from_secs(2))
        {
            return;
        }
        self.last = Some(Instant::now());
        let (mut done, mut waiting) = (0, 0);
        let mut left = 0.0;
        let mut known = true;
        for j in &self.graph.jobs {
            if self.is_done(&j.id) {
                done += 1;
                continue;
            }
            let est = self.estimate(j);
            known &= est.is_some();
            let est = est.unwrap_or(0.0);
            match self.running.get(&j.id) {
                Some(t) => left += (est - t.elapsed().as_secs_f64()).max(0.0),
                None => {
                    waiting += 1;
                    left += est;
                }
            }
        }
        on_event(Event::Jobs {
            done,
            running: self.running.len(),
            waiting,
            eta_s: known.then_some(left / self.workers as f64),
            replicates: &self.replicates,
        });
    }
}

/// Submits the experiment `cfg` in `dir` to Slurm ([`crate::slurm`]), waits for its jobs and
/// returns its `results.json`. Jobs already done are not submitted again.
pub fn run_slurm(
    cfg: &ExperimentConfig,
    dir: &Path,
    opts: &crate::slurm::SlurmOptions,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<Results> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let dir = &dir
        .canonicalize()
        .with_context(|| format!("resolving {}", dir.display()))?;
    let graph = prepare(cfg, dir, "slurm")?;
    let sub = crate::slurm::submit(dir, &graph, opts)?;
    on_event(Event::Note(&format!(
        "submitted {} jobs to Slurm; `steerlab experiment status {}` shows them",
        sub.jobs.len(),
        dir.display()
    )));
    // The replicates done and what they detect, re-read from the job markers when a job
    // finishes.
    let (mut seen, mut replicates) = (usize::MAX, Vec::new());
    crate::slurm::wait(
        dir,
        &graph,
        &sub,
        Duration::from_secs(1),
        &mut |done, running, waiting| {
            if done != seen {
                seen = done;
                replicates =
                    replicate_progress(cfg, dir, &graph, &|j: &Job| markers::is_done(dir, j));
            }
            on_event(Event::Jobs {
                done,
                running,
                waiting,
                eta_s: None,
                replicates: &replicates,
            })
        },
    )?;
    crate::jobs::report::write_timings(&graph, dir)?;
    Ok(Results::read(dir)?)
}

/// `steerlab experiment status DIR`: per stage how many jobs are done, running, failed or
/// waiting, then every job that is not done, with its pid or Slurm id, error and log.
pub fn status(dir: &Path) -> Result<String> {
    let cfg = crate::job::read_config(dir)?;
    let graph = Graph::of(&cfg);
    let mut counts: BTreeMap<&str, [usize; 4]> = BTreeMap::new();
    let mut lines = Vec::new();
    for j in &graph.jobs {
        let c = counts.entry(j.stage()).or_default();
        match markers::state(dir, j) {
            JobState::Done(_) => c[0] += 1,
            JobState::Started(s) => {
                let alive = markers::process_alive(&s);
                let what = match (alive, &s.slurm_job_id) {
                    (Some(true), _) => format!("running (pid {} on {})", s.pid, s.host),
                    (Some(false), _) => "killed before it finished (the next run redoes it)".into(),
                    (None, Some(id)) => format!("running on {} (Slurm job {id})", s.host),
                    (None, None) => format!("running on {} (pid {})", s.host, s.pid),
                };
                if alive == Some(false) {
                    c[3] += 1;
                } else {
                    c[1] += 1;
                }
                lines.push(format!("  {:<40} {what}", j.id));
            }
            JobState::Failed(f) => {
                c[2] += 1;
                lines.push(format!(
                    "  {:<40} FAILED: {}\n  {:<40} log: {}",
                    j.id, f.error, "", f.log
                ));
            }
            JobState::Waiting => c[3] += 1,
        }
    }
    let mut text = format!("{}: {} jobs\n", dir.display(), graph.jobs.len());
    for (stage, [d, r, f, w]) in &counts {
        text += &format!("  {stage:<10} {d:>4} done {r:>4} running {f:>4} failed {w:>4} waiting\n");
    }
    for l in lines {
        text += &l;
        text.push('\n');
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Writes a start marker of `id` for the live process `pid` run by `launcher`.
    fn started(dir: &Path, id: &str, pid: u32, launcher: &str) {
        let s = markers::Started {
            hash: "h".into(),
            host: markers::host_name(),
            pid,
            started_unix_s: 0.0,
            launcher: launcher.into(),
            slurm_job_id: None,
        };
        let d = markers::jobs_dir(dir).join("started");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(
            d.join(format!("{id}.json")),
            serde_json::to_string(&s).unwrap(),
        )
        .unwrap();
    }

    #[test]
    fn each_job_gets_the_least_busy_gpu() {
        assert!(GpuPool::new("cuda", 1).is_none());
        assert!(GpuPool::new("cuda:1", 4).is_none());
        assert!(GpuPool::new("cpu", 4).is_none());
        let mut p = GpuPool::new("cuda", 3).unwrap();
        assert_eq!(p.len(), 3);
        let got: Vec<String> = ["a", "b", "c", "d"].iter().map(|j| p.take(j)).collect();
        assert_eq!(got, ["cuda:0", "cuda:1", "cuda:2", "cuda:0"]);
        p.release("b");
        assert_eq!(p.take("e"), "cuda:1");
        p.release("a");
        p.release("d");
        assert_eq!(p.take("f"), "cuda:0");
    }

    /// A Slurm job of an earlier submission still running blocks a local run on the folder
    /// but not a new Slurm submission (which adopts it); a local job blocks both.
    #[test]
    fn live_slurm_jobs_block_a_local_run_but_not_a_resubmission() {
        let tmp = tempfile::tempdir().unwrap();
        let cfg = ExperimentConfig::quick();
        let mut child = std::process::Command::new("sleep")
            .arg("60")
            .spawn()
            .unwrap();
        started(tmp.path(), "data-test", child.id(), "slurm");
        let err = prepare(&cfg, tmp.path(), "local").unwrap_err().to_string();
        assert!(
            err.contains("job data-test is running") && err.contains(&child.id().to_string()),
            "{err}"
        );
        prepare(&cfg, tmp.path(), "slurm").unwrap();
        started(tmp.path(), "data-test", child.id(), "local");
        let err = prepare(&cfg, tmp.path(), "slurm").unwrap_err().to_string();
        assert!(err.contains("job data-test is running"), "{err}");
        let _ = child.kill();
        let _ = child.wait();
    }
}
