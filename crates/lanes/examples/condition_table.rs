//! The per-condition lane-robustness table on simulated data: for every condition preset
//! (`steerlab_sim::PRESETS`) one run of each domain is simulated (cached in OUT_DIR), its
//! lines detected and compared with the truth.
//!
//! `cargo run --release -p steerlab-lanes --example condition_table -- [FRAMES] [OUT_DIR] [MODE]`
//! (defaults 300, `/tmp/lanes-conditions`, `fixed`; MODE `fixed` or `adaptive`);
//! `CONDITIONS=clean,wet` limits the table to those presets, `SEEDS=41,42` sets the two runs'
//! seeds (right-hand, left-hand; default 31, 32).

use steerlab_data::SteerDataset;
use steerlab_lanes::{
    ConditionAccuracy, DetectionMode, LaneDetector, LaneDetectorConfig, TrustPolicy,
    condition_table, lane_accuracy_by_group,
};
use steerlab_sim::{Conditions, Domain, PRESETS, SimConfig, synth_config_steer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let frames: usize = args.get(1).map_or(Ok(300), |s| s.parse())?;
    let out = std::path::PathBuf::from(args.get(2).map_or("/tmp/lanes-conditions", |s| s.as_str()));
    let mode: DetectionMode = args
        .get(3)
        .map_or(Ok(DetectionMode::Fixed), |s| s.parse())?;
    std::fs::create_dir_all(&out)?;
    let det = LaneDetector::new(LaneDetectorConfig {
        mode,
        ..LaneDetectorConfig::default()
    })?;
    // `SEEDS=41,42`: the right-hand and left-hand runs' seeds (default 31, 32; the floors of
    // `tests/conditions.rs` use 41, 42 at 100 frames).
    let seeds: (u64, u64) = match std::env::var("SEEDS") {
        Ok(v) => {
            let (a, b) = v.split_once(',').ok_or("SEEDS=RIGHT,LEFT")?;
            (a.trim().parse()?, b.trim().parse()?)
        }
        Err(_) => (31, 32),
    };
    let mut rows: Vec<ConditionAccuracy> = Vec::new();
    // `CONDITIONS=clean,wet`: only those presets.
    let only: Option<Vec<String>> = std::env::var("CONDITIONS")
        .ok()
        .map(|s| s.split(',').map(str::to_string).collect());
    for name in PRESETS
        .iter()
        .filter(|n| only.as_ref().is_none_or(|o| o.iter().any(|x| x == *n)))
    {
        let mut lanes = Vec::new();
        let mut truth = Vec::new();
        let mut groups = Vec::new();
        let mut conf = Vec::new();
        for (domain, seed) in [(Domain::RightHand, seeds.0), (Domain::LeftHand, seeds.1)] {
            let path = out.join(format!("{name}-{domain}-{seed}-{frames}.steer"));
            if !path.exists() {
                let cfg = SimConfig {
                    domain,
                    seed,
                    frames,
                    conditions: Conditions::preset(name).expect("a preset"),
                    ..SimConfig::default()
                };
                synth_config_steer(&cfg, &path)?;
            }
            let ds = SteerDataset::open(&path)?;
            let idx: Vec<usize> = (0..ds.len()).collect();
            let s = det.detect_dataset(&ds, &idx)?;
            lanes.extend(s.lanes);
            conf.extend(s.confidence);
            truth.extend(idx.iter().map(|&i| ds.lanes(i)));
            groups.extend(idx.iter().map(|_| name.to_string()));
        }
        rows.extend(lane_accuracy_by_group(
            &lanes,
            &conf,
            &truth,
            &groups,
            66,
            &det.config().roi,
            &TrustPolicy::default(),
        ));
    }
    println!("mode {mode}, {frames} frames per domain and condition");
    print!("{}", condition_table(&rows));
    Ok(())
}
