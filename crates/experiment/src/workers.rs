//! Long-lived job processes for `--jobs N > 1` on one device: N `steerlab experiment run-job DIR -`
//! processes, each running the jobs the scheduler sends it one after another, in-process.
//!
//! A job process costs about 0.3 s to start and stop (libtorch's initialisation), which is a
//! quarter of `--quick`'s average job; a worker pays it once. The protocol is one line per
//! job each way: the scheduler writes the job id to the worker's stdin, the worker answers
//! `done ID ok` or `done ID failed` on its stdout once the job's markers are written. While a
//! job runs, the worker's stdout and stderr are the job's log, `DIR/jobs/logs/ID.log`, as for
//! a process per job. A worker that exits (stdin closed, a stop, a crash) ends its line
//! stream; a job it held without answering counts as failed. Jobs run in one process give
//! the same bytes as jobs run each in its own (the `--jobs 1` executor already does that).

use std::collections::HashSet;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use steerlab_study::ExperimentConfig;
use steerlab_study::markers;

use crate::Event;
use crate::error::{Result, ResultExt, bail};
use crate::scheduler::{
    Ended, LocalRun, Tracker, finished, forward_stop, job_command, static_cost,
};

/// The worker side: runs each job id read from `input` with `run`, its output going to the
/// job's log, and answers on the stdout it was started with (module docs). Returns at the end
/// of `input`, or after the job a stop request ended.
pub fn serve(
    dir: &Path,
    input: impl BufRead,
    stop: &AtomicBool,
    run: &mut dyn FnMut(&str) -> Result<()>,
) -> Result<()> {
    let mut answers = Redirect::new()?;
    for line in input.lines() {
        let line = line.context("reading a job id from the scheduler")?;
        let id = line.trim();
        if id.is_empty() {
            continue;
        }
        let log = markers::log_path(dir, id);
        if let Some(p) = log.parent() {
            std::fs::create_dir_all(p).with_context(|| format!("creating {}", p.display()))?;
        }
        let file =
            std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        answers.to_log(&file)?;
        let r = run(id);
        if let Err(e) = &r {
            eprintln!("error: {}", steerlab_spec::error::chain_text(e));
        }
        answers.restore()?;
        answers.answer(id, r.is_ok())?;
        if stop.load(Ordering::Relaxed) {
            break;
        }
    }
    Ok(())
}

/// The worker's standard streams: the answer channel (its stdout when started) and its
/// stderr kept aside, fds 1 and 2 pointed at a job's log while the job runs.
struct Redirect {
    answers: std::fs::File,
    stderr: std::os::fd::OwnedFd,
}

impl Redirect {
    fn new() -> Result<Self> {
        use std::os::fd::AsFd;
        let answers = std::io::stdout().as_fd().try_clone_to_owned()?;
        let stderr = std::io::stderr().as_fd().try_clone_to_owned()?;
        Ok(Self {
            answers: std::fs::File::from(answers),
            stderr,
        })
    }

    /// Points fds 1 and 2 at `log`.
    fn to_log(&self, log: &std::fs::File) -> Result<()> {
        use std::os::fd::AsRawFd;
        std::io::stdout().flush()?;
        dup2(log.as_raw_fd(), 1)?;
        dup2(log.as_raw_fd(), 2)
    }

    /// Points fds 1 and 2 back at the worker's stderr (nothing is printed between jobs but
    /// a failure of the worker itself).
    fn restore(&self) -> Result<()> {
        use std::os::fd::AsRawFd;
        std::io::stdout().flush()?;
        dup2(self.stderr.as_raw_fd(), 1)?;
        dup2(self.stderr.as_raw_fd(), 2)
    }

    fn answer(&mut self, id: &str, ok: bool) -> Result<()> {
        let status = if ok { "ok" } else { "failed" };
        writeln!(self.answers, "done {id} {status}")?;
        self.answers.flush()?;
        Ok(())
    }
}

fn dup2(from: i32, to: i32) -> Result<()> {
    // SAFETY: dup2(2) only replaces the descriptor `to` with a copy of the open `from`.
    #[allow(unsafe_code)]
    let rc = unsafe { libc::dup2(from, to) };
    if rc < 0 {
        bail!(
            "redirecting a job's output: {}",
            std::io::Error::last_os_error()
        );
    }
    Ok(())
}

/// A worker process as the scheduler sees it.
struct Worker {
    child: Child,
    /// `None` once closed (the worker then exits after its job).
    stdin: Option<ChildStdin>,
    /// The job it runs, and since when.
    job: Option<(String, Instant)>,
}

/// What a worker's answer thread reports: the worker's index, and the job it finished with
/// its success, or `None` when the worker's stdout closed (it exited).
type Answer = (usize, Option<(String, bool)>);

/// The scheduler side: runs `graph`'s jobs in up to `n` worker processes (module docs), with
/// the same order, progress events, failure and stop handling as one process per job.
pub(crate) fn run_workers(
    launch: &LocalRun<'_>,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<()> {
    let LocalRun {
        graph,
        dir,
        exe,
        device,
        n,
        cfg,
        stop,
    } = *launch;
    let (tx, rx) = mpsc::channel::<Answer>();
    let mut workers: Vec<Option<Worker>> = Vec::new();
    let mut failed: Option<(String, String)> = None;
    let mut tracker = Tracker::new(graph, cfg, dir, n);
    let order = graph.by_priority(|j| static_cost(cfg, j));
    let mut signalled: HashSet<u32> = HashSet::new();
    let mut pending: Vec<Answer> = Vec::new();
    loop {
        let pids = workers.iter().flatten().filter(|w| w.job.is_some());
        forward_stop(stop, pids.map(|w| w.child.id()), &mut signalled);
        pending.extend(rx.try_iter());
        for (k, answer) in pending.drain(..) {
            let Some(w) = workers.get_mut(k).and_then(Option::as_mut) else {
                continue;
            };
            let held = w.job.take();
            let outcome = match answer {
                Some((id, ok)) => held.filter(|(h, _)| *h == id).map(|(_, t)| (id, ok, t)),
                None => {
                    let _ = w.child.wait();
                    workers[k] = None;
                    held.map(|(id, t)| (id, false, t))
                }
            };
            let Some((id, ok, t)) = outcome else { continue };
            Ended { dir, stop }.record(&mut tracker, &id, ok, t, &mut failed, on_event);
        }
        if failed.is_none() && !stop.load(Ordering::Relaxed) {
            for job in order.iter().map(|&i| &graph.jobs[i]) {
                let busy = workers.iter().flatten().filter(|w| w.job.is_some()).count();
                if busy >= n {
                    break;
                }
                if !tracker.ready(job) {
                    continue;
                }
                let k = idle_worker(&mut workers, exe, dir, device, cfg, &tx)?;
                let w = workers[k].as_mut().expect("an idle worker");
                let sent = w
                    .stdin
                    .as_mut()
                    .map(|s| writeln!(s, "{}", job.id).and_then(|()| s.flush()));
                if !matches!(sent, Some(Ok(()))) {
                    bail!(
                        "job {}: the worker process {} is gone",
                        job.id,
                        w.child.id()
                    );
                }
                w.job = Some((job.id.clone(), Instant::now()));
                on_event(Event::JobStarted { id: &job.id });
                tracker.running.insert(job.id.clone(), Instant::now());
            }
        }
        tracker.report(on_event);
        if workers.iter().flatten().all(|w| w.job.is_none()) {
            for w in workers.iter_mut().flatten() {
                w.stdin = None;
                let _ = w.child.wait();
            }
            return finished(graph, dir, &tracker, failed, stop);
        }
        pending.extend(rx.recv_timeout(Duration::from_millis(100)));
    }
}

/// The index of an idle worker, starting one when none is idle.
fn idle_worker(
    workers: &mut Vec<Option<Worker>>,
    exe: &Path,
    dir: &Path,
    device: &str,
    cfg: &ExperimentConfig,
    tx: &mpsc::Sender<Answer>,
) -> Result<usize> {
    if let Some(k) = workers.iter().position(|w| {
        w.as_ref()
            .is_some_and(|w| w.job.is_none() && w.stdin.is_some())
    }) {
        return Ok(k);
    }
    let k = workers.len();
    let mut cmd = job_command(exe, cfg.threads_per_job);
    cmd.arg("experiment")
        .arg("run-job")
        .arg(dir)
        .arg("-")
        .arg("--device")
        .arg(device)
        .args(crate::scheduler::deterministic_flag())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    let mut child = cmd
        .spawn()
        .with_context(|| format!("starting the worker process {}", exe.display()))?;
    let stdout = child.stdout.take().expect("piped");
    let stdin = child.stdin.take();
    let tx = tx.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(|l| l.ok()) {
            let mut parts = line.split_whitespace();
            if let (Some("done"), Some(id), Some(status)) =
                (parts.next(), parts.next(), parts.next())
            {
                let _ = tx.send((k, Some((id.to_string(), status == "ok"))));
            }
        }
        let _ = tx.send((k, None));
    });
    workers.push(Some(Worker {
        child,
        stdin,
        job: None,
    }));
    Ok(k)
}
