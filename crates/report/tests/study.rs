//! The report of an experiment folder, drawn in-process from small generated fixture folders:
//! a PilotNet-only study (no ResNet-18 runs: nothing reported missing about them), a machine
//! without host name or CPU model (null provenance fields still give the table), and a
//! partial folder.

use std::path::Path;

use steerlab_data::steer::FrameRecord;
use steerlab_data::test_util::TinySteer;
use steerlab_data::{Split, SteerDataset};
use steerlab_spec::Arch;
use steerlab_spec::run::{
    DRIVE_CSV_HEADER, METRICS_HEADER, PREDICTIONS_HEADER, files as run_files,
};
use steerlab_study::layout::{self, SCHEMA_VERSION, files};
use steerlab_study::{DataInfo, ExperimentConfig, Results, RouteDrive, Row, SeedRow, Strategy};

fn info(dir: &Path, ds: &SteerDataset) -> DataInfo {
    let mut splits = [0usize; 3];
    for s in ds.splits() {
        splits[*s as usize] += 1;
    }
    DataInfo {
        path: ds.path().strip_prefix(dir).unwrap().display().to_string(),
        checksum: ds.checksum(),
        frames: ds.len(),
        splits,
    }
}

/// A deterministic number in [−1, 1] from three integers (splitmix64).
fn noise(a: u64, b: u64, c: u64) -> f64 {
    let mut z = a
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(b.wrapping_mul(0xBF58_476D_1CE4_E5B9))
        .wrapping_add(c.wrapping_mul(0x94D0_49BB_1331_11EB))
        .wrapping_add(0x2545_F491_4F6C_DD1D);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// The error scale of each strategy (in `Strategy::PAPER` order): fine-tuning clearly beats the
/// source model, while finetuned and finetuned-flipped differ by less than their seeds do.
const SCALE: [f64; 4] = [1.0, 1.1, 0.5, 0.5];

/// A finished study of `archs` with `seeds` over generated data: `data/target-test.steer`
/// holds `routes` held-out routes (one sequence id and one time block each, every frame in the
/// test split); per seed, run folders with predictions (errors scaled by [`SCALE`], varying by
/// seed and route; finetuned-flipped's seeds swing widely), metrics, and provenance whose host and CPU are unknown (`null`).
fn fixture_with(dir: &Path, archs: &[Arch], seeds: &[u64], routes: u32) -> Results {
    std::fs::create_dir_all(dir.join(files::DATA_DIR)).unwrap();
    let mk = |name: &str| {
        let p = dir.join(files::DATA_DIR).join(name);
        TinySteer::new(120)
            .fps(10.0)
            .split([0.5, 0.5, 0.0], 1.0)
            .open(&p)
    };
    let source = mk("source.steer");
    let target = mk("target.steer");
    let per_route = 12usize;
    let test = TinySteer::new(routes as usize * per_route)
        .split([0.0, 0.0, 1.0], 10.0)
        .records(|i, _| FrameRecord {
            steering_deg: (i % 9) as f32 - 4.0,
            timestamp_s: (i % per_route) as f64 * 0.1,
            sequence_id: (i / per_route) as u32,
            speed_mps: None,
            lanes: None,
        })
        .open(&dir.join(files::DATA_DIR).join("target-test.steer"));
    assert!(test.splits().iter().all(|s| *s == Split::Test));
    let mut cfg = ExperimentConfig::quick();
    cfg.archs = archs.to_vec();
    cfg.seeds = seeds.to_vec();
    cfg.replicates = None;
    cfg.source.steer = Some(source.path().to_path_buf());
    cfg.target.steer = Some(target.path().to_path_buf());
    cfg.source.test_routes = None;
    cfg.target.test_routes = None;
    cfg.target.block_s = 1.0;
    let frames = test.indices(Split::Test);
    let mut rows = Vec::new();
    for (a, &arch) in archs.iter().enumerate() {
        for (k, strategy) in Strategy::PAPER.into_iter().enumerate() {
            let mut row = Row {
                arch,
                strategy,
                seeds: Vec::new(),
            };
            for (pos, &seed) in seeds.iter().enumerate() {
                let rel = layout::run_dir(arch, strategy, seed);
                let run = dir.join(&rel);
                std::fs::create_dir_all(&run).unwrap();
                let mut csv = format!("{PREDICTIONS_HEADER}\n");
                let mut se = 0.0;
                for (j, &i) in frames.iter().enumerate() {
                    let truth = test.steering_deg()[i] as f64;
                    let route = test.sequence_ids()[i] as u64;
                    let (a, k) = (a as u64, k as u64);
                    // The seed's training effect: finetuned-flipped swings by ± 30 % between
                    // seeds (so it does not differ significantly from finetuned), the
                    // others by a few %.
                    let seed_effect = if k == 3 {
                        [0.3, -0.3, 0.05][pos % 3]
                    } else {
                        0.05 * noise(a, k, seed)
                    };
                    let scale =
                        SCALE[k as usize] * (1.0 + seed_effect + 0.2 * noise(k, seed, 100 + route));
                    let err = scale * if j % 2 == 0 { 0.5 } else { -0.4 };
                    se += err * err;
                    csv += &format!("{i},{},{truth},{}\n", test.timestamps_s()[i], truth + err);
                }
                std::fs::write(run.join(run_files::PREDICTIONS), csv).unwrap();
                std::fs::write(
                    run.join(run_files::METRICS),
                    format!("{METRICS_HEADER}\n1,4.0,3.0,0.0001\n2,2.0,2.5,0.0001\n"),
                )
                .unwrap();
                std::fs::write(
                    run.join(run_files::PROVENANCE),
                    r#"{"sessions":[{"kind":"train","unix_time_s":1797277706,"host":null,"cpu":null,"cpus":null,"torch_threads":2,"device":"cpu","steerlab_version":"0.1.0"}]}"#,
                )
                .unwrap();
                let mse = se / frames.len() as f64;
                row.seeds.push(SeedRow {
                    seed,
                    run: rel,
                    count: frames.len(),
                    slope: Some(1.0),
                    pearson_r: Some(0.9),
                    bias_deg: Some(0.05),
                    mse_deg2: mse,
                    rmse_deg: mse.sqrt(),
                    mae_deg: mse.sqrt(),
                    collapsed: false,
                    saliency: None,
                    saliency_roi: None,
                    saliency_sd: None,
                    saliency_roi_sd: None,
                    saliency_images: None,
                    autonomy_pct: None,
                    interventions_per_km: None,
                    drive_routes: Vec::new(),
                });
            }
            rows.push(row);
        }
    }
    let results = Results {
        worlds: Vec::new(),
        schema_version: SCHEMA_VERSION,
        steerlab_version: "0.1.0".into(),
        config: cfg,
        source: info(dir, &source),
        target: info(dir, &target),
        test: info(dir, &test),
        test_blocks: routes as usize,
        constant_baseline_mse_deg2: 1.5,
        rows,
        budget: Vec::new(),
        shift: Vec::new(),
        shift_data: Vec::new(),
    };
    std::fs::write(dir.join(files::RESULTS_JSON), results.to_json()).unwrap();
    results
}

/// [`fixture_with`] three seeds and 20 routes.
fn fixture(dir: &Path, archs: &[Arch]) -> Results {
    fixture_with(dir, archs, &[1, 2, 3], 20)
}

/// The items of the page's "Missing" list.
fn missing_items(html: &str) -> Vec<String> {
    let Some(section) = html.split("<h2 class=\"missing\">Missing</h2>").nth(1) else {
        return Vec::new();
    };
    let list = section.split("</ul>").next().unwrap();
    list.split("<li>")
        .skip(1)
        .map(|i| i.trim_end_matches("</li>\n").to_string())
        .collect()
}

#[test]
fn a_pilotnet_only_study_reports_nothing_missing_about_resnet18() {
    let d = tempfile::tempdir().unwrap();
    fixture(d.path(), &[Arch::PilotNet]);
    let index = steerlab_report::write_report(d.path()).unwrap();
    let html = std::fs::read_to_string(&index).unwrap();
    // The attention stage did not run here, so its figures are listed as missing; nothing
    // about ResNet-18 is (the configuration printed at the end still names its defaults).
    let missing = missing_items(&html);
    assert!(
        missing
            .iter()
            .all(|m| m.contains("figures/fig") || m.contains("figures/lanes_strip")),
        "{missing:?}"
    );
    assert!(!html.contains("ResNet-18"), "{html}");
    assert!(d.path().join("report/training_pilotnet.png").exists());
    assert!(!d.path().join("report/training_resnet18.png").exists());
    // Table I from typed cells: mean ± sd over the three seeds, n per row; the lowest mean
    // MSE of the architecture in bold.
    assert!(
        html.contains("<td>PilotNet</td><td>source</td><td>3</td>"),
        "{html}"
    );
    let results = Results::read(d.path()).unwrap();
    let best = results
        .rows
        .iter()
        .map(|r| r.summary(|s| Some(s.mse_deg2)).unwrap())
        .min_by(|a, b| a.mean.total_cmp(&b.mean))
        .unwrap();
    let cell = format!("<td><b>{:.3} ± {:.3}</b></td>", best.mean, best.sd.unwrap());
    assert!(html.contains(&cell), "{cell} in {html}");
    let findings = std::fs::read_to_string(d.path().join(files::FINDINGS_MD)).unwrap();
    assert_eq!(
        findings.lines().filter(|l| l.starts_with("- ")).count(),
        3,
        "{findings}"
    );
    // Fine-tuning (errors half the source model's) is significantly better; the two
    // fine-tuned strategies differ by less than their seeds do.
    let q1 = findings
        .lines()
        .find(|l| l.contains("PilotNet: finetuned lowered the test MSE"))
        .expect(&findings);
    assert!(
        q1.contains("over 3 seeds and 20 test blocks, exploratory, unadjusted, p = ")
            && q1.contains(": significant;"),
        "{q1}"
    );
    let q3 = findings
        .lines()
        .find(|l| l.starts_with("- ") && l.contains("PilotNet: finetuned-flipped"))
        .expect(&findings);
    assert!(
        q3.contains("finetuned-flipped vs finetuned: test MSE ")
            && q3.contains("no significant difference")
            && !q3.contains("lowered")
            && !q3.contains("raised"),
        "{q3}"
    );
    // findings.md opens with the primary answer (the paper's question, the only one for a
    // PilotNet-only study: k = 1, so its interval is the 95 % one), then the table.
    let opening = findings.lines().nth(2).unwrap();
    assert!(
        opening.starts_with("Primary answers (1 pre-registered question")
            && opening.contains("PilotNet: finetuned-flipped − finetuned test MSE")
            && opening.contains("Holm p = ")
            && opening.contains("smallest difference detectable with 80 % power")
            && opening.contains("detecting 10 % of finetuned's MSE"),
        "{opening}"
    );
    assert!(
        findings.contains("| PilotNet | finetuned-flipped − finetuned | primary (95 %, Holm) |")
            && findings.contains("| PilotNet | finetuned − source | exploratory (95 %) |"),
        "{findings}"
    );
    // The report: the paragraph, the table and the forest plot, the sentences folded.
    assert!(d.path().join("report/findings_forest.png").exists());
    assert!(
        html.contains("<img src=\"findings_forest.png\"")
            && html.contains("<details><summary>Every finding in full sentences</summary>"),
        "{html}"
    );
    assert!(
        q3.contains("smallest difference detectable with 80 % power"),
        "{q3}"
    );
    // The method in one sentence, with seeds and blocks; no warning at 20 blocks.
    assert!(
        findings.contains("over 3 training seeds")
            && findings.contains("and 20 test blocks of data/target-test.steer"),
        "{findings}"
    );
    assert!(findings.contains("unadjusted, 95 % each"), "{findings}");
    assert!(!findings.contains("coarse"), "{findings}");
    assert!(
        html.contains("<h2>Research questions</h2>\n<p><b>Primary answers (1 pre-registered"),
        "{html}"
    );
    // Figs. 5 and 6 say what they show over seeds.
    assert!(
        html.contains("error bars ± one sd over seeds (n=3 seeds per cell)"),
        "{html}"
    );
    assert!(
        html.contains("PilotNet · source, seed 1 (first of 3)"),
        "{html}"
    );
    assert!(
        html.contains("of seed 1 (first of 3); fine-tuning continues"),
        "{html}"
    );
}

#[test]
fn two_seeds_pair_and_one_seed_is_labelled() {
    let d = tempfile::tempdir().unwrap();
    fixture_with(d.path(), &[Arch::PilotNet], &[4, 7], 20);
    steerlab_report::write_report(d.path()).unwrap();
    let findings = std::fs::read_to_string(d.path().join(files::FINDINGS_MD)).unwrap();
    let q3 = findings
        .lines()
        .find(|l| l.starts_with("- ") && l.contains("PilotNet: finetuned-flipped"))
        .expect(&findings);
    assert!(q3.contains("over 2 seeds and 20 test blocks"), "{q3}");
    assert!(q3.contains("no significant difference"), "{q3}");

    let d = tempfile::tempdir().unwrap();
    fixture_with(d.path(), &[Arch::PilotNet], &[5], 20);
    let html = std::fs::read_to_string(steerlab_report::write_report(d.path()).unwrap()).unwrap();
    let findings = std::fs::read_to_string(d.path().join(files::FINDINGS_MD)).unwrap();
    assert!(
        findings.contains("over 20 test blocks (one seed: training randomness not counted)"),
        "{findings}"
    );
    assert!(findings.contains("over one training seed"), "{findings}");
    // One seed: no strategy verdict, and the primary answer says why.
    assert!(
        findings.contains("no strategy verdict (one seed") && !findings.contains("significant;"),
        "{findings}"
    );
    assert!(
        findings.contains("not estimable from one seed"),
        "{findings}"
    );
    // One seed: Table I shows the value alone, n = 1; Fig. 5 has no error bars.
    assert!(
        html.contains("<td>PilotNet</td><td>source</td><td>1</td>"),
        "{html}"
    );
    let table = html.split("<h2>Table I</h2>").nth(1).unwrap();
    let table = table.split("</table>").next().unwrap();
    assert!(!table.contains(" ± "), "no sd with one seed: {table}");
    assert!(html.contains("one seed per cell: no error bars"), "{html}");
}

/// A folder that did not record its block count (an upgraded one-seed folder) gets it from
/// its test set, not "0 blocks".
#[test]
fn an_unrecorded_block_count_is_counted_from_the_test_set() {
    let d = tempfile::tempdir().unwrap();
    let mut r = fixture_with(d.path(), &[Arch::PilotNet], &[1], 6);
    r.test_blocks = 0;
    std::fs::write(d.path().join(files::RESULTS_JSON), r.to_json()).unwrap();
    let html = std::fs::read_to_string(steerlab_report::write_report(d.path()).unwrap()).unwrap();
    assert!(html.contains(" in 6 blocks"), "{html}");
    assert!(!html.contains(" in 0 blocks"), "{html}");
}

#[test]
fn fewer_than_20_test_blocks_warn_that_intervals_are_coarse() {
    let d = tempfile::tempdir().unwrap();
    fixture_with(d.path(), &[Arch::PilotNet], &[1, 2, 3], 6);
    let html = std::fs::read_to_string(steerlab_report::write_report(d.path()).unwrap()).unwrap();
    let findings = std::fs::read_to_string(d.path().join(files::FINDINGS_MD)).unwrap();
    assert!(
        findings.contains("the test set has only 6 blocks (fewer than 20)")
            && findings.contains("coarse"),
        "{findings}"
    );
    assert!(findings.contains("and 6 test blocks"), "{findings}");
    assert!(html.contains("only 6 blocks (fewer than 20)"), "{html}");
}

#[test]
fn unknown_host_and_cpu_still_give_the_provenance_table() {
    let d = tempfile::tempdir().unwrap();
    fixture(d.path(), &[Arch::PilotNet, Arch::ResNet18]);
    let html = std::fs::read_to_string(steerlab_report::write_report(d.path()).unwrap()).unwrap();
    let table = html
        .split("Training sessions")
        .nth(1)
        .expect("a provenance table");
    assert!(
        table.contains("<tr><td>pilotnet-source/seed-1</td><td>train</td><td>2026-12-14 19:48 UTC</td><td>—</td><td>—</td><td>—</td><td>2</td><td>cpu</td><td>0.1.0</td></tr>"),
        "{table}"
    );
    // 2 architectures × 4 strategies × 3 seeds.
    assert_eq!(table.matches("<tr><td>").count(), 24);
    let missing = missing_items(&html);
    assert!(
        !missing.iter().any(|m| m.contains("provenance")),
        "{missing:?}"
    );
}

#[test]
fn a_damaged_provenance_file_is_listed_as_missing_not_dropped_silently() {
    let d = tempfile::tempdir().unwrap();
    fixture(d.path(), &[Arch::PilotNet]);
    let p = d
        .path()
        .join(layout::run_dir(Arch::PilotNet, Strategy::Finetuned, 2))
        .join(run_files::PROVENANCE);
    std::fs::write(&p, "{\"sessions\": [").unwrap();
    let html = std::fs::read_to_string(steerlab_report::write_report(d.path()).unwrap()).unwrap();
    assert!(
        html.contains("pilotnet-finetuned/seed-2/provenance.json: line 1"),
        "{html}"
    );
}

#[test]
fn a_folder_without_results_reports_its_training_curves_and_what_is_missing() {
    let d = tempfile::tempdir().unwrap();
    fixture(d.path(), &[Arch::PilotNet]);
    std::fs::remove_file(d.path().join(files::RESULTS_JSON)).unwrap();
    let html = std::fs::read_to_string(steerlab_report::write_report(d.path()).unwrap()).unwrap();
    assert!(html.contains("results.json: not written yet"), "{html}");
    assert!(html.contains("training_pilotnet.png"), "{html}");
    assert!(!html.contains("resnet18"), "{html}");
}

#[test]
fn an_empty_folder_is_an_error_naming_it() {
    let d = tempfile::tempdir().unwrap();
    let e = steerlab_report::write_report(d.path())
        .unwrap_err()
        .to_string();
    assert!(e.contains("nothing to report"), "{e}");
}

#[test]
fn a_run_without_validation_frames_keeps_its_training_curve() {
    let d = tempfile::tempdir().unwrap();
    fixture(d.path(), &[Arch::PilotNet]);
    let run = d
        .path()
        .join(layout::run_dir(Arch::PilotNet, Strategy::Finetuned, 1));
    // `steerlab train` on data without a val split leaves the val cells empty.
    std::fs::write(
        run.join(run_files::METRICS),
        format!("{METRICS_HEADER}\n1,4.0,,0.0001\n2,2.0,,0.0001\n"),
    )
    .unwrap();
    let html = std::fs::read_to_string(steerlab_report::write_report(d.path()).unwrap()).unwrap();
    let missing = missing_items(&html);
    assert!(
        !missing.iter().any(|m| m.contains("training")),
        "{missing:?}"
    );
    assert!(html.contains("training_pilotnet.png"), "{html}");
}

/// Closed-loop drives added to a fixture: every model drives `routes` routes of 0.5 km; the
/// source strategies need about 10 interventions per km, the fine-tuned ones about 1 (the two
/// alike, varying by seed and route); every drive gets a `drive.csv` (the source models
/// intervening at frames 69 and 139).
fn with_drives(dir: &Path, results: &mut Results, routes: &[u64]) {
    results.config.drive.routes = routes.to_vec();
    for row in &mut results.rows {
        let k = Strategy::PAPER
            .iter()
            .position(|&s| s == row.strategy)
            .unwrap() as u64;
        for (pos, seed) in row.seeds.iter_mut().enumerate() {
            let per_route = |route: u64| -> u64 {
                let base = if row.strategy.finetunes() { 0.5 } else { 5.0 };
                (base * (1.0 + 0.6 * noise(k, seed.seed, route))).round() as u64
            };
            seed.drive_routes = routes
                .iter()
                .map(|&route| {
                    let n = per_route(route);
                    RouteDrive {
                        route,
                        km: 0.5,
                        elapsed_s: 20.0,
                        interventions: n,
                        autonomy_pct: (100.0 * (1.0 - n as f64 * 6.0 / 20.0)).max(0.0),
                    }
                })
                .collect();
            let n: u64 = seed.drive_routes.iter().map(|r| r.interventions).sum();
            let secs = 20.0 * routes.len() as f64;
            seed.autonomy_pct = Some((100.0 * (1.0 - n as f64 * 6.0 / secs)).max(0.0));
            seed.interventions_per_km = Some(n as f64 / (0.5 * routes.len() as f64));
            for (r, &route) in routes.iter().enumerate() {
                let out = dir
                    .join(&seed.run)
                    .join("drive")
                    .join(format!("route-{route}"));
                std::fs::create_dir_all(&out).unwrap();
                let mut csv = format!("{DRIVE_CSV_HEADER}\n");
                for f in 0..200 {
                    let d = f as f64 * 2.5;
                    let phase = k as f64 + 0.7 * (r + pos) as f64;
                    let off = 0.8 * (d / 40.0 + phase).sin();
                    // Interventions since the previous frame.
                    let count = u32::from(f % 70 == 69 && !row.strategy.finetunes());
                    csv += &format!(
                        "{:.4},{d:.3},{off:.4},0.0,25.0,1.0,1.0,1.0,,{count}\n",
                        f as f64 * 0.1
                    );
                }
                std::fs::write(out.join(run_files::DRIVE_CSV), csv).unwrap();
            }
        }
    }
    std::fs::write(dir.join(files::RESULTS_JSON), results.to_json()).unwrap();
}

#[test]
fn drives_give_route_level_findings_and_the_closed_loop_figures() {
    let d = tempfile::tempdir().unwrap();
    let mut r = fixture(d.path(), &[Arch::PilotNet]);
    with_drives(d.path(), &mut r, &[1001, 1002, 1003, 1004, 1005, 1006]);
    let html = std::fs::read_to_string(steerlab_report::write_report(d.path()).unwrap()).unwrap();
    let missing = missing_items(&html);
    assert!(
        missing
            .iter()
            .all(|m| m.contains("figures/fig") || m.contains("figures/lanes_strip")),
        "{missing:?}"
    );
    let findings = std::fs::read_to_string(d.path().join(files::FINDINGS_MD)).unwrap();
    // Fine-tuning needs far fewer interventions: significant, with the route as the unit.
    let q1 = findings
        .lines()
        .find(|l| l.contains("PilotNet: finetuned lowered the test MSE"))
        .expect(&findings);
    assert!(
        q1.contains("the route as the test unit): finetuned needed")
            && q1
                .contains("over 3 seeds and 6 routes, route-cluster sums, unadjusted: significant")
            && q1.contains("; autonomy difference +"),
        "{q1}"
    );
    // 6 routes: the few-blocks warning on the driving sentence.
    assert!(
        q1.contains("Warning: the drive stage's route set has only 6 blocks"),
        "{q1}"
    );
    // The better offline strategy of the two fine-tuned ones: not measurably better in
    // closed loop (both about 1 /km); the orderings compared within replicates among the
    // fine-tuned strategies only, with the exact stratified permutation test and its unit.
    let q = findings
        .lines()
        .find(|l| l.starts_with("- Does the better offline strategy also drive better?"))
        .expect(&findings);
    assert!(q.contains("not measurably"), "{q}");
    assert!(
        q.contains("within replicates (the fine-tuned strategies only: finetuned, finetuned-flipped; the unit is the replicate")
            && q.contains("strategy pairs in 3 replicates")
            && q.contains("strata = replicates, exact over 8 permutations")
            && q.contains("the smallest p this design can reach is 0.25, so it cannot be significant at 5 %"),
        "{q}"
    );
    assert!(!q.contains("over all strategies"), "{q}");
    // Every strategy's own driving with its interval over replicates and routes.
    let own = findings
        .lines()
        .find(|l| {
            l.starts_with("- (Beyond the paper) How often does each strategy need an intervention")
        })
        .expect(&findings);
    assert!(
        own.contains("over 3 replicates and 6 routes (route-cluster sums; 3.00 km per model)")
            && own.contains("): source ")
            && own.contains("; finetuned-flipped ")
            && own.contains("/km ["),
        "{own}"
    );
    // Source models: high MSE and low autonomy, so over all strategies ρ is clearly negative.
    let all = steerlab_report::driving::associate(
        &Results::read(d.path()).unwrap(),
        Arch::PilotNet,
        steerlab_report::driving::Subset::All,
    )
    .unwrap();
    let rho = all.spearman.unwrap();
    assert!(rho.value < -0.5, "{rho:?}");
    assert!(
        rho.ci95[0] <= rho.value && rho.value <= rho.ci95[1],
        "{rho:?}"
    );
    for f in [
        "drive_offset_pilotnet.png",
        "drive_mse_autonomy_pilotnet.png",
        "drive_routes_pilotnet-source.png",
        "drive_routes_pilotnet-finetuned-flipped.png",
        "drive_intervals_pilotnet.png",
    ] {
        assert!(html.contains(f), "{f} in the page");
        let img = image::open(d.path().join("report").join(f))
            .unwrap()
            .to_rgb8();
        assert!(img.pixels().any(|p| p.0 != [255, 255, 255]), "{f} blank");
    }
    assert!(html.contains("crosses mark interventions"), "{html}");
    // The source model's two interventions on its first route (frames 69 and 139), none for
    // the fine-tuned one.
    let (_, _, at) = steerlab_report::driving::read_offsets(
        &d.path()
            .join(layout::run_dir(Arch::PilotNet, Strategy::Source, 1))
            .join("drive/route-1001/drive.csv"),
    )
    .unwrap();
    assert_eq!(at, vec![69.0 * 2.5, 139.0 * 2.5]);
    // A drive.csv that is gone is named under "Missing", the rest still drawn.
    std::fs::remove_file(
        d.path()
            .join(layout::run_dir(Arch::PilotNet, Strategy::Source, 1))
            .join("drive/route-1001/drive.csv"),
    )
    .unwrap();
    let html = std::fs::read_to_string(steerlab_report::write_report(d.path()).unwrap()).unwrap();
    let missing = missing_items(&html);
    assert!(
        missing
            .iter()
            .any(|m| m.contains("pilotnet-source/seed-1/drive/route-1001/drive.csv")),
        "{missing:?}"
    );
    assert!(html.contains("drive_offset_pilotnet.png"), "{html}");
}

/// Two studies compared cell by cell: a study against an identical copy differs by nothing,
/// in MSE and in closed loop, and the table has the driving column.
#[test]
fn a_study_compared_with_its_copy_differs_by_nothing() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    for d in [&a, &b] {
        let mut r = fixture(d.path(), &[Arch::PilotNet]);
        with_drives(d.path(), &mut r, &[1001, 1002, 1003]);
    }
    let cells = steerlab_report::findings::compare_studies(a.path(), b.path()).unwrap();
    assert_eq!(cells.len(), 4);
    for c in &cells {
        assert_eq!(c.mse.interval.diff, 0.0, "{c:?}");
        let d = c
            .drive
            .as_ref()
            .expect("both studies drove the same routes");
        assert_eq!(d.interval.diff, 0.0, "{d:?}");
        assert_eq!(d.per_km, d.baseline_per_km);
    }
    // A copy predicts the same: the same model, no verdict.
    assert!(cells.iter().all(|c| c.mse.interval.same_model));
    let md = steerlab_report::findings::comparison_markdown(&cells);
    assert!(
        md.contains("same model (identical predictions): no verdict"),
        "{md}"
    );
    assert!(
        md.contains("| Interventions/km A → B, B − A [95 %] | Driving |"),
        "{md}"
    );
    assert_eq!(md.lines().count(), 2 + 4, "{md}");
}

/// Where neither strategy needed an intervention the driving sentence says so and gives no
/// verdict (never a zero-width "significant").
#[test]
fn no_interventions_on_either_side_give_no_verdict() {
    let d = tempfile::tempdir().unwrap();
    let mut r = fixture(d.path(), &[Arch::PilotNet]);
    with_drives(d.path(), &mut r, &[1001, 1002, 1003, 1004]);
    for row in r.rows.iter_mut().filter(|r| r.strategy.finetunes()) {
        for s in &mut row.seeds {
            for route in &mut s.drive_routes {
                route.interventions = 0;
                route.autonomy_pct = 100.0;
            }
            s.autonomy_pct = Some(100.0);
            s.interventions_per_km = Some(0.0);
        }
    }
    std::fs::write(d.path().join(files::RESULTS_JSON), r.to_json()).unwrap();
    steerlab_report::write_report(d.path()).unwrap();
    let findings = std::fs::read_to_string(d.path().join(files::FINDINGS_MD)).unwrap();
    let q = findings
        .lines()
        .find(|l| l.contains("Does fine-tuning from the mirrored pretraining beat"))
        .expect(&findings);
    assert!(
        q.contains("no interventions on either: neither finetuned-flipped nor finetuned needed one on any route"),
        "{q}"
    );
    let drive = &q[q.find("Driving (").unwrap()..];
    assert!(!drive.contains("significant"), "{drive}");
}

/// Recovery trials in every drive.json: each strategy's recovered share with its Wilson
/// interval beside the reference driver's, and the seed-paired comparison of two strategies.
#[test]
fn recovery_trials_give_wilson_intervals_and_a_paired_comparison() {
    let d = tempfile::tempdir().unwrap();
    let mut r = fixture(d.path(), &[Arch::PilotNet]);
    let routes = [1001, 1002, 1003, 1004];
    with_drives(d.path(), &mut r, &routes);
    for row in &r.rows {
        for s in &row.seeds {
            for &route in &routes {
                // Fine-tuned models recover 3 or 4 of 5 starts, source models 0 or 1.
                let base = if row.strategy.finetunes() { 3 } else { 0 };
                let strategy = Strategy::PAPER
                    .iter()
                    .position(|&x| x == row.strategy)
                    .unwrap();
                let k = base + u64::from(noise(s.seed, route, 7 + strategy as u64) > 0.0);
                let out = d
                    .path()
                    .join(&s.run)
                    .join("drive")
                    .join(format!("route-{route}"));
                std::fs::create_dir_all(&out).unwrap();
                std::fs::write(
                    out.join(run_files::DRIVE_JSON),
                    format!(r#"{{"recovery": {{"trials": 5, "recovered": {k}}}, "reference_recovery": {{"trials": 5, "recovered": 5}}}}"#),
                )
                .unwrap();
            }
        }
    }
    steerlab_report::write_report(d.path()).unwrap();
    let findings = std::fs::read_to_string(d.path().join(files::FINDINGS_MD)).unwrap();
    let own = findings
        .lines()
        .find(|l| {
            l.starts_with("- (Beyond the paper) How often does each strategy need an intervention")
        })
        .expect(&findings);
    assert!(
        own.contains("Recovery from starts off the lane centre")
            && own.contains("source recovered ")
            && own.contains("of 60 starts (")
            && own.contains("Wilson 95 % [")
            && own.contains("per model (seed), Wilson 95 % in %: ")
            && own
                .contains("the reference driver recovered 20 of 20 (100 %, Wilson 95 % [84, 100])"),
        "{own}"
    );
    let q1 = findings
        .lines()
        .find(|l| l.contains("PilotNet: finetuned lowered the test MSE"))
        .expect(&findings);
    assert!(
        q1.contains("Recovery from starts off the lane centre: finetuned ")
            && q1.contains("seed-paired difference +")
            && q1.contains("over 3 seeds and 4 routes, unadjusted: significant"),
        "{q1}"
    );
    // A damaged drive.json is named, not skipped.
    let bad = d
        .path()
        .join(layout::run_dir(Arch::PilotNet, Strategy::Source, 1))
        .join("drive/route-1002/drive.json");
    std::fs::write(&bad, "{not json").unwrap();
    steerlab_report::write_report(d.path()).unwrap();
    let findings = std::fs::read_to_string(d.path().join(files::FINDINGS_MD)).unwrap();
    assert!(
        findings.contains("pilotnet-source/seed-1/drive/route-1002/drive.json"),
        "{findings}"
    );
}

/// A strategy that drives farther (a primary question's model) is compared at its own rate:
/// five times the distance with five times the interventions is the same interventions/km.
#[test]
fn a_strategy_that_drives_farther_is_compared_at_its_own_rate() {
    let d = tempfile::tempdir().unwrap();
    let mut r = fixture(d.path(), &[Arch::PilotNet]);
    with_drives(d.path(), &mut r, &[1001, 1002, 1003, 1004]);
    let row = |s: Strategy| r.rows.iter().find(|x| x.strategy == s).unwrap().clone();
    let compare = steerlab_report::driving::compare_drives;
    let base = compare(&row(Strategy::Source), &row(Strategy::Finetuned)).unwrap();
    let mut far = row(Strategy::Finetuned);
    for s in &mut far.seeds {
        for d in &mut s.drive_routes {
            (d.km, d.elapsed_s, d.interventions) =
                (5.0 * d.km, 5.0 * d.elapsed_s, 5 * d.interventions);
        }
    }
    let c = compare(&row(Strategy::Source), &far).unwrap();
    assert!(
        (c.per_km - base.per_km).abs() < 1e-9,
        "{} vs {}",
        c.per_km,
        base.per_km
    );
    assert!((c.interval.diff - base.interval.diff).abs() < 1e-9);
    assert!((c.km.1 - 5.0 * c.km.0).abs() < 1e-9, "{:?}", c.km);
}
