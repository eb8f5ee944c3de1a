//! The study moved from the binary into libraries without changing a number: `--quick` at one
//! libtorch thread, run in-process through [`steerlab_experiment::run`], writes the same
//! `results.json` as the binary did before the move (`tests/golden/quick_results.json`,
//! written by `STEERLAB_THREADS=1 steerlab experiment --quick` of the commit before).
//!
//! Every number — the rows of Table I, the data checksums and split counts, the constant
//! baseline — must be byte for byte the same text. The `config` section may gain keys that
//! later versions add with defaults (e.g. `schema_version`, lane-detection options): there
//! the golden file's configuration must still load and equal today's `--quick`.

use std::sync::atomic::AtomicBool;

use serde_json::Value;
use steerlab_study::ExperimentConfig;

static STOP: AtomicBool = AtomicBool::new(false);

/// `results.json` without its `config` and `schema_version`, as pretty JSON.
fn numbers(v: &Value) -> String {
    let mut v = v.clone();
    let o = v.as_object_mut().expect("an object");
    o.remove("config");
    o.remove("schema_version");
    serde_json::to_string_pretty(&v).unwrap()
}

#[test]
fn quick_results_are_byte_identical_to_the_golden_file() {
    tch::set_num_threads(1);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("quick");
    let results = steerlab_experiment::run(
        &ExperimentConfig::quick(),
        &out,
        tch::Device::Cpu,
        &STOP,
        &mut |_| {},
    )
    .unwrap();
    let written = std::fs::read_to_string(out.join("results.json")).unwrap();
    assert_eq!(written, results.to_json());
    assert!(
        written.contains("\n  \"schema_version\": 1,\n"),
        "{written}"
    );
    let golden: Value = serde_json::from_str(include_str!("golden/quick_results.json")).unwrap();
    let now: Value = serde_json::from_str(&written).unwrap();
    let (a, b) = (numbers(&now), numbers(&golden));
    if a != b {
        let actual = std::env::temp_dir().join("steerlab-golden-actual.json");
        std::fs::write(&actual, &written).unwrap();
        let line = a.lines().zip(b.lines()).position(|(x, y)| x != y);
        panic!(
            "the numbers of results.json differ from the golden file (line {:?} of the section without `config`); this run's file is {}",
            line.map(|l| l + 1),
            actual.display()
        );
    }
    let old_config: ExperimentConfig = serde_json::from_value(golden["config"].clone()).unwrap();
    assert_eq!(old_config, ExperimentConfig::quick());
    // The report draws from the folder in-process.
    let index = steerlab_report::write_report(&out).unwrap();
    assert!(index.exists());
}
