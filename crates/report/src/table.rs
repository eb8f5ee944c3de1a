//! Table I of the paper from typed cells: Markdown (`table.md`), CSV (`table.csv`) and the HTML
//! report's table all render the same [`Cell`]s.

use steerlab_study::Row;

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

/// The column of the MSE, the one marked best per architecture.
pub const MSE_COLUMN: usize = 4;

/// One cell of Table I.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// As displayed: a number at its column's precision, a name, `yes`/`no`, or `—` for a
    /// value not computed.
    pub text: String,
    /// Whether the value is absent ("—" in Markdown and HTML, empty in CSV).
    pub missing: bool,
    /// The lowest MSE of its architecture (bold).
    pub best: bool,
}

impl Cell {
    fn text(s: impl Into<String>) -> Self {
        Cell {
            text: s.into(),
            missing: false,
            best: false,
        }
    }

    fn number(v: Option<f64>, digits: usize) -> Self {
        match v {
            Some(v) => Cell::text(format!("{v:.digits$}")),
            None => Cell {
                text: "—".into(),
                missing: true,
                best: false,
            },
        }
    }
}

/// Table I's cells, one `Vec` per row in the rows' order.
pub fn cells(rows: &[Row]) -> Vec<Vec<Cell>> {
    rows.iter()
        .map(|r| {
            let share = |s: Option<[f64; 3]>, k: usize| Cell::number(s.map(|s| s[k]), 1);
            let best = rows
                .iter()
                .filter(|o| o.arch == r.arch)
                .all(|o| o.mse_deg2 >= r.mse_deg2);
            let mut mse = Cell::number(Some(r.mse_deg2), 3);
            mse.best = best;
            vec![
                Cell::text(r.arch.display_name()),
                Cell::text(r.strategy.as_str()),
                Cell::number(r.slope, 4),
                Cell::number(r.pearson_r, 4),
                mse,
                Cell::number(Some(r.rmse_deg), 3),
                share(r.saliency, 0),
                share(r.saliency, 1),
                share(r.saliency, 2),
                share(r.saliency_roi, 0),
                share(r.saliency_roi, 1),
                share(r.saliency_roi, 2),
                Cell::number(r.bias_deg, 3),
                Cell::text(if r.collapsed { "yes" } else { "no" }),
            ]
        })
        .collect()
}

/// Table I as Markdown; the lowest MSE per architecture in bold.
pub fn markdown(rows: &[Row]) -> String {
    let mut s = format!(
        "| {} |\n|{}|\n",
        HEADERS.join(" | "),
        vec!["---"; HEADERS.len()].join("|")
    );
    for row in cells(rows) {
        let c: Vec<String> = row
            .into_iter()
            .map(|c| {
                if c.best {
                    format!("**{}**", c.text)
                } else {
                    c.text
                }
            })
            .collect();
        s += &format!("| {} |\n", c.join(" | "));
    }
    s
}

/// Table I as CSV (machine-readable numbers, empty cells for "not computed").
pub fn csv(rows: &[Row]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(HEADERS).expect("in memory");
    for row in cells(rows) {
        let c: Vec<String> = row
            .into_iter()
            .map(|c| if c.missing { String::new() } else { c.text })
            .collect();
        w.write_record(&c).expect("in memory");
    }
    String::from_utf8(w.into_inner().expect("in memory")).expect("utf-8")
}

#[cfg(test)]
mod tests {
    use super::*;

    use steerlab_spec::Arch;
    use steerlab_study::Strategy;

    fn row(arch: Arch, strategy: Strategy, mse: f64) -> Row {
        Row {
            arch,
            strategy,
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
            row(Arch::PilotNet, Strategy::Source, 4.0),
            row(Arch::PilotNet, Strategy::Finetuned, 1.0),
            row(Arch::ResNet18, Strategy::Source, 9.0),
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
        for (k, &arch) in Arch::ALL.iter().enumerate() {
            for (j, &strategy) in Strategy::ALL.iter().enumerate() {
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
