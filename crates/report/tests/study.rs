//! The report of an experiment folder, drawn in-process from small generated fixture folders:
//! a PilotNet-only study (no ResNet-18 runs: nothing reported missing about them), a machine
//! without host name or CPU model (null provenance fields still give the table), and a
//! partial folder.

use std::path::Path;

use steerlab_data::test_util::TinySteer;
use steerlab_data::{Split, SteerDataset};
use steerlab_spec::Arch;
use steerlab_spec::run::{METRICS_HEADER, PREDICTIONS_HEADER, files as run_files};
use steerlab_study::layout::{self, SCHEMA_VERSION, files};
use steerlab_study::{DataInfo, ExperimentConfig, Results, Row, Strategy};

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

/// A finished study of `archs` over generated data: runs with predictions (strategy `k`'s
/// errors grow with `k`), metrics, and provenance whose host and CPU are unknown (`null`).
fn fixture(dir: &Path, archs: &[Arch]) -> Results {
    std::fs::create_dir_all(dir.join(files::DATA_DIR)).unwrap();
    let mk = |name: &str| {
        let p = dir.join(files::DATA_DIR).join(name);
        TinySteer::new(120)
            .fps(10.0)
            .split([0.5, 0.2, 0.3], 1.0)
            .open(&p)
    };
    let source = mk("source.steer");
    let target = mk("target.steer");
    let mut cfg = ExperimentConfig::quick();
    cfg.archs = archs.to_vec();
    cfg.source.steer = Some(source.path().to_path_buf());
    cfg.target.steer = Some(target.path().to_path_buf());
    cfg.target.block_s = 1.0;
    let test = target.indices(Split::Test);
    let mut rows = Vec::new();
    for &arch in archs {
        for (k, strategy) in Strategy::ALL.into_iter().enumerate() {
            let run = dir.join(layout::run_dir(arch, strategy));
            std::fs::create_dir_all(&run).unwrap();
            let mut csv = format!("{PREDICTIONS_HEADER}\n");
            let mut se = 0.0;
            for (j, &i) in test.iter().enumerate() {
                let truth = target.steering_deg()[i] as f64;
                let err = (k as f64 + 1.0) * if j % 2 == 0 { 0.5 } else { -0.4 };
                se += err * err;
                csv += &format!("{i},{},{truth},{}\n", target.timestamps_s()[i], truth + err);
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
            let mse = se / test.len() as f64;
            rows.push(Row {
                arch,
                strategy,
                run: layout::run_dir(arch, strategy),
                count: test.len(),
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
            });
        }
    }
    let results = Results {
        schema_version: SCHEMA_VERSION,
        steerlab_version: "0.1.0".into(),
        config: cfg,
        source: info(dir, &source),
        target: info(dir, &target),
        constant_baseline_mse_deg2: 1.5,
        rows,
    };
    std::fs::write(dir.join(files::RESULTS_JSON), results.to_json()).unwrap();
    results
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
        missing.iter().all(|m| m.contains("figures/fig")),
        "{missing:?}"
    );
    assert!(!html.contains("ResNet-18"), "{html}");
    assert!(d.path().join("report/training_pilotnet.png").exists());
    assert!(!d.path().join("report/training_resnet18.png").exists());
    // Table I from typed cells: the best MSE (strategy 0, the smallest errors) in bold.
    assert!(html.contains("<td>PilotNet</td><td>source</td>"), "{html}");
    assert!(html.contains("<td><b>0.205</b></td>"), "{html}");
    let findings = std::fs::read_to_string(d.path().join(files::FINDINGS_MD)).unwrap();
    assert_eq!(
        findings.lines().filter(|l| l.starts_with("- ")).count(),
        3,
        "{findings}"
    );
    assert!(
        findings.contains("PilotNet: finetuned raised the test MSE"),
        "{findings}"
    );
    // The methods text states the bootstrap's resample count from the code that uses it.
    assert!(
        html.contains(&format!(
            "({} resamples",
            steerlab_report::findings::RESAMPLES
                .to_string()
                .as_bytes()
                .rchunks(3)
                .rev()
                .map(|c| std::str::from_utf8(c).unwrap())
                .collect::<Vec<_>>()
                .join(",")
        )),
        "{html}"
    );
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
        table.contains("<tr><td>pilotnet-source</td><td>train</td><td>2026-12-14 19:48 UTC</td><td>—</td><td>—</td><td>—</td><td>2</td><td>cpu</td><td>0.1.0</td></tr>"),
        "{table}"
    );
    assert_eq!(table.matches("<tr><td>").count(), 8);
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
        .join(layout::run_dir(Arch::PilotNet, Strategy::Finetuned))
        .join(run_files::PROVENANCE);
    std::fs::write(&p, "{\"sessions\": [").unwrap();
    let html = std::fs::read_to_string(steerlab_report::write_report(d.path()).unwrap()).unwrap();
    assert!(
        html.contains("pilotnet-finetuned/provenance.json: line 1"),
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
        .join(layout::run_dir(Arch::PilotNet, Strategy::Finetuned));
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
