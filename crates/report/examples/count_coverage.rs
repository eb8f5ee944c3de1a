//! Coverage and power of the interventions-per-km interval (route-cluster sums,
//! `steerlab_report::driving::compare_drives`) on simulated over-dispersed counts
//! (`interval::counts`): per case (routes, regime) and replicate count, the share of null
//! studies for which no difference is claimed, the share with no intervention at all, and the
//! power when B needs half and a quarter of A's interventions. The count table of
//! docs/statistics.md; with `--rust`, the rows as `COUNT_COVERAGE`'s source.
//!
//! ```text
//! cargo run --release -p steerlab-report --example count_coverage [--rust]
//! ```

use steerlab_report::interval::counts::{COUNT_SCENARIOS, ROUTE_KM, STUDIES, row_seed};

fn main() {
    let rust = std::env::args().any(|a| a == "--rust");
    println!(
        "{STUDIES} simulated studies per row; routes of {ROUTE_KM} km, negative-binomial drives; 95 % intervals"
    );
    println!("| case | routes | seeds | coverage of 0 | all zero | power at ½ the rate | at ¼ |");
    println!("|---|---|---|---|---|---|---|");
    let mut src = Vec::new();
    for (k, sc) in COUNT_SCENARIOS.iter().enumerate() {
        for seeds in [3, 5] {
            let c = sc.coverage(seeds, STUDIES, row_seed(k, seeds));
            println!("{}", c.markdown_row());
            src.push(format!(
                "    row({}, {seeds}, Regime::{:?}, {:?}, {:?}, {:?}, {:?}),",
                sc.routes, sc.regime, c.coverage, c.all_zero, c.power_half, c.power_quarter
            ));
        }
    }
    if rust {
        println!("{}", src.join("\n"));
    }
}
