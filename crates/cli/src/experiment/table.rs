//! Table I of the paper in steerlab's one schema (`table.md`, `table.csv`, `results.json`).

use serde::{Deserialize, Serialize};

/// The four training strategies, in the paper's order.
pub const STRATEGIES: [&str; 4] = ["source", "source-flipped", "finetuned", "finetuned-flipped"];

/// One row of Table I: a model evaluated on the target test split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Architecture (`pilotnet`, `resnet18`).
    pub arch: String,
    /// Strategy (see [`STRATEGIES`]).
    pub strategy: String,
    /// Run folder, relative to the experiment folder.
    pub run: String,
    /// Frames evaluated.
    pub count: usize,
    /// Least-squares slope of prediction on truth (the paper's "Correlation").
    pub slope: Option<f64>,
    /// Pearson r.
    pub pearson_r: Option<f64>,
    /// Bias of the least-squares line, degrees.
    pub bias_deg: Option<f64>,
    /// MSE, degrees².
    pub mse_deg2: f64,
    /// RMSE, degrees.
    pub rmse_deg: f64,
    /// MAE, degrees.
    pub mae_deg: f64,
    /// Predictions barely vary.
    pub collapsed: bool,
    /// Saliency shares Left / Center / Right, % (whole image); computed by the attention stage.
    pub saliency: Option<[f64; 3]>,
    /// Saliency shares with the road ROI, %.
    pub saliency_roi: Option<[f64; 3]>,
    /// Standard deviations over images of the whole-image shares, %.
    pub saliency_sd: Option<[f64; 3]>,
    /// Standard deviations over images of the ROI shares, %.
    pub saliency_roi_sd: Option<[f64; 3]>,
    /// Images the shares are averaged over.
    pub saliency_images: Option<usize>,
}

/// Column headers.
pub const HEADERS: [&str; 14] = [
    "Model",
    "Strategy",
    "Slope",
    "Pearson r",
    "MSE (deg²)",
    "RMSE (deg)",
    "Left %",
    "Center %",
    "Right %",
    "Left % (ROI)",
    "Center % (ROI)",
    "Right % (ROI)",
    "Bias (deg)",
    "Collapsed",
];

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "—".to_string(), |v| format!("{v:.digits$}"))
}

fn cells(r: &Row) -> Vec<String> {
    let share = |s: Option<[f64; 3]>, k: usize| opt(s.map(|s| s[k]), 1);
    vec![
        model_name(&r.arch).to_string(),
        r.strategy.clone(),
        opt(r.slope, 4),
        opt(r.pearson_r, 4),
        format!("{:.3}", r.mse_deg2),
        format!("{:.3}", r.rmse_deg),
        share(r.saliency, 0),
        share(r.saliency, 1),
        share(r.saliency, 2),
        share(r.saliency_roi, 0),
        share(r.saliency_roi, 1),
        share(r.saliency_roi, 2),
        opt(r.bias_deg, 3),
        if r.collapsed { "yes" } else { "no" }.to_string(),
    ]
}

/// The display name of an architecture (`PilotNet`, `ResNet-18`).
pub fn model_name(arch: &str) -> &str {
    match arch {
        "pilotnet" => "PilotNet",
        "resnet18" => "ResNet-18",
        other => other,
    }
}

/// Table I as Markdown; the lowest MSE per architecture in bold.
pub fn markdown(rows: &[Row]) -> String {
    let mut s = format!(
        "| {} |\n|{}|\n",
        HEADERS.join(" | "),
        vec!["---"; HEADERS.len()].join("|")
    );
    for r in rows {
        let best = rows
            .iter()
            .filter(|o| o.arch == r.arch)
            .all(|o| o.mse_deg2 >= r.mse_deg2);
        let mut c = cells(r);
        if best {
            c[4] = format!("**{}**", c[4]);
        }
        s += &format!("| {} |\n", c.join(" | "));
    }
    s
}

/// Table I as CSV (machine-readable numbers, empty cells for "not computed").
pub fn csv(rows: &[Row]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(HEADERS).expect("in memory");
    for r in rows {
        let c: Vec<String> = cells(r)
            .into_iter()
            .map(|c| if c == "—" { String::new() } else { c })
            .collect();
        w.write_record(&c).expect("in memory");
    }
    String::from_utf8(w.into_inner().expect("in memory")).expect("utf-8")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(arch: &str, strategy: &str, mse: f64) -> Row {
        Row {
            arch: arch.into(),
            strategy: strategy.into(),
            run: format!("runs/{arch}-{strategy}"),
            count: 10,
            slope: Some(0.5),
            pearson_r: None,
            bias_deg: Some(0.1),
            mse_deg2: mse,
            rmse_deg: mse.sqrt(),
            mae_deg: 1.0,
            collapsed: false,
            saliency: None,
            saliency_roi: None,
            saliency_sd: None,
            saliency_roi_sd: None,
            saliency_images: None,
        }
    }

    #[test]
    fn best_mse_per_arch_is_bold_and_missing_cells_are_dashes() {
        let rows = vec![
            row("pilotnet", "source", 4.0),
            row("pilotnet", "finetuned", 1.0),
            row("resnet18", "source", 9.0),
        ];
        let md = markdown(&rows);
        assert!(
            md.contains("| PilotNet | finetuned | 0.5000 | — | **1.000** |"),
            "{md}"
        );
        assert!(
            md.contains("| PilotNet | source | 0.5000 | — | 4.000 |"),
            "{md}"
        );
        assert!(
            md.contains("| ResNet-18 | source | 0.5000 | — | **9.000** |"),
            "{md}"
        );
        let c = csv(&rows);
        assert!(
            c.lines()
                .nth(1)
                .unwrap()
                .starts_with("PilotNet,source,0.5000,,4.000,2.000,,,,,,,0.100,no"),
            "{c}"
        );
    }

    /// Table I of a full experiment on fixed numbers, as `table.md` and `table.csv` write it.
    #[test]
    fn table_snapshot() {
        let mut rows = Vec::new();
        for (k, arch) in ["pilotnet", "resnet18"].iter().enumerate() {
            for (j, strategy) in STRATEGIES.iter().enumerate() {
                let mut r = row(
                    arch,
                    strategy,
                    0.5 + (j as f64 - 1.5).powi(2) * (k + 1) as f64,
                );
                r.count = 412;
                r.pearson_r = Some(0.9 - 0.1 * j as f64);
                r.slope = Some(0.8 - 0.05 * j as f64);
                r.bias_deg = Some(-0.2 + 0.1 * j as f64);
                r.collapsed = k == 1 && j == 0;
                if j != 3 {
                    r.saliency = Some([20.0 + j as f64, 60.0 - j as f64, 20.0]);
                    r.saliency_roi = Some([10.5, 80.25, 9.25]);
                    r.saliency_images = Some(100);
                }
                rows.push(r);
            }
        }
        insta::assert_snapshot!("table_md", markdown(&rows));
        insta::assert_snapshot!("table_csv", csv(&rows));
    }
}
