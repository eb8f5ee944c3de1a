//! Pins every validation message and the order in which the rules are checked: a listing of
//! the error (or `ok`) of each single bad value, written in full (file, line, key, value,
//! reason), and for every pair of them the one reported first. The listing was generated from
//! the code before validation was split per section (`testdata/validation.txt`); regenerate it
//! only for an intended change of a message: `STEERLAB_BLESS=1 cargo test -p steerlab-study
//! golden`.

use std::fmt::Write as _;
use std::path::Path;

use crate::config::{ExperimentConfig, parse_budget, parse_seeds};
use crate::error::StudyError;

/// The study's own keys and its sections broken once each (and a few accepted values), as TOML
/// with dotted keys.
const STUDY: &[&str] = &[
    "seeds = []",
    "seeds = [1, 1]",
    "seed = 3",
    "replicates = 0",
    "replicates = 1001",
    "replicates = 4",
    "replicates = { pilotnet = 2 }",
    "replicates = { pilotnet = 2, resnet18 = 3 }",
    "replicates = { vgg = 2 }",
    "replicates = 3\nseeds = [1, 2]",
    "replicates = 2\ntarget.sim_seed = 1001",
    "replicates = 2\nsource.sim_seed = 1000002",
    "vary = \"world\"",
    "vary = \"sometimes\"",
    "vary = \"world\"\ntarget.sim_seed = 2",
    "bogus = 1",
    "threads_per_job = 0",
    "threads_per_job = 1025",
    "drive.km_per_route = 0.0",
    "drive.km_per_route = nan",
    "drive.km_per_route = 100.5",
    "drive.primary.pilotnet_km_per_route = 0.0",
    "drive.primary.resnet18_km_per_route = inf",
    "drive.fps = 0.0",
    "drive.fps = inf",
    "drive.routes = [1, 1]",
    "drive.routes = []",
    "budget.sizes = [1]",
    "budget.sizes = [5, 5]",
    "budget.sizes = [\"all\", \"all\"]",
    "budget.strategies = [\"source\"]",
    "budget.strategies = [\"coral\"]",
    "budget.sizes = [5]\nbudget.compare = [\"joint\", \"source\"]",
    "adapt.pilotnet = [\"source\"]",
    "adapt.pilotnet = [\"joint\", \"joint\"]",
    "adapt.pilotnet = [\"adabn\"]",
    "adapt.resnet18 = [\"finetuned\"]",
    "adapt.coral_lambda = -1.0",
    "adapt.dann_lambda = inf",
    "adapt.l2_sp_alpha = nan",
    "adapt.l2_sp_alphas = []",
    "adapt.l2_sp_alphas = [0.0]",
    "adapt.l2_sp_alphas = [1e-3, 1e-3]",
    "adapt.dann_hidden = 0",
    "adapt.dann_hidden = 65537",
    "adapt.joint_target_share = 1.0",
    "adapt.joint_target_share = 0.0",
    "ablation.strategies = [\"source\", \"source\"]",
    "ablation.strategies = [\"coral\"]",
    "ablation.strategies = [\"source\"]\nsource.steer = \"us.steer\"",
    "ablation.strategies = [\"source\"]\ntarget.steer = \"au.steer\"",
    "ablation.strategies = [\"source\"]\nablation.routes = { road_seeds = [], seconds = 20.0 }",
    "ablation.strategies = [\"source\"]\nablation.routes = { road_seeds = [4, 4], seconds = 20.0 }",
    "ablation.strategies = [\"source\"]\nablation.routes = { road_seeds = [4], seconds = 0.01 }",
    "ablation.strategies = [\"source\"]\nablation.routes = { road_seeds = [4], seconds = 40000.0 }",
    "findings.primary = []",
    "findings.primary = [{ compared = \"adabn\", baseline = \"source\" }]",
    "findings.primary = [{ compared = \"source\", baseline = \"source\" }]",
    "findings.primary = [{ compared = \"source\", baseline = \"finetuned\", arch = \"resnet18\" }]\narchs = [\"pilotnet\"]",
    "archs = []",
    "archs = [\"pilotnet\"]",
    "eval_batch = 0",
    "attention.saliency.steps = 100000",
    "attention.saliency.blur_sigma_px = 0.0",
    "attention.lanes.hough_votes = 0",
    "attention.trust.min_confidence = 1.5",
    "attention.trust.min_frames = 0",
];

/// A side's keys broken once each (`{s}`: `source` or `target`).
const SIDE: &[&str] = &[
    "{s}.frames = 1",
    "{s}.steer = \"x.steer\"\n{s}.frames = 1",
    "{s}.fps = 0.0",
    "{s}.fps = 1000.5",
    "{s}.fps = nan",
    "{s}.select = 0",
    "{s}.select = 100000",
    "{s}.conditions.wet = 1.5",
    "{s}.recovery.share = 0.3",
    "{s}.recovery.share = 0.3\n{s}.steer = \"x.steer\"",
    "{s}.recovery.share = 0.3\n{s}.recovery.max_yaw_deg = 20.0",
    "{s}.test_routes = { road_seeds = [1], seconds = 20.0 }",
    "{s}.test_routes = { road_seeds = [], seconds = 20.0 }\n{s}.split = [0.85, 0.15, 0.0]",
    "{s}.test_routes = { road_seeds = [2, 2], seconds = 20.0 }\n{s}.split = [0.85, 0.15, 0.0]",
    "{s}.test_routes = { road_seeds = [2], seconds = 0.01 }\n{s}.split = [0.85, 0.15, 0.0]",
    "{s}.test_routes = { road_seeds = [2], seconds = 20.0 }\n{s}.split = [0.85, 0.15, nan]",
    "{s}.min_gap_s = -1.0",
    "{s}.min_gap_s = inf",
    "{s}.split = [0.5, 0.5, 0.5]",
    "{s}.block_s = 0.0",
    "{s}.block_s = nan\n{s}.split = [0.5, 0.5, 0.5]",
];

/// A training stage's table for one architecture, each with one bad value.
const HYPER: &[&str] = &[
    "{ lr = 0.0, l2 = 0.0, batch = 4, epochs = 1 }",
    "{ lr = nan, l2 = 0.0, batch = 4, epochs = 1 }",
    "{ lr = 1.0, l2 = -1.0, batch = 4, epochs = 1 }",
    "{ lr = 1.0, l2 = 0.0, batch = 0, epochs = 1 }",
    "{ lr = 1.0, l2 = 0.0, batch = 4, epochs = 0 }",
];

/// Every rule of validation broken once (and a few accepted values).
fn problems() -> Vec<String> {
    let mut p: Vec<String> = STUDY.iter().map(|t| t.to_string()).collect();
    for s in ["source", "target"] {
        p.extend(SIDE.iter().map(|t| t.replace("{s}", s)));
    }
    let good = "{ lr = 1.0, l2 = 0.0, batch = 4, epochs = 1 }";
    for stage in ["pretrain", "finetune"] {
        for (arch, other) in [("pilotnet", "resnet18"), ("resnet18", "pilotnet")] {
            for bad in HYPER {
                p.push(format!("{stage}.{arch} = {bad}\n{stage}.{other} = {good}"));
            }
        }
    }
    p
}

/// The error of `text` as `steerlab experiment` prints it, or `ok`.
fn outcome(text: &str) -> String {
    match ExperimentConfig::parse(text, Path::new("exp.toml")) {
        Ok(_) => "ok".into(),
        Err(e) => e.to_string(),
    }
}

/// The key, value and reason of `text`'s validation error (`None`: it parses and validates, or
/// it is not valid TOML).
fn invalid(text: &str) -> Option<String> {
    match ExperimentConfig::parse(text, Path::new("exp.toml")) {
        Err(StudyError::Invalid { error, .. }) => Some(error.to_string()),
        _ => None,
    }
}

fn listing() -> String {
    let p = problems();
    let mut out = String::new();
    for (i, t) in p.iter().enumerate() {
        writeln!(out, "# {i}: {t:?}\n{}", outcome(t)).unwrap();
    }
    // Written over several lines of a table, the line of the key is named.
    for t in [
        "seed = 3\n[pretrain.pilotnet]\nlr = -1.0\nl2 = 0.0\nbatch = 4\nepochs = 1\n[pretrain.resnet18]\nlr = 1.0\nl2 = 0.0\nbatch = 4\nepochs = 1\n",
        "[source]\nsplit = [0.5, 0.5, 0.5]\n",
        "[target]\nselect = 100\n[target.recovery]\nshare = 0.3\n",
        "[ablation]\nstrategies = [\"source\"]\n[ablation.routes]\nroad_seeds = [1]\nseconds = 0.01\n",
        "[attention.trust]\nmin_frames = 0\n",
    ] {
        writeln!(out, "# table: {t:?}\n{}", outcome(t)).unwrap();
    }
    for s in [
        "", "1,x", "0", "5,5", "1..=0", "1..4", "3-5", "1-", "-1", "1,2,3",
    ] {
        let r = parse_seeds(s).map_or_else(|e| e.to_string(), |v| format!("{v:?}"));
        writeln!(out, "# --seeds {s:?}\n{r}").unwrap();
    }
    for s in ["", "50,all", "1", "5,5", "all,all", "x", "50, 150 ,all"] {
        let r = parse_budget(s).map_or_else(|e| e.to_string(), |v| format!("{v:?}"));
        writeln!(out, "# --budget {s:?}\n{r}").unwrap();
    }
    // Two problems at once: the one reported (as the index of its single, or in full).
    writeln!(out, "# pairs: i j -> the problem reported").unwrap();
    let singles: Vec<Option<String>> = p.iter().map(|t| invalid(t)).collect();
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let both = format!("{}\n{}", p[i], p[j]);
            let got = match invalid(&both) {
                None => "-".to_string(),
                Some(e) if singles[i].as_ref() == Some(&e) => i.to_string(),
                Some(e) if singles[j].as_ref() == Some(&e) => j.to_string(),
                Some(e) => e,
            };
            writeln!(out, "{i} {j} -> {got}").unwrap();
        }
    }
    out
}

#[test]
fn golden_validation_messages_and_their_order() {
    crate::testdata::assert_listing("validation.txt", &listing());
}
