//! `steerlab experiment --quick` once per test run, as a shared fixture, and the commands that
//! work on its run folders (eval, export, train --resume) and configs.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use assert_cmd::Command;
use predicates::prelude::*;
use predicates::str::contains;

fn steerlab() -> Command {
    Command::cargo_bin("steerlab").unwrap()
}

/// A one-seed PilotNet-only `--quick` (saliency and drives kept), run with `--jobs 1` (in
/// this process) once for the tests that rerun a study another way (killed and resumed, on
/// Slurm) and compare bytes: every stage of the graph at a tenth of the quick study's cost.
fn small() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir =
            steerlab_data::test_util::fixture_dir(Path::new(env!("CARGO_TARGET_TMPDIR")), "small");
        quick_config(&dir.with_extension("toml"), small_toml);
        in_process_study(&dir, &dir.with_extension("toml"), &[]);
        dir
    })
}

/// `steerlab -q experiment --jobs 1 --device cpu [extra…] --out DIR CONFIG`, which must succeed.
fn in_process_study(dir: &Path, config: &Path, extra: &[&str]) {
    steerlab()
        .args(["-q", "experiment", "--jobs", "1", "--device", "cpu"])
        .args(extra)
        .arg("--out")
        .arg(dir)
        .arg(config)
        .assert()
        .success();
}

/// The quick experiment folder, made once for all tests of this file.
fn quick() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir =
            steerlab_data::test_util::fixture_dir(Path::new(env!("CARGO_TARGET_TMPDIR")), "quick");
        steerlab()
            .args(["-q", "experiment", "--quick", "--device", "cpu", "--out"])
            .arg(&dir)
            .assert()
            .success();
        dir
    })
}

/// The rows of `--quick`'s Table I: the paper's four strategies per architecture, then the
/// domain-adaptation baselines of its `[adapt]` table (marked †).
const QUICK_ROWS: [(&str, &str); 13] = [
    ("PilotNet", "source"),
    ("PilotNet", "source-flipped"),
    ("PilotNet", "finetuned"),
    ("PilotNet", "finetuned-flipped"),
    ("PilotNet", "joint †"),
    ("PilotNet", "coral †"),
    ("PilotNet", "dann †"),
    ("PilotNet", "l2-sp †"),
    ("ResNet-18", "source"),
    ("ResNet-18", "source-flipped"),
    ("ResNet-18", "finetuned"),
    ("ResNet-18", "finetuned-flipped"),
    ("ResNet-18", "adabn †"),
];

#[test]
fn quick_experiment_fills_every_row_with_every_seed() {
    let dir = quick();
    let table = std::fs::read_to_string(dir.join("table.md")).unwrap();
    let rows: Vec<&str> = table
        .lines()
        .filter(|l| l.starts_with("| PilotNet") || l.starts_with("| ResNet-18"))
        .collect();
    assert_eq!(rows.len(), QUICK_ROWS.len(), "{table}");
    for (row, (arch, s)) in rows.iter().zip(QUICK_ROWS) {
        assert!(row.starts_with(&format!("| {arch} | {s} |")), "{table}");
        assert!(row.contains('±'), "mean ± sd over seeds: {table}");
    }
    assert!(table.contains("† Beyond the paper"), "{table}");
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    assert_eq!(results["schema_version"], 4);
    assert_eq!(results["test"]["path"], "data/target-test.steer");
    assert_eq!(results["test_blocks"], 5, "one block per held-out route");
    let rows = results["rows"].as_array().unwrap();
    assert_eq!(rows.len(), QUICK_ROWS.len());
    let n = rows[0]["seeds"][0]["count"].as_u64().unwrap();
    assert!(results["constant_baseline_mse_deg2"].as_f64().unwrap() > 0.0);
    for r in rows {
        let seeds = r["seeds"].as_array().unwrap();
        assert_eq!(
            seeds
                .iter()
                .map(|s| s["seed"].as_u64().unwrap())
                .collect::<Vec<_>>(),
            [1, 2]
        );
        for s in seeds {
            assert_eq!(s["count"].as_u64(), Some(n), "same test set for all");
            let run = dir.join(s["run"].as_str().unwrap());
            assert!(
                run.ends_with(format!("seed-{}", s["seed"])),
                "{}",
                run.display()
            );
            // AdaBN trains nothing: its record replaces the training files.
            let trained: &[&str] = if r["strategy"] == "adabn" {
                &["adabn.json"]
            } else {
                &[
                    "config.toml",
                    "metrics.csv",
                    "timings.csv",
                    "last.safetensors",
                ]
            };
            // A finished run's `last` keeps its weights, not the Adam moments.
            if r["strategy"] != "adabn" {
                let last = run.join("last.safetensors");
                let meta = steerlab_nn::read_checkpoint_meta(&last).unwrap();
                assert!(meta.adam.is_none(), "{} kept its optimiser", last.display());
                let f = steerlab_nn::safetensors::SafeTensorsFile::read_header(&last).unwrap();
                assert!(
                    f.tensors().keys().all(|k| !k.starts_with("adam.")),
                    "{}",
                    last.display()
                );
            }
            for f in trained
                .iter()
                .chain(&["best.safetensors", "eval.json", "predictions.csv"])
            {
                assert!(run.join(f).is_file(), "{} lacks {f}", run.display());
            }
            // L2-SP chose its α on the validation split: the kept candidate's checkpoint.
            if r["strategy"] == "l2-sp" {
                let c: serde_json::Value = serde_json::from_str(
                    &std::fs::read_to_string(run.join("l2_sp_alpha.json")).unwrap(),
                )
                .unwrap();
                let cands = c["candidates"].as_array().unwrap();
                assert_eq!(cands.len(), 4, "{c}");
                let val = |k: &serde_json::Value| k[1].as_f64().unwrap();
                let best = cands.iter().map(val).fold(f64::INFINITY, f64::min);
                let chosen = c["chosen"].as_f64().unwrap();
                let kept = cands
                    .iter()
                    .find(|k| k[0].as_f64() == Some(chosen))
                    .unwrap();
                assert_eq!(val(kept), best, "{c}");
                assert_eq!(
                    std::fs::read(run.join("best.safetensors")).unwrap(),
                    std::fs::read(run.join(format!("alpha-{chosen:e}/best.safetensors"))).unwrap()
                );
            }
            // CORAL's λ balances the calibration run's last epoch (Sun & Saenko's rule).
            if r["strategy"] == "coral" {
                check_coral_lambda(&run);
            }
            // The attention columns are filled for every model, shares summing to 100 %.
            for key in ["saliency", "saliency_roi"] {
                let v: Vec<f64> = s[key]
                    .as_array()
                    .unwrap_or_else(|| panic!("{key} missing in {s}"))
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect();
                assert_eq!(v.len(), 3);
                assert!((v.iter().sum::<f64>() - 100.0).abs() < 1e-6, "{key} {v:?}");
            }
            let sal = run.join("saliency");
            for f in [
                "saliency.json",
                "shares.csv",
                "mean_map.npy",
                "mean_map.png",
            ] {
                assert!(sal.join(f).is_file(), "{} lacks {f}", sal.display());
            }
        }
    }
    // No timings, hosts or dates in results.json (its only `seconds` is the routes' length).
    let text = std::fs::read_to_string(dir.join("results.json")).unwrap();
    assert!(!text.contains("host") && !text.contains("critical_path") && !text.contains(" UTC"));
    for f in [
        "fig3_regions.png",
        "fig4_roi_regions.png",
        "fig7_mean_saliency.png",
        "fig8_region_shares.png",
        "lanes_strip.png",
    ] {
        let img = image::open(dir.join("figures").join(f)).unwrap();
        assert!(img.width() >= 400 && img.height() >= 200, "{f}");
    }
    // The lane strip lists the sampled test images it shows, each with its trust status.
    let strip: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("figures/lanes_strip.json")).unwrap(),
    )
    .unwrap();
    let shown = strip["frames"].as_array().unwrap();
    let sample = strip["sample"].as_u64().unwrap() as usize;
    assert_eq!(shown.len(), sample.min(8), "{strip}");
    for f in shown {
        let status = f["status"].as_str().unwrap();
        assert!(
            ["trusted", "low-confidence", "not-detected"].contains(&status),
            "{f}"
        );
        assert_eq!(f["used"], status == "trusted", "{f}");
    }
    // Every job of the graph is done, and the timings name the critical path.
    let timings: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("timings.json")).unwrap()).unwrap();
    let path = timings["critical_path"].as_array().unwrap();
    // It starts at a replicate's right-hand drive (which one depends on the measured times).
    let first = path.first().and_then(|v| v.as_str()).unwrap_or_default();
    assert!(first.starts_with("data-source-s"), "{path:?}");
    steerlab()
        .args(["experiment", "status"])
        .arg(dir)
        .assert()
        .success()
        .stdout(
            contains("train")
                .and(contains("0 waiting"))
                .and(contains("FAILED").not()),
        );
}

/// The numbers of `--quick` (its Table I rows, data checksums and split counts) against the
/// golden file of the precision `auto` resolves to on this machine
/// (`quick_results.bf16-mixed.json` on CPUs with native bfloat16, `quick_results.fp32.json`
/// elsewhere): a change of any number is deliberate, and the golden file is then rewritten
/// (`STEERLAB_BLESS=1`; `STEERLAB_PRECISION=fp32` makes the fixture, and so the golden file
/// compared or rewritten, fp32 on any machine).
/// The precision the fixture ran at (`auto` resolved on this machine, or
/// `STEERLAB_PRECISION`) and the CPU vendor's golden-file suffix: libtorch's CPU kernels differ
/// between CPU vendors: PilotNet's --quick numbers agree to 5e-8 (relative) between an AMD EPYC
/// and the Intel Xeon the fp32 golden file was made on, ResNet-18's (batch-normed, on --quick's
/// tiny data) differ by up to 41 % of MSE. AMD CPUs have their own golden files (blessed on an
/// AMD EPYC); other CPUs use the Xeon's.
fn golden_key() -> (steerlab_nn::Precision, &'static str) {
    let precision = std::env::var("STEERLAB_PRECISION")
        .ok()
        .and_then(|s| s.parse::<steerlab_nn::PrecisionChoice>().ok())
        .unwrap_or_default()
        .resolve();
    let amd = std::fs::read_to_string("/proc/cpuinfo").is_ok_and(|c| c.contains("AuthenticAMD"));
    (precision, if amd { ".amd" } else { "" })
}

/// The text files a user reads of `--quick` (`findings.md`, `table.md`, `table.csv`) and every
/// model's `drive.json` are byte-identical to the manifest of SHA-256 sums blessed on this kind
/// of machine (`tests/golden/quick_outputs.{precision}{vendor}.sha256`, rewritten with
/// `STEERLAB_BLESS=1`): a refactor that changes one byte of them fails here. Where no manifest
/// exists for this machine's precision and CPU vendor the comparison is skipped, except in CI
/// (whose machine kind has one).
#[test]
fn quick_outputs_match_their_blessed_sums() {
    use sha2::Digest;
    let dir = quick();
    let mut files = vec![
        "findings.md".to_string(),
        "table.md".into(),
        "table.csv".into(),
    ];
    let runs = dir.join("runs");
    for run in std::fs::read_dir(&runs).unwrap().flatten() {
        for seed in std::fs::read_dir(run.path()).unwrap().flatten() {
            let Ok(routes) = std::fs::read_dir(seed.path().join("drive")) else {
                continue;
            };
            for route in routes.flatten() {
                let json = route.path().join("drive.json");
                if json.exists() {
                    files.push(json.strip_prefix(dir).unwrap().display().to_string());
                }
            }
        }
    }
    files.sort();
    assert!(files.len() > 3, "--quick drove no model");
    let got: String = files
        .iter()
        .map(|f| {
            let bytes = std::fs::read(dir.join(f)).unwrap();
            let sum: String = sha2::Sha256::digest(&bytes)
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect();
            format!("{sum}  {f}\n")
        })
        .collect();
    let (precision, vendor) = golden_key();
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!(
        "tests/golden/quick_outputs.{precision}{vendor}.sha256"
    ));
    if std::env::var_os("STEERLAB_BLESS").is_some() {
        std::fs::write(&golden, &got).unwrap();
    }
    let Ok(want) = std::fs::read_to_string(&golden) else {
        assert!(
            std::env::var_os("CI").is_none(),
            "no {} for this machine",
            golden.display()
        );
        eprintln!("skipped: no {}", golden.display());
        return;
    };
    let differ: Vec<&str> = got
        .lines()
        .zip(want.lines())
        .filter(|(a, b)| a != b)
        .map(|(a, _)| a)
        .collect();
    assert!(
        got == want,
        "--quick's outputs differ from {}: {differ:?}",
        golden.display()
    );
}

#[test]
fn quick_results_match_the_golden_file() {
    let got = std::fs::read_to_string(quick().join("results.json")).unwrap();
    let (precision, vendor) = golden_key();
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!(
        "tests/golden/quick_results.{precision}{vendor}.json"
    ));
    if std::env::var_os("STEERLAB_BLESS").is_some() {
        std::fs::write(&golden, &got).unwrap();
    }
    // Golden files are blessed per CPU kind; where this machine's is missing the comparison
    // is skipped, except in CI (whose machine kind has one).
    let Ok(want) = std::fs::read_to_string(&golden) else {
        assert!(
            std::env::var_os("CI").is_none(),
            "no {} for this machine",
            golden.display()
        );
        eprintln!("skipped: no {}", golden.display());
        return;
    };
    // bf16-mixed numbers depend on the CPU's bfloat16 kernels (AMX and an emulating CPU train
    // to different weights), so its golden file can only be blessed on a CPU like the one
    // that made it (an AMX Xeon), and it was made before the drive stage existed: on such a
    // CPU the drive figures (and the `[drive]` config) are left out of the comparison; the
    // fp32 golden file checks them.
    let without_drive =
        precision == steerlab_nn::Precision::Bf16Mixed && !want.contains("\"autonomy_pct\"");
    // The bf16 golden file also predates the domain-adaptation baselines: their rows and
    // `[adapt]` are left out of the comparison where it lacks them.
    let without_adapt = !want.contains("\"adapt\"");
    // ... and the trust policy of the attention stage (`[attention.trust]`; every image of
    // --quick's samples is trusted, so its shares are those of the older files).
    let without_trust = !want.contains("\"min_confidence\"");
    let strip = |t: &str| {
        let mut v: serde_json::Value = serde_json::from_str(t).unwrap();
        let o = v.as_object_mut().unwrap();
        o.remove("steerlab_version");
        if without_adapt {
            o["config"].as_object_mut().unwrap().remove("adapt");
            let paper = ["source", "source-flipped", "finetuned", "finetuned-flipped"];
            o["rows"]
                .as_array_mut()
                .unwrap()
                .retain(|r| paper.iter().any(|p| r["strategy"] == *p));
        }
        if without_trust {
            o["config"]["attention"]
                .as_object_mut()
                .unwrap()
                .remove("trust");
        }
        if without_drive {
            o["config"].as_object_mut().unwrap().remove("drive");
            for row in o["rows"].as_array_mut().unwrap() {
                for seed in row["seeds"].as_array_mut().unwrap() {
                    let seed = seed.as_object_mut().unwrap();
                    seed.remove("autonomy_pct");
                    seed.remove("interventions_per_km");
                    seed.remove("drive_routes");
                }
            }
        }
        serde_json::to_string_pretty(&v).unwrap()
    };
    let (a, b) = (strip(&got), strip(&want));
    let line = a.lines().zip(b.lines()).position(|(x, y)| x != y);
    assert!(
        a == b,
        "results.json of --quick differs from {} at line {:?}",
        golden.display(),
        line.map(|l| l + 1)
    );
}

#[test]
fn bad_seeds_and_jobs_are_refused_with_the_value() {
    for (args, needle) in [
        (vec!["--seeds", ""], "at least one seed"),
        (vec!["--seeds", "1,1"], "seed 1 is repeated"),
        (
            vec!["--seeds", "1,x"],
            "\"x\" is not a non-negative integer",
        ),
        (vec!["--seeds", "3..=1"], "empty"),
        (vec!["--jobs", "0"], "--jobs"),
    ] {
        steerlab()
            .args(["experiment", "--quick", "--out", "/nonexistent/x"])
            .args(&args)
            .assert()
            .failure()
            .stderr(contains(needle).and(contains("panicked").not()));
    }
    steerlab()
        .args([
            "experiment",
            "--quick",
            "--seeds",
            "4..=6",
            "--print-config",
        ])
        .assert()
        .success()
        .stdout(contains("seeds = [4, 5, 6]"));
    // The one-seed key of older configs still reads.
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("old.toml");
    std::fs::write(&p, "seed = 9\n").unwrap();
    steerlab()
        .args(["experiment", "--print-config"])
        .arg(&p)
        .assert()
        .success()
        .stdout(contains("seeds = [9]"));
    // Slurm without sbatch names the missing program.
    steerlab()
        .args([
            "experiment",
            "--quick",
            "--launcher",
            "slurm",
            "--device",
            "cpu",
            "--out",
        ])
        .arg(tmp.path().join("slurm"))
        .env("PATH", "/nonexistent")
        .assert()
        .failure()
        .stderr(contains("sbatch").and(contains("panicked").not()));
}

#[test]
fn fine_tuned_runs_start_from_their_pretraining() {
    let dir = quick();
    let cfg =
        std::fs::read_to_string(dir.join("runs/pilotnet-finetuned-flipped/seed-1/config.toml"))
            .unwrap();
    assert!(cfg.contains("pilotnet-source-flipped"), "{cfg}");
    let src = std::fs::read_to_string(dir.join("runs/resnet18-source-flipped/seed-1/config.toml"))
        .unwrap();
    assert!(src.contains("flip = true"), "{src}");
}

#[test]
fn eval_and_export_accept_experiment_runs() {
    let dir = quick();
    let run = dir.join("runs/pilotnet-finetuned/seed-1");
    let out = dir.join("eval-check.json");
    steerlab()
        .args(["eval", "--model"])
        .arg(&run)
        .arg("--data")
        .arg(dir.join("data/target-test.steer"))
        .arg("--out")
        .arg(&out)
        .assert()
        .success()
        .stdout(contains("frames of test: MSE"));
    let a: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let b: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("eval.json")).unwrap()).unwrap();
    // The same model and frames; `eval` runs at the default thread count, the job at
    // threads_per_job = 1, so float sums may differ in the last digits.
    let (a, b) = (
        a["mse_deg2"].as_f64().unwrap(),
        b["mse_deg2"].as_f64().unwrap(),
    );
    assert!((a - b).abs() <= 1e-6 * b.abs(), "{a} vs {b}");
    let st = dir.join("pilotnet.safetensors");
    steerlab()
        .args(["export", "--model"])
        .arg(&run)
        .args(["--format", "safetensors", "--out"])
        .arg(&st)
        .assert()
        .success()
        .stdout(contains("252219 parameters"));
    assert!(std::fs::metadata(&st).unwrap().len() > 1_000_000);
}

#[test]
fn init_from_the_other_architecture_is_refused() {
    let dir = quick();
    let out = dir.join("wrong-init");
    steerlab()
        .args([
            "-q", "train", "--arch", "resnet18", "--epochs", "1", "--device", "cpu", "--data",
        ])
        .arg(dir.join("data/seed-1/target.steer"))
        .arg("--init")
        .arg(dir.join("runs/pilotnet-source/seed-1"))
        .arg("--out")
        .arg(&out)
        .assert()
        .failure()
        .stderr(
            contains("pilotnet")
                .and(contains("resnet18"))
                .and(contains("panicked").not()),
        );
}

#[test]
fn print_config_round_trips_and_unknown_keys_are_named() {
    let out = steerlab()
        .args(["experiment", "--print-config"])
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let d = tempfile::tempdir().unwrap();
    let cfg = d.path().join("exp.toml");
    std::fs::write(&cfg, &out).unwrap();
    steerlab()
        .args(["experiment", "--print-config"])
        .arg(&cfg)
        .assert()
        .success()
        .stdout(predicate::eq(String::from_utf8(out.clone()).unwrap()));
    let text = String::from_utf8(out)
        .unwrap()
        .replacen("seed = 1", "seed = 1\nsede = 2", 1);
    std::fs::write(&cfg, text).unwrap();
    steerlab()
        .args(["experiment", "--print-config"])
        .arg(&cfg)
        .assert()
        .failure()
        .stderr(
            contains("exp.toml")
                .and(contains("sede"))
                .and(contains("line")),
        );
}

/// The baselines' and the budget's bad settings are refused before anything runs, naming the
/// key, the file's line and the value (and, for a budget larger than the target train split,
/// both numbers, before any training).
#[test]
fn bad_baseline_and_budget_settings_are_refused() {
    let d = tempfile::tempdir().unwrap();
    let cfg = d.path().join("exp.toml");
    let baselines = "pilotnet = [\"joint\", \"coral\", \"dann\", \"l2-sp\"]";
    for (from, to, needles) in [
        (
            baselines,
            "pilotnet = [\"coral\", \"mixup\"]",
            vec!["mixup", "l2-sp", "finetuned-flipped"],
        ),
        (
            baselines,
            "pilotnet = [\"adabn\"]",
            vec!["adapt.pilotnet", "PilotNet has no batch norm"],
        ),
        (
            // The default balances λ, so the printed config has no coral_lambda: add one.
            "dann_lambda = 1.0",
            "coral_lambda = -0.5\ndann_lambda = 1.0",
            vec!["adapt.coral_lambda", "-0.5"],
        ),
        (
            "dann_lambda = 1.0",
            "dann_lambda = nan",
            vec!["adapt.dann_lambda", "NaN"],
        ),
    ] {
        quick_config(&cfg, |t| {
            assert!(t.contains(from), "{t}");
            t.replacen(from, to, 1)
        });
        let mut want = contains("exp.toml").and(contains("panicked").not()).boxed();
        if to.contains("lambda") {
            // A bad value names the line of its key (`exp.toml:117: `).
            want = want
                .and(predicates::str::is_match(r"exp\.toml:\d+: ").unwrap())
                .boxed();
        }
        for n in needles {
            want = want.and(contains(n)).boxed();
        }
        steerlab()
            .args(["experiment", "--print-config"])
            .arg(&cfg)
            .assert()
            .failure()
            .stderr(want);
    }
    for (budget, needle) in [("50,x", "neither a number"), ("50,50", "repeated")] {
        steerlab()
            .args([
                "experiment",
                "--quick",
                "--print-config",
                "--budget",
                budget,
            ])
            .assert()
            .failure()
            .stderr(contains(needle));
    }
    // More labels than the target train split has: the data-budget job says so, with both
    // numbers, before any run trains.
    quick_config(&cfg, tiny);
    let out = d.path().join("exp");
    steerlab()
        .args(["-q", "experiment", "--jobs", "1", "--device", "cpu"])
        .args(["--budget", "20,5000", "--out"])
        .arg(&out)
        .arg(&cfg)
        .assert()
        .failure()
        .stderr(
            contains("5000")
                .and(contains("frames of the target train split"))
                .and(contains("panicked").not()),
        );
    assert!(!out.join("runs").exists(), "nothing trained");
}

#[test]
fn paper_dry_run_prints_sizes_and_eta() {
    steerlab()
        .args(["experiment", "--paper", "--dry-run", "--device", "cpu"])
        .assert()
        .success()
        .stdout(
            contains("45000 right-hand frames")
                .and(contains("30000 selected"))
                .and(contains("ETA")),
        );
    // The budget curve's runs are counted: --quick's budget strategy × 2 budgets × 2 seeds.
    let out = steerlab()
        .args(["experiment", "--quick", "--budget", "20,all", "--dry-run"])
        .args(["--device", "cpu"])
        .assert()
        .success()
        .get_output()
        .clone();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("pilotnet budget: 4 runs (strategies × budgets × seeds = 1 × 2 × 2)"),
        "{text}"
    );
}

#[test]
fn predict_prepared_and_raw_frames() {
    let dir = quick();
    let ds = steerlab_data::SteerDataset::open(dir.join("data/seed-1/target.steer")).unwrap();
    let png = dir.join("prepared0.png");
    steerlab_data::preprocess::yuv_planar_to_image(ds.image(0), 200, 66)
        .save(&png)
        .unwrap();
    let run = dir.join("runs/pilotnet-finetuned/seed-1");
    let out = steerlab()
        .args(["predict", "--prepared", "--model"])
        .arg(&run)
        .arg(&png)
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let line = String::from_utf8(out).unwrap();
    let (path, deg) = line.trim().split_once('\t').unwrap();
    assert!(path.ends_with("prepared0.png"));
    let deg: f64 = deg.parse().unwrap();
    assert!(deg.is_finite());
    // The same frame's prediction in predictions.csv (test split) or a plain finite value:
    // a raw 1920×1200 simulator frame goes through the run's crop and resize.
    let raw_dir = dir.join("raw");
    steerlab()
        .args([
            "-q",
            "synth",
            "--domain",
            "left-hand",
            "--frames",
            "2",
            "--out",
        ])
        .arg(&raw_dir)
        .assert()
        .success();
    steerlab()
        .args(["predict", "--json", "--model"])
        .arg(&run)
        .arg(raw_dir.join("frames/000000.jpg"))
        .assert()
        .success()
        .stdout(contains("\"steering_deg\":"));
    // A raw frame passed as --prepared is refused with its size.
    steerlab()
        .args(["predict", "--prepared", "--model"])
        .arg(&run)
        .arg(raw_dir.join("frames/000000.jpg"))
        .assert()
        .failure()
        .stderr(contains("200×66").and(contains("1920×1200")));
}

#[test]
fn eval_refuses_data_prepared_differently() {
    let dir = quick();
    let other = dir.join("crop300.steer");
    steerlab()
        .args([
            "-q",
            "synth",
            "--domain",
            "left-hand",
            "--frames",
            "40",
            "--block-s",
            "0.5",
            "--crop-top",
            "300",
            "--out",
        ])
        .arg(&other)
        .assert()
        .success();
    steerlab()
        .args(["eval", "--model"])
        .arg(dir.join("runs/pilotnet-finetuned/seed-1"))
        .arg("--data")
        .arg(&other)
        .assert()
        .failure()
        .stderr(
            contains("crop300.steer")
                .and(contains("crop_top_px: 300"))
                .and(contains("crop_top_px: 400")),
        );
    // Saliency too: a model explained on frames prepared unlike its training data.
    steerlab()
        .args(["saliency", "--model"])
        .arg(dir.join("runs/pilotnet-finetuned/seed-1"))
        .arg("--data")
        .arg(&other)
        .arg("--out")
        .arg(dir.join("crop300-saliency"))
        .assert()
        .failure()
        .stderr(contains("crop300.steer").and(contains("crop_top_px: 300")));
}

/// A safetensors file holding one F32 tensor `name` of `shape` (zeros), written by hand.
/// Copies the files of an experiment folder (not the checkpoints' temp files).
fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let (src, dst) = (e.path(), to.join(e.file_name()));
        if e.file_type().unwrap().is_dir() {
            copy_tree(&src, &dst);
        } else {
            std::fs::copy(&src, &dst).unwrap();
        }
    }
}

#[test]
fn report_of_a_partial_folder_draws_what_exists_and_lists_what_is_missing() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("exp");
    copy_tree(quick(), &dir);
    std::fs::remove_dir_all(dir.join("report")).unwrap();
    // One run gone, one run's predictions cut to the header, one metrics file damaged.
    std::fs::remove_dir_all(dir.join("runs/resnet18-finetuned-flipped/seed-1")).unwrap();
    std::fs::write(
        dir.join("runs/pilotnet-source/seed-1/predictions.csv"),
        "index,timestamp_s,truth_deg,pred_deg\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("runs/pilotnet-finetuned/seed-1/metrics.csv"),
        "epoch,train_loss_deg2,val_mse_deg2\n1,0.5,oops\n",
    )
    .unwrap();
    steerlab()
        .arg("report")
        .arg(&dir)
        .assert()
        .success()
        .stderr(
            contains("report: missing")
                .and(contains("resnet18-finetuned-flipped"))
                .and(contains(
                    "pilotnet-source/seed-1/predictions.csv: no predictions",
                ))
                .and(contains("metrics.csv: line 2: bad val_mse_deg2"))
                .and(contains("panicked").not()),
        );
    let html = std::fs::read_to_string(dir.join("report/index.html")).unwrap();
    let missing = &html[html.find(">Missing</h2>").expect("a Missing section")..];
    let missing = &missing[..missing.find("<h2>Figures").unwrap()];
    for needle in [
        "resnet18-finetuned-flipped",
        "pilotnet-source/seed-1/predictions.csv",
        "pilotnet-finetuned/seed-1/metrics.csv",
    ] {
        assert!(missing.contains(needle), "{needle}: {missing}");
    }
    // Everything else is still drawn, and every drawn figure exists.
    for f in [
        "fig5_mse.png",
        "fig6_scatter_pilotnet-finetuned.png",
        "training_pilotnet.png",
        "training_resnet18.png",
        "fig7_mean_saliency.png",
    ] {
        assert!(html.contains(f), "{f}");
        assert!(dir.join("report").join(f).is_file(), "{f}");
    }
    assert!(!html.contains("fig6_scatter_pilotnet-source.png"));

    // An experiment stopped before evaluation: only the training curves can be drawn.
    std::fs::remove_file(dir.join("results.json")).unwrap();
    std::fs::remove_dir_all(dir.join("report")).unwrap();
    steerlab()
        .arg("report")
        .arg(&dir)
        .assert()
        .success()
        .stderr(contains("results.json: not written yet"));
    let html = std::fs::read_to_string(dir.join("report/index.html")).unwrap();
    assert!(html.contains("training_pilotnet.png") && !html.contains("Table I"));

    // Nothing to report: a non-zero exit that says why.
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    steerlab()
        .arg("report")
        .arg(&empty)
        .assert()
        .failure()
        .stderr(contains("nothing to report").and(contains("results.json")));
    steerlab()
        .arg("report")
        .arg(tmp.path().join("nope"))
        .assert()
        .failure()
        .stderr(contains("nope: not an experiment folder"));
}

/// The browser CI installs (Debian's `chromium`), if any.
fn chromium() -> Option<PathBuf> {
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .find_map(|name| {
            let out = std::process::Command::new("which")
                .arg(name)
                .output()
                .ok()?;
            out.status
                .success()
                .then(|| PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()))
        })
}

/// Runs headless chromium with the flags this closed-network machine needs and a fresh
/// profile; returns stdout.
fn headless(browser: &Path, profile: &Path, args: &[String]) -> String {
    let out = std::process::Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-quic",
            "--hide-scrollbars",
            "--virtual-time-budget=15000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .output()
        .expect("chromium starts");
    assert!(
        out.status.success(),
        "chromium failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn report_renders_in_a_headless_browser() {
    let Some(browser) = chromium() else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must install chromium (.ci/run does)"
        );
        eprintln!(
            "SKIPPED report_renders_in_a_headless_browser: no chromium on this machine (apt install chromium)"
        );
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let report = tmp.path().join("report");
    copy_tree(&quick().join("report"), &report);
    // A copy of the page that, once loaded, writes each image's decoded size into the DOM.
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    let probe = html.replace(
        "</body>",
        "<script>window.addEventListener('load',()=>{const p=document.createElement('pre');p.id='probe';p.textContent=[...document.images].map(i=>'IMG '+i.getAttribute('src')+' '+i.naturalWidth+' '+i.naturalHeight+' '+i.complete).join('\\n');document.body.appendChild(p);});</script></body>",
    );
    std::fs::write(report.join("probe.html"), probe).unwrap();
    let url = |f: &str| format!("file://{}", report.join(f).display());
    let dom = headless(
        &browser,
        &tmp.path().join("profile-dom"),
        &["--dump-dom".into(), url("probe.html")],
    );
    let probe = dom
        .split("<pre id=\"probe\">")
        .nth(1)
        .and_then(|p| p.split("</pre>").next())
        .unwrap_or_else(|| panic!("no probe output: {dom}"));
    let imgs: Vec<&str> = probe.lines().collect();
    let expected = html.matches("<img ").count();
    assert!(expected >= 17, "{expected} images in the page");
    assert_eq!(imgs.len(), expected, "probe output: {dom}");
    for l in &imgs {
        let f: Vec<&str> = l.split(' ').collect();
        let (w, h): (u32, u32) = (f[2].parse().unwrap(), f[3].parse().unwrap());
        assert!(w >= 400 && h >= 200 && f[4] == "true", "not loaded: {l}");
        let png = image::image_dimensions(report.join(f[1])).unwrap();
        assert_eq!(png, (w, h), "{l}");
    }
    // A screenshot of the page as a reader sees it: not blank.
    let shot = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("report_screenshot.png");
    let _ = std::fs::remove_file(&shot);
    headless(
        &browser,
        &tmp.path().join("profile-shot"),
        &[
            format!("--screenshot={}", shot.display()),
            "--window-size=1300,2400".into(),
            url("index.html"),
        ],
    );
    let img = image::open(&shot)
        .unwrap_or_else(|e| panic!("{}: {e}", shot.display()))
        .to_rgb8();
    assert_eq!((img.width(), img.height()), (1300, 2400));
    let non_white = img
        .pixels()
        .filter(|p| p.0.iter().any(|&c| c < 200))
        .count();
    let share = non_white as f64 / (img.width() * img.height()) as f64;
    assert!(
        share > 0.05,
        "screenshot nearly blank: {share:.3} non-white"
    );
    eprintln!("report screenshot: {}", shot.display());
}

fn safetensors_with(path: &Path, name: &str, shape: &[usize]) {
    let n: usize = shape.iter().product();
    let header =
        serde_json::json!({ name: { "dtype": "F32", "shape": shape, "data_offsets": [0, 4 * n] } })
            .to_string();
    let mut bytes = (header.len() as u64).to_le_bytes().to_vec();
    bytes.extend_from_slice(header.as_bytes());
    bytes.resize(bytes.len() + 4 * n, 0);
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn damaged_checkpoints_and_misfitting_weight_files_are_named() {
    let dir = quick();
    let tmp = tempfile::tempdir().unwrap();
    let data = dir.join("data/target-test.steer");
    let train_data = dir.join("data/seed-1/target.steer");
    // A copy of a finished run whose `best` checkpoint is cut in half, then overwritten with
    // garbage: eval names the file and the problem.
    let run = tmp.path().join("run");
    std::fs::create_dir(&run).unwrap();
    for e in std::fs::read_dir(dir.join("runs/pilotnet-source/seed-1")).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() {
            std::fs::copy(e.path(), run.join(e.file_name())).unwrap();
        }
    }
    let best = run.join("best.safetensors");
    let full = std::fs::read(&best).unwrap();
    std::fs::write(&best, &full[..full.len() / 2]).unwrap();
    let eval = |run: &Path| {
        let out = steerlab()
            .args(["eval", "--model"])
            .arg(run)
            .arg("--data")
            .arg(&data)
            .output()
            .unwrap();
        assert!(!out.status.success());
        String::from_utf8(out.stderr).unwrap()
    };
    let err = eval(&run);
    assert!(
        err.contains("best.safetensors") && err.contains("truncated") && !err.contains("panicked"),
        "{err}"
    );
    let mut garbage = full.clone();
    garbage[8..40].copy_from_slice(&[b'#'; 32]);
    std::fs::write(&best, &garbage).unwrap();
    let err = eval(&run);
    assert!(
        err.contains("best.safetensors") && err.contains("not a valid safetensors file"),
        "{err}"
    );
    // `last` is intact and still usable.
    steerlab()
        .args(["eval", "--checkpoint", "last", "--model"])
        .arg(&run)
        .arg("--data")
        .arg(&data)
        .assert()
        .success();

    // --init-weights with a mis-shaped tensor, then with a missing one.
    let train = |weights: &Path, out: &str| {
        let out = steerlab()
            .args([
                "-q", "train", "--arch", "pilotnet", "--epochs", "1", "--device", "cpu",
            ])
            .arg("--data")
            .arg(&train_data)
            .arg("--init-weights")
            .arg(weights)
            .arg("--out")
            .arg(tmp.path().join(out))
            .output()
            .unwrap();
        assert!(!out.status.success());
        String::from_utf8(out.stderr).unwrap()
    };
    let bad = tmp.path().join("misshaped.safetensors");
    safetensors_with(&bad, "conv1.weight", &[24, 3, 3, 3]);
    let err = train(&bad, "a");
    assert!(
        err.contains("misshaped.safetensors")
            && err.contains("conv1.weight")
            && err.contains("[24, 3, 3, 3]")
            && err.contains("[24, 3, 5, 5]"),
        "{err}"
    );
    safetensors_with(&bad, "conv1.weight", &[24, 3, 5, 5]);
    let err = train(&bad, "b");
    assert!(
        err.contains("missing tensor") && err.contains("conv1.bias") && !err.contains("panicked"),
        "{err}"
    );
}

#[test]
fn saliency_of_dataset_samples_and_of_given_images() {
    let dir = quick();
    let tmp = tempfile::tempdir().unwrap();
    let data = dir.join("data/target-test.steer");
    let run = dir.join("runs/pilotnet-finetuned/seed-1");
    // More samples than the split: all are used, and the note says so.
    let out = tmp.path().join("ds");
    steerlab()
        .args([
            "saliency",
            "--samples",
            "100000",
            "--steps",
            "16",
            "--model",
        ])
        .arg(&run)
        .arg("--data")
        .arg(&data)
        .arg("--out")
        .arg(&out)
        .assert()
        .success()
        .stderr(contains("fewer than --samples 100000; using all"))
        .stdout(contains("completeness: mean |δ|").and(contains("shares with ROI")));
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("saliency.json")).unwrap()).unwrap();
    let ds = steerlab_data::SteerDataset::open(&data).unwrap();
    let test = ds.indices(steerlab_data::Split::Test);
    assert_eq!(rep["samples"].as_u64().unwrap() as usize, test.len());
    let (shape, map) = steerlab_nn::saliency::read_npy(&out.join("mean_map.npy")).unwrap();
    assert_eq!(shape, [66, 200]);
    assert!((map.iter().map(|&v| f64::from(v)).sum::<f64>() - 1.0).abs() < 1e-3);

    // Given prepared frames: attributions in the model-input layout, f(x), f(x′), δ.
    let png = tmp.path().join("frame.png");
    steerlab_data::preprocess::yuv_planar_to_image(ds.image(test[0]), 200, 66)
        .save(&png)
        .unwrap();
    let out = tmp.path().join("img");
    steerlab()
        .args(["saliency", "--prepared", "--steps", "300", "--model"])
        .arg(&run)
        .arg("--image")
        .arg(&png)
        .arg("--out")
        .arg(&out)
        .assert()
        .success()
        .stdout(contains("frame.png\tf(x)"));
    let (shape, attr) = steerlab_nn::saliency::read_npy(&out.join("frame.npy")).unwrap();
    assert_eq!(shape, [3, 66, 200]);
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("frame.json")).unwrap()).unwrap();
    let (fx, fb) = (
        j["f_x_deg"].as_f64().unwrap(),
        j["f_baseline_deg"].as_f64().unwrap(),
    );
    let sum: f64 = attr.iter().map(|&v| f64::from(v)).sum();
    // Completeness at 300 steps: Σ attributions ≈ f(x) − f(x′) within 1 %.
    assert!(
        (sum - (fx - fb)).abs() <= 0.01 * (fx - fb).abs().max(1e-3),
        "Σ {sum} vs {fx} − {fb}"
    );
    assert!(image::open(out.join("frame.png")).is_ok());

    // VisualBackProp is PilotNet's; a ResNet-18 gets an error, not a panic.
    steerlab()
        .args(["saliency", "--method", "visualbackprop", "--model"])
        .arg(dir.join("runs/resnet18-finetuned/seed-1"))
        .arg("--data")
        .arg(&data)
        .arg("--out")
        .arg(tmp.path().join("vbp"))
        .assert()
        .failure()
        .stderr(contains("visualbackprop").and(contains("panicked").not()));
    // A self-intersecting ROI names the problem.
    steerlab()
        .args(["saliency", "--roi", "0,1;1,0;1,1;0,0", "--model"])
        .arg(&run)
        .arg("--data")
        .arg(&data)
        .arg("--out")
        .arg(tmp.path().join("roi"))
        .assert()
        .failure()
        .stderr(contains("--roi").and(contains("panicked").not()));
}

#[test]
fn report_links_resolve_to_non_blank_figures() {
    let dir = quick();
    let html = std::fs::read_to_string(dir.join("report/index.html")).unwrap();
    let srcs: Vec<&str> = html
        .split("src=\"")
        .skip(1)
        .map(|s| s.split('"').next().unwrap())
        .collect();
    assert!(srcs.len() >= 16, "{} figures: {srcs:?}", srcs.len());
    for s in &srcs {
        let img = image::open(dir.join("report").join(s))
            .unwrap_or_else(|e| panic!("{s}: {e}"))
            .to_luma8();
        assert!(img.width() >= 400 && img.height() >= 200, "{s}");
        let n = img.len() as f64;
        let mean = img.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let var = img
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / n;
        assert!(var > 10.0, "{s} looks blank (variance {var})");
    }
    // Every plot also as SVG and as the CSV of its numbers, linked beside its PNG.
    let hrefs: Vec<&str> = html
        .split("href=\"")
        .skip(1)
        .map(|s| s.split('"').next().unwrap())
        .collect();
    let (svgs, csvs): (Vec<&str>, Vec<&str>) = hrefs
        .iter()
        .filter(|h| h.ends_with(".svg") || h.ends_with(".csv"))
        .partition(|h| h.ends_with(".svg"));
    assert!(svgs.len() >= 12 && svgs.len() == csvs.len(), "{hrefs:?}");
    for h in &svgs {
        let text = std::fs::read_to_string(dir.join("report").join(h)).unwrap();
        assert!(text.starts_with("<svg") && text.contains("<text"), "{h}");
    }
    for h in &csvs {
        let text = std::fs::read_to_string(dir.join("report").join(h)).unwrap();
        let mut lines = text.lines();
        let cols = lines.next().unwrap().split(',').count();
        assert!(cols >= 2 && lines.next().is_some(), "{h}: {text}");
    }
    for needle in [
        "Table I",
        "<b>",
        "crc32:",
        "Provenance",
        "fig2_preprocessing.png",
        "fig7_mean_saliency.png",
        "Strategies (Fig. 1)",
        "finetuned-flipped",
        // The machine, from each run's provenance.json.
        "Torch threads",
        // Every job's time, the critical path marked.
        "<h2>Timings</h2>",
        "train-resnet18-source-s1",
        "●",
        " UTC</td>",
    ] {
        assert!(html.contains(needle), "{needle}");
    }
    assert!(!html.contains(">Missing</h2>"), "{html}");
    // One sentence per research question and architecture, each with its interval, offline
    // (test blocks) and in closed loop (routes); and per architecture, whether the better
    // offline strategy also drives better.
    let findings = std::fs::read_to_string(dir.join("findings.md")).unwrap();
    let lines: Vec<&str> = findings.lines().filter(|l| l.starts_with("- ")).collect();
    // PilotNet: the paper's 3 questions, 6 of its baselines (coral and dann against mirroring
    // and against source, l2-sp and joint against finetuned) and the budget question;
    // ResNet-18: 3 and 2 of AdaBN; one offline-vs-driving and one closed-loop finding each.
    assert_eq!(lines.len(), 3 + 6 + 1 + 3 + 2 + 2 + 2, "{findings}");
    assert!(findings.contains("unadjusted, 95 % each") && findings.contains("fewer than 20"));
    let (budget, lines): (Vec<&str>, Vec<&str>) = lines
        .into_iter()
        .partition(|l| l.starts_with("- (Beyond the paper, named before the results)"));
    assert_eq!(budget.len(), 1, "{findings}");
    assert!(
        budget[0].contains("finetuned-flipped") && budget[0].contains("N = 20"),
        "{findings}"
    );
    let (offline_vs_driving, questions): (Vec<&str>, Vec<&str>) = lines
        .into_iter()
        .partition(|l| l.starts_with("- Does the better offline strategy also drive better?"));
    assert_eq!(offline_vs_driving.len(), 2, "{findings}");
    let (closed_loop, questions): (Vec<&str>, Vec<&str>) = questions.into_iter().partition(|l| {
        l.starts_with("- (Beyond the paper) How often does each strategy need an intervention")
    });
    assert_eq!(closed_loop.len(), 2, "{findings}");
    assert!(
        closed_loop
            .iter()
            .all(|l| l.contains("over 2 replicates and 2 routes (route-cluster sums")),
        "{findings}"
    );
    assert!(
        questions.iter().all(|l| l.contains("95 % interval [")
            && l.contains("over 2 seeds and 5 test blocks")
            && l.contains("the route as the test unit")
            && l.contains("over 2 seeds and 2 routes")),
        "{findings}"
    );
    assert!(
        offline_vs_driving.iter().all(|l| l
            .contains("within replicates (the fine-tuned strategies only")
            && l.contains("stratified permutation test, strata = replicates")),
        "{findings}"
    );
    for f in [
        "drive_offset_pilotnet.png",
        "drive_mse_autonomy_resnet18.png",
        "drive_routes_pilotnet-finetuned-flipped.png",
        "drive_map_pilotnet.png",
        "drive_intervals_resnet18.png",
    ] {
        assert!(html.contains(f), "{f}");
    }
    assert!(html.contains("Research questions"));
    // `steerlab report` regenerates it; a corrupted results.json names file, line and column.
    let copy = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(dir.join("results.json")).unwrap();
    std::fs::write(copy.path().join("results.json"), text.replacen(':', "", 1)).unwrap();
    steerlab()
        .arg("report")
        .arg(copy.path())
        .assert()
        .failure()
        .stderr(contains("results.json: line 2, column").and(contains("panicked").not()));
}

/// Determinism and resumption of the whole study under the scheduler: the [`small`] study run
/// with `--jobs 2` in a fresh folder, its scheduler killed with SIGKILL at seeded random
/// moments of four phases (data, pretraining, fine-tuning, evaluation) and restarted each time
/// (its job processes die with it), ends with a `results.json` (and tables and findings)
/// identical to the uninterrupted `--jobs 1` one, so the number of jobs at once does not
/// change a byte; no restart redoes a job that was done when it was killed. A changed setting
/// then redoes exactly the jobs it affects.
#[test]
fn a_killed_study_resumes_to_the_same_bytes_at_two_jobs() {
    use std::os::unix::process::ExitStatusExt;
    use std::time::{Duration, Instant};
    let expected = std::fs::read_to_string(small().join("results.json")).unwrap();
    let dir = steerlab_data::test_util::fixture_dir(
        Path::new(env!("CARGO_TARGET_TMPDIR")),
        "small-killed",
    );
    let small_cfg = small().with_extension("toml");
    let done_jobs = || -> Vec<String> {
        std::fs::read_dir(dir.join("jobs/done"))
            .map(|d| {
                d.flatten()
                    .filter_map(|e| {
                        let n = e.file_name().to_string_lossy().into_owned();
                        n.strip_suffix(".json").map(str::to_string)
                    })
                    .collect()
            })
            .unwrap_or_default()
    };
    // Stop when this file appears, after a seeded delay of up to 400 ms: with SIGKILL, but the
    // second time with a terminal's Ctrl-C (SIGINT to the whole process group: the jobs, in
    // groups of their own, get one copy, forwarded) and the third with SIGTERM to the
    // scheduler alone (forwarded to the jobs), which must exit 130 and 143.
    let phases = [
        "data/seed-1/source.steer",
        "runs/pilotnet-source-flipped/seed-1/config.toml",
        "runs/pilotnet-finetuned/seed-1/config.toml",
        "runs/pilotnet-finetuned-flipped/seed-1/predictions.csv",
    ];
    let mut seed = 0x1234_5678_9abc_def0u64;
    let mut kills = 0;
    let mut stops = 0;
    let signals = [None, Some(("INT", 130)), Some(("TERM", 143)), None];
    let t0 = Instant::now();
    for (i, phase) in phases.iter().chain([&""]).enumerate() {
        let done = done_jobs();
        let log = dir.with_extension(format!("{i}.log"));
        // In libtorch's deterministic mode, passed on to the job processes: on the CPU it
        // changes no byte of the results (checked below against the fixture's plain run).
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_steerlab"));
        // A process group of its own, as a shell gives a command, for the Ctrl-C.
        std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        let mut child = cmd
            .args([
                "-v",
                "--deterministic",
                "experiment",
                "--jobs",
                "2",
                "--device",
                "cpu",
                "--out",
            ])
            .arg(&dir)
            .arg(&small_cfg)
            .env_remove("STEERLAB_THREADS")
            .stdout(std::process::Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        if !phase.is_empty() {
            // This run's scheduler is up (its signal handlers too) and the phase is reached:
            // an earlier run may have reached it already.
            let pid = format!("\"pid\": {}", child.id());
            let up = || {
                std::fs::read_to_string(dir.join("jobs/scheduler.json"))
                    .is_ok_and(|t| t.contains(&pid))
            };
            while !(up() && dir.join(phase).exists()) && child.try_wait().unwrap().is_none() {
                assert!(
                    t0.elapsed() < Duration::from_secs(900),
                    "stuck before {phase}"
                );
                std::thread::sleep(Duration::from_millis(2));
            }
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            std::thread::sleep(Duration::from_millis((seed >> 33) % 400));
            match signals[i] {
                Some((sig, _)) => {
                    let pid = child.id().to_string();
                    let target = if sig == "INT" { format!("-{pid}") } else { pid };
                    let st = std::process::Command::new("kill")
                        .args([&format!("-{sig}"), "--", &target])
                        .status()
                        .unwrap();
                    assert!(st.success());
                }
                None => {
                    let _ = child.kill();
                }
            }
        }
        let status = child.wait().unwrap();
        let err = std::fs::read_to_string(&log).unwrap();
        assert!(!err.contains("panicked"), "{err}");
        for n in &done {
            assert!(
                !err.contains(&format!("done {n} (")),
                "restart {i} redid the finished {n}: {err}"
            );
        }
        if status.signal() == Some(9) {
            kills += 1;
        } else if let Some(Some((sig, code))) = signals.get(i)
            && !status.success()
        {
            assert_eq!(status.code(), Some(*code), "run {i}, SIG{sig}: {err}");
            assert!(err.contains("interrupted"), "run {i}, SIG{sig}: {err}");
            stops += 1;
        } else {
            assert!(status.success(), "run {i}: {status:?} {err}");
        }
    }
    assert!(
        kills + stops >= 3,
        "only {kills} kills and {stops} signals landed before the run ended"
    );
    let logs = std::fs::read_dir(dir.join("jobs/logs")).unwrap();
    for l in logs.flatten() {
        let text = std::fs::read_to_string(l.path()).unwrap();
        assert!(!text.contains("panicked"), "{}: {text}", l.path().display());
    }
    for run in ["pilotnet-source", "pilotnet-finetuned-flipped"] {
        let p = dir.join(format!("runs/{run}/seed-1/provenance.json"));
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(
            text.contains("\"deterministic\": true"),
            "{}: {text}",
            p.display()
        );
    }
    let got = std::fs::read_to_string(dir.join("results.json")).unwrap();
    assert!(
        got == expected,
        "results.json differs from the uninterrupted run's"
    );
    // `--jobs 2` (two job processes) writes the same tables and findings as the fixture's
    // `--jobs 1` (in this process).
    for f in ["table.md", "table.csv", "findings.md"] {
        assert_eq!(
            std::fs::read_to_string(dir.join(f)).unwrap(),
            std::fs::read_to_string(small().join(f)).unwrap(),
            "{f}"
        );
    }
    eprintln!(
        "{kills} kills and {stops} signals survived; {:.0} s",
        t0.elapsed().as_secs_f64()
    );
    // A rerun skips every job; a changed fine-tuning learning rate redoes exactly the
    // PilotNet jobs of the fine-tuning stage (finetuned, finetuned-flipped, l2-sp) and the
    // report.
    let cfg = dir.with_extension("changed.toml");
    quick_config(&cfg, |t| {
        small_toml(t).replacen(
            "[finetune.pilotnet]\nlr = 0.0001",
            "[finetune.pilotnet]\nlr = 0.0002",
            1,
        )
    });
    let out = steerlab()
        .args([
            "-v",
            "experiment",
            "--jobs",
            "2",
            "--device",
            "cpu",
            "--out",
        ])
        .arg(&dir)
        .arg(&cfg)
        .assert()
        .success()
        .get_output()
        .stderr
        .clone();
    let err = String::from_utf8_lossy(&out);
    let redone: Vec<&str> = err
        .lines()
        .filter_map(|l| l.strip_prefix("done "))
        .map(|l| l.split(' ').next().unwrap())
        .collect();
    assert!(!redone.is_empty(), "{err}");
    for id in &redone {
        assert!(
            id.contains("pilotnet-finetuned") || id.contains("pilotnet-l2-sp") || *id == "report",
            "{id} redone: {err}"
        );
    }
    // train, eval, saliency and drive of 3 strategies × 1 seed, and the report.
    assert_eq!(redone.len(), 3 * 4 + 1, "{redone:?}");
    let _ = std::fs::remove_dir_all(&dir);
    for i in 0..phases.len() + 1 {
        let _ = std::fs::remove_file(dir.with_extension(format!("{i}.log")));
    }
}

/// `--print-config` of `--quick`, edited by `edit`, written to `path`.
fn quick_config(path: &Path, edit: impl Fn(String) -> String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_steerlab"))
        .args(["experiment", "--quick", "--print-config"])
        .output()
        .unwrap();
    std::fs::write(path, edit(String::from_utf8(out.stdout).unwrap())).unwrap();
}

/// `--quick` with one replicate and PilotNet only, of the baselines only the two with the most
/// state to resume (DANN's domain classifier, L2-SP's anchors), no budget curve: the study of
/// [`small`].
fn small_toml(toml: String) -> String {
    let baselines = "pilotnet = [\"joint\", \"coral\", \"dann\", \"l2-sp\"]";
    assert!(toml.contains(baselines), "{toml}");
    assert!(toml.contains("replicates = 2\n"), "{toml}");
    toml.replacen("replicates = 2\n", "replicates = 1\n", 1)
        .replacen(
            "archs = [\"pilotnet\", \"resnet18\"]",
            "archs = [\"pilotnet\"]",
            1,
        )
        .replacen(baselines, "pilotnet = [\"dann\", \"l2-sp\"]", 1)
        .replacen("sizes = [20, 60]", "sizes = []", 1)
}

/// A one-seed PilotNet-only `--quick` without saliency: the smallest real study.
fn tiny(toml: String) -> String {
    small_toml(toml).replacen("[attention]\nsamples = 6", "[attention]\nsamples = 0", 1)
}

/// A second experiment on a folder whose jobs are running is refused, naming the job.
#[test]
fn a_second_experiment_on_a_busy_folder_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("tiny.toml");
    quick_config(&cfg, tiny);
    let dir = tmp.path().join("exp");
    let mut first = std::process::Command::new(env!("CARGO_BIN_EXE_steerlab"))
        .args([
            "-q",
            "experiment",
            "--jobs",
            "2",
            "--device",
            "cpu",
            "--out",
        ])
        .arg(&dir)
        .arg(&cfg)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t = std::time::Instant::now();
    while !dir.join("jobs/started/data-source-s1.json").exists() {
        assert!(
            t.elapsed().as_secs() < 60,
            "the first experiment never started"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let second = steerlab()
        .args([
            "-q",
            "experiment",
            "--jobs",
            "2",
            "--device",
            "cpu",
            "--out",
        ])
        .arg(&dir)
        .arg(&cfg)
        .assert()
        .failure()
        .get_output()
        .stderr
        .clone();
    let err = String::from_utf8_lossy(&second);
    let _ = first.kill();
    let _ = first.wait();
    assert!(
        err.contains("is running") && (err.contains("job ") || err.contains("experiment (pid")),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

/// The same jobs on a real one-node Slurm cluster (`scripts/slurm-cluster.sh`, Debian's
/// slurm-wlm and munge, as root): `--launcher slurm` writes the same `results.json` as the
/// local [`small`] study; a job that fails is named with its log, and the same command run again
/// resumes. Skipped without `sbatch`, unless `STEERLAB_REQUIRE_SLURM=1` (CI) makes that a
/// failure.
#[test]
fn slurm_runs_the_same_jobs_to_the_same_bytes() {
    let have = std::process::Command::new("sh")
        .args(["-c", "command -v sbatch slurmctld slurmd munged"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !have {
        assert!(
            std::env::var_os("STEERLAB_REQUIRE_SLURM").is_none(),
            "STEERLAB_REQUIRE_SLURM is set but Slurm (sbatch, slurmctld, slurmd, munged) is not installed"
        );
        eprintln!("skipped: Slurm is not installed (apt-get install slurm-wlm munge)");
        return;
    }
    let expected = std::fs::read_to_string(small().join("results.json")).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let state = tmp.path().join("slurm");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/slurm-cluster.sh");
    struct Cluster<'a>(&'a Path, &'a Path);
    impl Drop for Cluster<'_> {
        fn drop(&mut self) {
            let _ = std::process::Command::new(self.0)
                .arg("stop")
                .arg(self.1)
                .status();
        }
    }
    let ok = std::process::Command::new(&script)
        .arg("start")
        .arg(&state)
        .status()
        .unwrap()
        .success();
    assert!(ok, "the one-node cluster did not start");
    let _cluster = Cluster(&script, &state);
    let conf = state.join("slurm.conf");
    let dir = tmp.path().join("exp");
    steerlab()
        .args([
            "-q",
            "experiment",
            "--launcher",
            "slurm",
            "--device",
            "cpu",
            "--out",
        ])
        .arg(&dir)
        .arg(small().with_extension("toml"))
        .env("SLURM_CONF", &conf)
        .timeout(std::time::Duration::from_secs(900))
        .assert()
        .success();
    assert!(std::fs::read_to_string(dir.join("results.json")).unwrap() == expected);
    steerlab()
        .args(["experiment", "status"])
        .arg(&dir)
        .assert()
        .success()
        .stdout(contains("0 failed").and(contains("0 waiting")));

    // A failing job: the user's source file does not exist yet. (Pretraining for 40 epochs,
    // so that the resubmission's run can be signalled mid-training.)
    let source = tmp.path().join("source.steer");
    let cfg = tmp.path().join("tiny.toml");
    quick_config(&cfg, |t| {
        tiny(t)
            .replacen(
                "[source]\n",
                &format!("[source]\nsteer = {:?}\n", source.display().to_string()),
                1,
            )
            .replacen(
                "[pretrain.pilotnet]\nlr = 0.0001\nl2 = 0.001\nbatch = 32\nepochs = 1",
                "[pretrain.pilotnet]\nlr = 0.0001\nl2 = 0.001\nbatch = 32\nepochs = 40",
                1,
            )
    });
    let failing = tmp.path().join("failing");
    let run = || {
        steerlab()
            .args([
                "-q",
                "experiment",
                "--launcher",
                "slurm",
                "--device",
                "cpu",
                "--out",
            ])
            .arg(&failing)
            .arg(&cfg)
            .env("SLURM_CONF", &conf)
            .timeout(std::time::Duration::from_secs(600))
            .assert()
    };
    let out = run().failure().get_output().stderr.clone();
    let err = String::from_utf8_lossy(&out);
    assert!(
        err.contains("job data-source")
            && err.contains("source.steer")
            && err.contains("jobs/logs/data-source")
            && err.contains("again"),
        "{err}"
    );
    std::fs::copy(small().join("data/seed-1/source.steer"), &source).unwrap();
    signalled_slurm_job_requeues(&failing, &cfg, &conf);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(failing.join("results.json")).unwrap())
            .unwrap();
    // The paper's four and the small study's two baselines.
    assert_eq!(r["rows"].as_array().unwrap().len(), 6);
}

/// Releases the requeued Slurm job `sid` at once (`scontrol update StartTime=now`). The job's
/// log says "requeueing" before Slurm has it pending again, and the update is refused ("Job is
/// no longer pending execution") while the job is still completing: it is retried until Slurm
/// takes it, or the job runs again of itself.
fn release_requeued(sid: &str, conf: &Path) {
    use std::time::{Duration, Instant};
    let t = Instant::now();
    loop {
        let out = std::process::Command::new("scontrol")
            .args(["update", &format!("JobId={sid}"), "StartTime=now"])
            .env("SLURM_CONF", conf)
            .output()
            .unwrap();
        if out.status.success() {
            return;
        }
        let state = std::process::Command::new("squeue")
            .args(["-h", "-j", sid, "-o", "%T"])
            .env("SLURM_CONF", conf)
            .output()
            .unwrap();
        let state = String::from_utf8_lossy(&state.stdout).trim().to_string();
        if state == "RUNNING" {
            return;
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "scontrol update JobId={sid} StartTime=now: {out:?} (state {state:?})"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// Runs the study `cfg` in `dir` on the Slurm cluster of `conf` and, once its PilotNet
/// pretraining has written two epochs, sends that running job SIGTERM as Slurm does before a
/// time limit (`scancel --signal=TERM --batch`): the job checkpoints, stops and requeues
/// itself; released at once (Slurm holds a requeued job back for 120 s), it resumes from its
/// checkpoint, and the study, whose later jobs depend on it (`afterok`), completes.
fn signalled_slurm_job_requeues(dir: &Path, cfg: &Path, conf: &Path) {
    use std::time::{Duration, Instant};
    let slurm = |program: &str, args: &[&str]| {
        let out = std::process::Command::new(program)
            .args(args)
            .env("SLURM_CONF", conf)
            .output()
            .unwrap();
        assert!(out.status.success(), "{program} {args:?}: {out:?}");
    };
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_steerlab"))
        .args([
            "-q",
            "experiment",
            "--launcher",
            "slurm",
            "--device",
            "cpu",
            "--out",
        ])
        .arg(dir)
        .arg(cfg)
        .env("SLURM_CONF", conf)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let job = "train-pilotnet-source-s1";
    let metrics = dir.join("runs/pilotnet-source/seed-1/metrics.csv");
    let log = dir.join(format!("jobs/logs/{job}.log"));
    let read = |p: &Path| std::fs::read_to_string(p).unwrap_or_default();
    let wait_for = |what: &str, ok: &dyn Fn() -> bool| {
        let t = Instant::now();
        while !ok() {
            assert!(
                t.elapsed() < Duration::from_secs(300),
                "waiting for {what}: {}",
                read(&log)
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    wait_for("two epochs", &|| read(&metrics).lines().count() >= 3);
    let sub: serde_json::Value =
        serde_json::from_str(&read(&dir.join("jobs/slurm/submitted.json"))).unwrap();
    let sid = sub["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|j| j["id"] == job)
        .unwrap()["slurm_id"]
        .as_str()
        .unwrap()
        .to_string();
    slurm("scancel", &["--signal=TERM", "--batch", &sid]);
    wait_for("the requeue", &|| {
        read(&log).contains("requeueing Slurm job")
    });
    let stopped_at = read(&metrics).lines().count() - 1;
    assert!(
        stopped_at < 40,
        "the job finished before the signal: {}",
        read(&log)
    );
    release_requeued(&sid, conf);
    let status = child.wait().unwrap();
    let text = read(&log);
    assert!(status.success(), "{status:?}: {text}");
    assert!(text.contains("interrupted during"), "{text}");
    assert_eq!(read(&metrics).lines().count(), 41, "{text}");
    eprintln!("Slurm job {sid} stopped by SIGTERM after epoch {stopped_at}, requeued, resumed");
}

/// `--suite shift` on a finished study reuses its trained models (no training job reruns)
/// and adds the side × look ablation: the four worlds' routes, every chosen model evaluated
/// and driven in each, Table A, its findings and the 2 × 2 figure.
#[test]
fn the_shift_suite_reuses_the_models_and_adds_table_a() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("exp");
    copy_tree(small(), &dir);
    let toml = std::fs::read_to_string(small().with_extension("toml")).unwrap()
        + "\n[ablation.routes]\nroad_seeds = [2001, 2002]\nseconds = 3.0\n";
    let cfg = tmp.path().join("shift.toml");
    std::fs::write(&cfg, toml).unwrap();
    let best = dir.join("runs/pilotnet-source/seed-1/best.safetensors");
    let trained = std::fs::metadata(&best).unwrap().modified().unwrap();
    in_process_study(&dir, &cfg, &["--suite", "shift"]);
    assert_eq!(
        std::fs::metadata(&best).unwrap().modified().unwrap(),
        trained,
        "the trained models are reused"
    );
    let table = std::fs::read_to_string(dir.join("table_shift.md")).unwrap();
    for w in [
        "right-hand · us",
        "left-hand · us",
        "left-hand · au",
        "right-hand · au",
    ] {
        assert!(table.contains(w), "{table}");
    }
    for s in ["source", "source-flipped", "finetuned-flipped"] {
        assert!(table.contains(&format!("| PilotNet | {s} |")), "{table}");
    }
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    let shift = results["shift"].as_array().unwrap();
    assert_eq!(shift.len(), 3 * 4, "3 strategies × 4 worlds");
    let counts: Vec<u64> = shift
        .iter()
        .map(|r| r["seeds"][0]["count"].as_u64().unwrap())
        .collect();
    assert!(
        counts[0] > 0 && counts.iter().all(|&c| c == counts[0]),
        "{counts:?}"
    );
    assert!(
        shift
            .iter()
            .all(|r| r["seeds"][0]["autonomy_pct"].is_number())
    );
    let data = results["shift_data"].as_array().unwrap();
    assert_eq!(data[1]["data"]["path"], "data/shift/left-us.steer");
    let drive: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            dir.join("runs/pilotnet-source/seed-1/shift/left-us/drive/route-1001/drive.json"),
        )
        .unwrap(),
    )
    .unwrap();
    assert_eq!(drive["domain"], "left-hand");
    assert_eq!(drive["look"], "us");
    assert_eq!(drive["shared_world"], true);
    let findings = std::fs::read_to_string(dir.join("findings.md")).unwrap();
    assert_eq!(
        findings.matches("(Side × look ablation)").count(),
        4,
        "{findings}"
    );
    assert!(
        findings.contains("one seed: training randomness not counted"),
        "{findings}"
    );
    let fig = image::open(dir.join("report/shift_pilotnet.png")).unwrap();
    assert_eq!((fig.width(), fig.height()), (1200, 800));
    let page = std::fs::read_to_string(dir.join("report/index.html")).unwrap();
    assert!(page.contains("Table A"), "the report shows Table A");
    // Without the ablation again, its table and figure do not outlive it.
    in_process_study(&dir, &small().with_extension("toml"), &[]);
    assert!(!dir.join("table_shift.md").exists());
    assert!(!dir.join("report/shift_pilotnet.png").exists());
    let results = std::fs::read_to_string(dir.join("results.json")).unwrap();
    assert!(!results.contains("\"shift\""), "{results}");
}

/// A `coral` run of the quick study: λ = source MSE / CORAL term of the calibration run's last
/// epoch, and the run's checkpoint is that of the run at that λ.
fn check_coral_lambda(run: &Path) {
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("coral_lambda.json")).unwrap())
            .unwrap();
    let cal = &c["calibration"];
    assert_eq!(cal["lambda"].as_f64(), Some(1.0), "{c}");
    let chosen = c["chosen"].as_f64().unwrap();
    let ratio = cal["task_loss"].as_f64().unwrap() / cal["coral_loss"].as_f64().unwrap();
    assert_eq!(chosen, ratio, "{c}");
    assert_eq!(c["result"]["lambda"].as_f64(), Some(chosen), "{c}");
    assert_eq!(
        std::fs::read(run.join("best.safetensors")).unwrap(),
        std::fs::read(run.join(format!("lambda-{chosen:e}/best.safetensors"))).unwrap()
    );
    assert!(run.join("lambda-calibration/align.csv").is_file());
}

/// `experiment run-job DIR -` (what the local scheduler starts for `--jobs N > 1`): runs each job id
/// read from stdin in turn, the job's output in its own log, answers `done ID ok|failed` on
/// stdout, and exits 0 at the end of its input; a bad id fails that job, not the worker.
#[test]
fn a_worker_runs_the_jobs_it_is_sent_and_answers_each() {
    use std::io::Write;
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    std::fs::create_dir_all(dir.join("jobs")).unwrap();
    std::fs::copy(
        small().join("jobs/config.toml"),
        dir.join("jobs/config.toml"),
    )
    .unwrap();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_steerlab"))
        .args(["experiment", "run-job"])
        .arg(dir)
        .arg("-")
        .args(["--device", "cpu"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    writeln!(child.stdin.take().unwrap(), "data-source-s1\nno-such-job\n").unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&out.stdout),
        "done data-source-s1 ok\ndone no-such-job failed\n"
    );
    assert!(dir.join("jobs/done/data-source-s1.json").is_file());
    assert_eq!(
        std::fs::read(dir.join("data/seed-1/source.steer")).unwrap(),
        std::fs::read(small().join("data/seed-1/source.steer")).unwrap(),
        "the same data as the job run by itself"
    );
    let log = std::fs::read_to_string(dir.join("jobs/logs/no-such-job.log")).unwrap();
    assert!(log.contains("no-such-job"), "{log}");
    // Nothing of a job's output reaches the worker's own streams.
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
