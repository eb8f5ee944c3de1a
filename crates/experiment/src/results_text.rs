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
    ) + &budget_check(out, minutes)
}

/// For a `--time-budget` run: the predicted wall time of the counts it chose beside the
/// measured one, so a user sees how far the prediction was off on this machine (empty for
/// other runs).
fn budget_check(out: &Path, minutes: f64) -> String {
    let path = out.join(crate::replicate_budget::CHOICE_FILE);
    let Ok(choice) = crate::jobs::read_json::<crate::replicate_budget::BudgetChoice>(&path) else {
        return String::new();
    };
    let predicted = choice.predicted_s / 60.0;
    format!(
        "--time-budget: {predicted:.1} min predicted for these replicates, {minutes:.1} min \
         measured (this invocation; {:+.0} %)\n",
        (minutes / predicted - 1.0) * 100.0
    )
}
