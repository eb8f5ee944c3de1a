//! The tests of [`super::submit`] and [`super::wait`] as a whole: a missing `sbatch`, and a
//! real one-node Slurm cluster (when the machine has one).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use steerlab_study::jobs::{Graph, Job, JobKind};
use steerlab_study::markers;

use super::commands::query_squeue;
use super::programs::find_program;
use super::script::shell_quote;
use super::*;

fn opts() -> SlurmOptions {
    SlurmOptions::new("/opt/steer lab/steerlab", "cpu")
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

/// Starts the one-node test cluster in `tmp` (stopped when the returned guard drops) and
/// returns it with options whose `sbatch`, `squeue` and `scancel` are wrappers pointing at it
/// and whose steerlab is [`FAKE_EXE`].
fn start_cluster(tmp: &Path) -> (Cluster, SlurmOptions) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/slurm-cluster.sh");
    let state = tmp.join("slurm");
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
        let w = tmp.join(format!("bin/{name}"));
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

    let exe = tmp.join("fake-steerlab");
    std::fs::write(&exe, FAKE_EXE).unwrap();
    make_executable(&exe);
    let mut o = SlurmOptions::new(&exe, "cpu");
    o.sbatch = sbatch;
    o.extra = vec!["--time=10".into()];
    (cluster, o)
}

/// The first submission of `graph`, whose job `b` is told to fail: [`wait`] reports b's
/// failure with its Slurm id, reason and log, and job a ran in its Slurm allocation.
fn first_submission_fails_at_b(
    dir: &Path,
    graph: &Graph,
    o: &SlurmOptions,
    t0: Instant,
) -> Submission {
    let sub = submit(dir, graph, o).unwrap();
    assert_eq!(sub.jobs.len(), 4);
    assert!(script_path(dir, "d").exists() && submitted_path(dir).exists());
    let mut polls = 0;
    let err = wait(
        dir,
        graph,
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
        e.contains(&markers::log_path(dir, "b").display().to_string()),
        "{e}"
    );
    assert!(e.contains("again resumes"), "{e}");
    eprintln!(
        "failure after {:.1} s, {polls} polls:\n{e}",
        t0.elapsed().as_secs_f64()
    );
    let log = std::fs::read_to_string(markers::log_path(dir, "b")).unwrap();
    assert!(log.contains("running b"), "{log}");
    let env_a = std::fs::read_to_string(dir.join("env-a")).unwrap();
    assert!(env_a.contains("job=steerlab-a cpus=1"), "{env_a}");
    assert!(env_a.contains(&format!("pwd={}", dir.display())), "{env_a}");
    sub
}

/// After b's failure: d, which can never run, was cancelled and nothing is left pending; c
/// (which does not depend on b) ran or still runs, and is waited for.
fn d_is_cancelled_and_c_finishes(dir: &Path, graph: &Graph, sub: &Submission) {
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
    let c = graph.get("c").unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    while !markers::is_done(dir, c) {
        assert!(Instant::now() < deadline, "c never finished");
        std::thread::sleep(Duration::from_millis(300));
    }
}

/// Resubmitting after the fix runs b and d only; a second submission while they are queued or
/// running adopts them (no double run), one with other inputs for a queued job is refused
/// naming it; the resubmission then finishes every job.
fn resubmission_runs_b_and_d(dir: &Path, graph: &Graph, o: &SlurmOptions) {
    std::fs::remove_file(dir.join("fail-b")).unwrap();
    let sub2 = submit(dir, graph, o).unwrap();
    let ids: Vec<&str> = sub2.jobs.iter().map(|(j, _)| j.as_str()).collect();
    assert_eq!(ids, ["b", "d"]);
    assert!(
        sub2.adopted.is_empty(),
        "b and d of the first submission ended"
    );
    let sub3 = submit(dir, graph, o).unwrap();
    assert_eq!(sub3.jobs, sub2.jobs);
    assert_eq!(sub3.adopted, ["b", "d"]);
    let mut changed = graph.clone();
    changed.jobs[3].hash = "hash-d-changed".into();
    let e = format!("{:#}", submit(dir, &changed, o).unwrap_err());
    let d2 = sub2.slurm_id("d").unwrap();
    assert!(
        e.contains(&format!(
            "job d is still queued or running in Slurm as job {d2}"
        )),
        "{e}"
    );
    let mut last = (0, 0, 0);
    wait(
        dir,
        graph,
        &sub2,
        Duration::from_millis(300),
        &mut |d, r, w| last = (d, r, w),
    )
    .unwrap();
    assert_eq!(last, (4, 0, 0));
    assert!(graph.jobs.iter().all(|j| markers::is_done(dir, j)));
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
    let (cluster, o) = start_cluster(tmp.path());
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
    let sub = first_submission_fails_at_b(&dir, &graph, &o, t0);
    d_is_cancelled_and_c_finishes(&dir, &graph, &sub);
    resubmission_runs_b_and_d(&dir, &graph, &o);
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
