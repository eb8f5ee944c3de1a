//! What a finished study says: its table, the constant predictor's MSE, the files written
//! and where the report is.

use std::path::Path;

/// The summary of the study `results` written to `out` in `minutes` (lines, each ending in a
/// newline).
pub fn results_summary(results: &steerlab_study::Results, out: &Path, minutes: f64) -> String {
    format!(
        "{}\nconstant predictor (target train mean) on the test set: MSE {:.3} deg²\n\
         wrote {}/results.json, table.md, table.csv in {minutes:.1} min\nreport: {}\n",
        steerlab_report::table::markdown(&results.rows),
        results.constant_baseline_mse_deg2,
        out.display(),
        out.join("report/index.html").display()
    )
}
