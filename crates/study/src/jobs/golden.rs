//! Pins the job graph of the presets and suites: every job's id (in order), stage,
//! dependencies and hash (which covers everything the job reads), and a digest of every job's
//! kind (its planned run). The listing was generated from the code before `Graph::of` became
//! a builder (`testdata/graphs.txt`); regenerate it only for an intended change of the graph:
//! `STEERLAB_BLESS=1 cargo test -p steerlab-study golden`.

use std::fmt::Write as _;

use sha2::{Digest, Sha256};
use steerlab_spec::PrecisionChoice;

use crate::config::ExperimentConfig;
use crate::jobs::Graph;

/// The configurations pinned, named; all at fp32 (`auto` would hash per machine).
fn configs() -> Vec<(&'static str, ExperimentConfig)> {
    let fp32 = |mut c: ExperimentConfig| {
        c.precision = PrecisionChoice::Fp32;
        c
    };
    let quick = fp32(ExperimentConfig::quick());
    let mut quick_full = quick.clone();
    quick_full.with_every_extra();
    let mut quick_shift = quick.clone();
    quick_shift.with_shift();
    quick_shift.ablation.drive = false;
    let mut paper = fp32(ExperimentConfig::paper());
    paper.without_extras();
    let mut steer = quick.clone();
    steer.source.steer = Some("us.steer".into());
    steer.target.steer = Some("au.steer".into());
    steer.attention.samples = 0;
    steer.drive.routes.clear();
    let mut no_routes = quick.clone();
    no_routes.target.test_routes = None;
    no_routes.target.side = Some(steerlab_sim::Domain::LeftHand);
    vec![
        ("quick", quick),
        ("default", fp32(ExperimentConfig::default())),
        ("quick --suite full", quick_full),
        ("quick --suite shift, no drives", quick_shift),
        ("paper --suite paper", paper),
        ("quick on .steer files, no saliency, no drives", steer),
        ("quick without test routes, target side set", no_routes),
    ]
}

fn listing() -> String {
    let mut out = String::new();
    for (name, cfg) in configs() {
        let g = Graph::of(&cfg);
        writeln!(out, "## {name}: {} jobs", g.jobs.len()).unwrap();
        let mut kinds = Sha256::new();
        for j in &g.jobs {
            writeln!(
                out,
                "{} [{}] <- {} #{}",
                j.id,
                j.stage(),
                j.deps.join(","),
                &j.hash[..16]
            )
            .unwrap();
            kinds.update(format!("{:?}\n", j.kind).as_bytes());
        }
        let hex: String = kinds
            .finalize()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        writeln!(out, "kinds sha256 {hex}").unwrap();
    }
    out
}

#[test]
fn golden_graphs_of_the_presets_and_suites() {
    crate::testdata::assert_listing("graphs.txt", &listing());
}
