//! Table I of the paper from typed cells: Markdown (`table.md`), CSV (`table.csv`) and the HTML
//! report's table all render the same [`Cell`]s. Every number is the mean ± sample standard
//! deviation over the cell's training seeds, with the seed count per row; the CSV also has
//! every seed's value.

use steerlab_study::{Row, SeedRow, Summary};

/// Column headers of the Markdown and HTML table.
pub const HEADERS: [&str; 17] = [
    "Model",
    "Strategy",
    "Seeds (n)",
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
    "Autonomy %",
    "Interventions/km",
    "Collapsed",
];

/// The column of the MSE, the one marked best (lowest mean over seeds) per architecture.
pub const MSE_COLUMN: usize = 5;

/// One numeric column of Table I: its CSV name, display precision and per-seed value.
struct Metric {
    csv: &'static str,
    digits: usize,
    value: fn(&SeedRow) -> Option<f64>,
}

/// The numeric columns after "Seeds (n)", in [`HEADERS`] order (Collapsed is not one).
const METRICS: [Metric; 13] = [
    Metric {
        csv: "slope",
        digits: 4,
        value: |s| s.slope,
    },
    Metric {
        csv: "pearson_r",
        digits: 4,
        value: |s| s.pearson_r,
    },
    Metric {
        csv: "mse_deg2",
        digits: 3,
        value: |s| Some(s.mse_deg2),
    },
    Metric {
        csv: "rmse_deg",
        digits: 3,
        value: |s| Some(s.rmse_deg),
    },
    Metric {
        csv: "left_pct",
        digits: 1,
        value: |s| s.saliency.map(|v| v[0]),
    },
    Metric {
        csv: "center_pct",
        digits: 1,
        value: |s| s.saliency.map(|v| v[1]),
    },
    Metric {
        csv: "right_pct",
        digits: 1,
        value: |s| s.saliency.map(|v| v[2]),
    },
    Metric {
        csv: "left_roi_pct",
        digits: 1,
        value: |s| s.saliency_roi.map(|v| v[0]),
    },
    Metric {
        csv: "center_roi_pct",
        digits: 1,
        value: |s| s.saliency_roi.map(|v| v[1]),
    },
    Metric {
        csv: "right_roi_pct",
        digits: 1,
        value: |s| s.saliency_roi.map(|v| v[2]),
    },
    Metric {
        csv: "bias_deg",
        digits: 3,
        value: |s| s.bias_deg,
    },
    Metric {
        csv: "autonomy_pct",
        digits: 1,
        value: |s| s.autonomy_pct,
    },
    Metric {
        csv: "interventions_per_km",
        digits: 2,
        value: |s| s.interventions_per_km,
    },
];

/// One cell of Table I.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// As displayed: `mean ± sd` over seeds at its column's precision (the mean alone for one
    /// seed), with ` (n=k)` appended when fewer seeds than the row's have the value; a name;
    /// `yes`/`no` (or `k of n` seeds collapsed); or `—` for a value not computed.
    pub text: String,
    /// Mean, sd and n over seeds of a numeric cell (`None` for text cells and missing values).
    pub summary: Option<Summary>,
    /// Whether the value is absent ("—" in Markdown and HTML).
    pub missing: bool,
    /// The lowest mean MSE of its architecture (bold).
    pub best: bool,
}

impl Cell {
    fn text(s: impl Into<String>) -> Self {
        Cell {
            text: s.into(),
            summary: None,
            missing: false,
            best: false,
        }
    }

    fn number(s: Option<Summary>, digits: usize, row_n: usize) -> Self {
        match s {
            Some(s) => Cell {
                text: mean_sd(s, digits, row_n),
                summary: Some(s),
                missing: false,
                best: false,
            },
            None => Cell {
                text: "—".into(),
                summary: None,
                missing: true,
                best: false,
            },
        }
    }
}

/// `mean ± sd` at `digits` (the mean alone without an sd), with ` (n=k)` when `k` differs from
/// the row's seed count `row_n`.
pub fn mean_sd(s: Summary, digits: usize, row_n: usize) -> String {
    let mut t = match s.sd {
        Some(sd) => format!("{:.digits$} ± {sd:.digits$}", s.mean),
        None => format!("{:.digits$}", s.mean),
    };
    if s.n != row_n {
        t += &format!(" (n={})", s.n);
    }
    t
}

fn mean_mse(r: &Row) -> f64 {
    r.summary(|s| Some(s.mse_deg2))
        .map_or(f64::INFINITY, |s| s.mean)
}

/// Table I's cells, one `Vec` per row in the rows' order, in [`HEADERS`] order: every number
/// is the mean ± sample sd over the row's seeds, and "Seeds (n)" their count.
pub fn cells(rows: &[Row]) -> Vec<Vec<Cell>> {
    rows.iter()
        .map(|r| {
            let n = r.seeds.len();
            let best = n > 0
                && rows
                    .iter()
                    .filter(|o| o.arch == r.arch)
                    .all(|o| mean_mse(o) >= mean_mse(r));
            let strategy = if r.strategy.is_papers() {
                r.strategy.to_string()
            } else {
                format!("{} {BEYOND_PAPER_MARK}", r.strategy)
            };
            let mut c = vec![
                Cell::text(r.arch.display_name()),
                Cell::text(strategy),
                Cell::text(n.to_string()),
            ];
            for m in &METRICS {
                c.push(Cell::number(r.summary(m.value), m.digits, n));
            }
            c[MSE_COLUMN].best = best;
            let collapsed = r.seeds.iter().filter(|s| s.collapsed).count();
            c.push(Cell::text(match (collapsed, n) {
                (0, _) => "no".to_string(),
                (k, n) if k == n => "yes".to_string(),
                (k, n) => format!("{k} of {n}"),
            }));
            c
        })
        .collect()
}

/// The mark of a strategy beyond the paper's four in Table I (its footnote says what it is).
pub const BEYOND_PAPER_MARK: &str = "†";

/// The footnote of [`BEYOND_PAPER_MARK`].
pub const BEYOND_PAPER_NOTE: &str = "† Beyond the paper: the field's domain-adaptation baselines (joint training; Deep CORAL, DANN and AdaBN without target labels; L2-SP fine-tuning), trained, tested, explained and driven exactly like the paper's four strategies.";

/// Table I as Markdown: mean ± sd over seeds per cell, n per row, the lowest mean MSE per
/// architecture in bold; a footnote when rows beyond the paper are present.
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
    if rows.iter().any(|r| !r.strategy.is_papers()) {
        s += &format!("\n{BEYOND_PAPER_NOTE}\n");
    }
    if let Some(note) = shares_note(rows) {
        s += &format!("\n{note}\n");
    }
    s
}

/// The note on the saliency shares' images: per architecture, the fewest and most test
/// images a model's shares are averaged over (those whose lane lines were trusted; the
/// others are excluded and counted in each model's `saliency.json`).
fn shares_note(rows: &[Row]) -> Option<String> {
    let mut parts = Vec::new();
    for arch in steerlab_spec::Arch::ALL {
        let n: Vec<usize> = rows
            .iter()
            .filter(|r| r.arch == arch)
            .flat_map(|r| &r.seeds)
            .filter_map(|s| s.saliency_images)
            .collect();
        if let (Some(lo), Some(hi)) = (n.iter().min(), n.iter().max()) {
            let range = if lo == hi {
                lo.to_string()
            } else {
                format!("{lo}–{hi}")
            };
            parts.push(format!("{} {range}", arch.display_name()));
        }
    }
    (!parts.is_empty()).then(|| {
        format!(
            "Saliency shares: the mean over each model's test images whose two lane lines were detected and trusted; images per model: {} (the excluded ones are counted in each model's `saliency/saliency.json`).",
            parts.join(", ")
        )
    })
}

/// The seeds of all rows, in first-appearance order: the per-seed columns of [`csv`].
fn all_seeds(rows: &[Row]) -> Vec<u64> {
    let mut seeds = Vec::new();
    for s in rows.iter().flat_map(|r| &r.seeds) {
        if !seeds.contains(&s.seed) {
            seeds.push(s.seed);
        }
    }
    seeds
}

/// The header of [`csv`] for `seeds`.
fn csv_header(seeds: &[u64]) -> Vec<String> {
    let mut h: Vec<String> = ["model", "strategy", "arch", "n_seeds", "seeds"]
        .map(String::from)
        .to_vec();
    for m in &METRICS {
        h.push(format!("{}_mean", m.csv));
        h.push(format!("{}_sd", m.csv));
        h.extend(seeds.iter().map(|s| format!("{}_seed{s}", m.csv)));
    }
    h.push("collapsed_seeds".into());
    h.extend(seeds.iter().map(|s| format!("collapsed_seed{s}")));
    h
}

/// Table I as CSV, one row per (architecture, strategy), for a data frame
/// (`pandas.read_csv("table.csv")`). Columns:
///
/// - `model` (display name, e.g. `ResNet-18`), `strategy`, `arch` (`pilotnet`, `resnet18`),
///   `n_seeds`, `seeds` (the row's seeds joined by `;`, e.g. `1;2;3`);
/// - per metric — `slope`, `pearson_r`, `mse_deg2`, `rmse_deg`, `left_pct`, `center_pct`,
///   `right_pct` (saliency shares over the whole image, %), `left_roi_pct`, `center_roi_pct`,
///   `right_roi_pct` (inside the road ROI, %), `bias_deg` — the columns `<metric>_mean`,
///   `<metric>_sd` (sample sd over seeds; empty for one seed) and `<metric>_seed<s>` for every
///   seed `s` of any row (empty where the row has no such seed or the value was not
///   computed), at the Markdown table's precision;
/// - `collapsed_seeds` (how many seeds' predictions collapsed) and `collapsed_seed<s>`
///   (`yes`/`no`).
///
/// The metrics keep the meaning of the Markdown columns (Slope is the least-squares slope of
/// prediction on truth, the paper's "Correlation").
pub fn csv(rows: &[Row]) -> String {
    let seeds = all_seeds(rows);
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(csv_header(&seeds)).expect("in memory");
    for r in rows {
        let mut c: Vec<String> = vec![
            r.arch.display_name().into(),
            r.strategy.as_str().into(),
            r.arch.to_string(),
            r.seeds.len().to_string(),
            r.seeds
                .iter()
                .map(|s| s.seed.to_string())
                .collect::<Vec<_>>()
                .join(";"),
        ];
        let fmt = |v: Option<f64>, d: usize| v.map_or(String::new(), |v| format!("{v:.d$}"));
        for m in &METRICS {
            let s = r.summary(m.value);
            c.push(fmt(s.map(|s| s.mean), m.digits));
            c.push(fmt(s.and_then(|s| s.sd), m.digits));
            for seed in &seeds {
                let v = r.seeds.iter().find(|s| s.seed == *seed).and_then(m.value);
                c.push(fmt(v, m.digits));
            }
        }
        c.push(r.seeds.iter().filter(|s| s.collapsed).count().to_string());
        for seed in &seeds {
            c.push(
                r.seeds
                    .iter()
                    .find(|s| s.seed == *seed)
                    .map_or("", |s| if s.collapsed { "yes" } else { "no" })
                    .into(),
            );
        }
        w.write_record(&c).expect("in memory");
    }
    String::from_utf8(w.into_inner().expect("in memory")).expect("utf-8")
}

#[cfg(test)]
mod tests {
    use super::*;

    use steerlab_spec::Arch;
    use steerlab_study::Strategy;

    fn seed_row(seed: u64, mse: f64) -> SeedRow {
        SeedRow {
            seed,
            run: format!("runs/x/seed-{seed}"),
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
            autonomy_pct: None,
            interventions_per_km: None,
            drive_routes: Vec::new(),
        }
    }

    fn row(arch: Arch, strategy: Strategy, mse: &[f64]) -> Row {
        Row {
            arch,
            strategy,
            seeds: mse
                .iter()
                .enumerate()
                .map(|(i, &m)| {
                    let mut s = seed_row(i as u64 + 1, m);
                    s.run = format!("runs/{arch}-{strategy}/seed-{}", i + 1);
                    s
                })
                .collect(),
        }
    }

    #[test]
    fn best_mse_per_arch_is_bold_and_missing_cells_are_dashes() {
        let rows = vec![
            row(Arch::PilotNet, Strategy::Source, &[4.0]),
            row(Arch::PilotNet, Strategy::Finetuned, &[1.0]),
            row(Arch::ResNet18, Strategy::Source, &[9.0]),
        ];
        let md = markdown(&rows);
        // One seed: the value alone, n = 1.
        assert!(
            md.contains("| PilotNet | finetuned | 1 | 0.5000 | — | **1.000** |"),
            "{md}"
        );
        assert!(
            md.contains("| PilotNet | source | 1 | 0.5000 | — | 4.000 |"),
            "{md}"
        );
        assert!(
            md.contains("| ResNet-18 | source | 1 | 0.5000 | — | **9.000** |"),
            "{md}"
        );
    }

    #[test]
    fn cells_are_mean_sd_over_seeds_with_n() {
        let mut r = row(Arch::PilotNet, Strategy::Finetuned, &[0.6, 0.7, 0.8]);
        // Saliency of two seeds only: the cell says n=2.
        r.seeds[0].saliency = Some([20.0, 60.0, 20.0]);
        r.seeds[1].saliency = Some([22.0, 56.0, 22.0]);
        r.seeds[2].collapsed = true;
        let c = &cells(std::slice::from_ref(&r))[0];
        assert_eq!(c[2].text, "3");
        assert_eq!(c[MSE_COLUMN].text, "0.700 ± 0.100");
        let s = c[MSE_COLUMN].summary.unwrap();
        assert!((s.mean - 0.7).abs() < 1e-12 && s.n == 3);
        assert!((s.sd.unwrap() - 0.1).abs() < 1e-12);
        assert!(c[MSE_COLUMN].best);
        assert_eq!(c[7].text, "21.0 ± 1.4 (n=2)");
        assert_eq!(c[8].text, "58.0 ± 2.8 (n=2)");
        assert!(c[10].missing && c[10].summary.is_none());
        assert_eq!(c[16].text, "1 of 3");
        // No drives: the driving columns are missing.
        assert!(c[14].missing && c[15].missing);
        let md = markdown(&[r]);
        assert!(
            md.contains("| PilotNet | finetuned | 3 | 0.5000 ± 0.0000 | — | **0.700 ± 0.100** | "),
            "{md}"
        );
    }

    #[test]
    fn rows_beyond_the_paper_are_marked_and_explained() {
        let rows = vec![
            row(Arch::PilotNet, Strategy::Source, &[4.0]),
            row(Arch::PilotNet, Strategy::Coral, &[3.0]),
        ];
        let md = markdown(&rows);
        assert!(md.contains("| coral † |"), "{md}");
        assert!(md.contains("| source |"), "{md}");
        assert!(md.ends_with(&format!("{BEYOND_PAPER_NOTE}\n")), "{md}");
        let paper_only = markdown(&rows[..1]);
        assert!(!paper_only.contains('†'), "{paper_only}");
        // The CSV keeps the plain names (a data frame's key).
        assert!(csv(&rows).contains(",coral,"));
    }

    #[test]
    fn csv_has_mean_sd_and_per_seed_columns() {
        let mut rows = vec![
            row(Arch::PilotNet, Strategy::Source, &[4.0, 5.0]),
            row(Arch::PilotNet, Strategy::Finetuned, &[1.0]),
        ];
        rows[0].seeds[1].collapsed = true;
        let text = csv(&rows);
        let mut r = ::csv::Reader::from_reader(text.as_bytes());
        let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
        let col = |name: &str| {
            h.iter()
                .position(|c| c == name)
                .unwrap_or_else(|| panic!("no column {name} in {h:?}"))
        };
        let recs: Vec<::csv::StringRecord> = r.records().map(Result::unwrap).collect();
        assert_eq!(recs.len(), 2);
        let get = |i: usize, name: &str| recs[i][col(name)].to_string();
        assert_eq!(get(0, "model"), "PilotNet");
        assert_eq!(get(0, "arch"), "pilotnet");
        assert_eq!(get(0, "seeds"), "1;2");
        assert_eq!(get(0, "n_seeds"), "2");
        assert_eq!(get(0, "mse_deg2_mean"), "4.500");
        assert_eq!(get(0, "mse_deg2_sd"), "0.707");
        assert_eq!(get(0, "mse_deg2_seed1"), "4.000");
        assert_eq!(get(0, "mse_deg2_seed2"), "5.000");
        assert_eq!(get(0, "collapsed_seeds"), "1");
        assert_eq!(get(0, "collapsed_seed2"), "yes");
        // One seed: no sd, no value for a seed it does not have.
        assert_eq!(get(1, "mse_deg2_sd"), "");
        assert_eq!(get(1, "mse_deg2_seed2"), "");
        assert_eq!(get(1, "pearson_r_mean"), "");
        assert_eq!(get(1, "collapsed_seed2"), "");
        // Every record has the header's width.
        assert!(recs.iter().all(|r| r.len() == h.len()));
    }

    /// Table I of a full three-seed experiment on fixed numbers, as `table.md` and
    /// `table.csv` write it.
    #[test]
    fn table_snapshot() {
        let mut rows = Vec::new();
        for (k, &arch) in Arch::ALL.iter().enumerate() {
            for (j, &strategy) in Strategy::PAPER.iter().enumerate() {
                let base = 0.5 + (j as f64 - 1.5).powi(2) * (k + 1) as f64;
                let mut r = row(arch, strategy, &[base, base * 1.1, base * 0.85]);
                for (i, s) in r.seeds.iter_mut().enumerate() {
                    let e = i as f64 * 0.01;
                    s.count = 412;
                    s.pearson_r = Some(0.9 - 0.1 * j as f64 - e);
                    s.slope = Some(0.8 - 0.05 * j as f64 + e);
                    s.bias_deg = Some(-0.2 + 0.1 * j as f64 + e);
                    s.collapsed = k == 1 && j == 0 && i == 0;
                    if j != 3 {
                        s.saliency =
                            Some([20.0 + j as f64 + i as f64, 60.0 - j as f64 - i as f64, 20.0]);
                        s.saliency_roi = Some([10.5, 80.25, 9.25]);
                        s.saliency_images = Some(34);
                    }
                }
                rows.push(r);
            }
        }
        insta::assert_snapshot!("table_md", markdown(&rows));
        insta::assert_snapshot!("table_csv", csv(&rows));
    }
}
