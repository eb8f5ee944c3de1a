//! Compares two study folders of the same test set cell by cell, seed-paired (study B's model
//! of seed *s* against study A's): the test MSE, the six region shares and the closed-loop
//! interventions per km with the findings' 95 % intervals
//! (`steerlab_report::findings::compare_studies`). This is how the default
//! `precision = "auto"` (bf16-mixed training on CPUs with native bfloat16) was checked against
//! fp32 (docs/conventions.md).
//!
//! ```text
//! cargo run --release -p steerlab-report --example compare_studies -- A_DIR B_DIR
//! ```

use std::path::PathBuf;

use steerlab_report::findings::{compare_studies, comparison_markdown};

fn main() -> anyhow::Result<()> {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [a, b] = args.as_slice() else {
        anyhow::bail!("usage: compare_studies A_DIR B_DIR (two experiment folders)");
    };
    let cells = compare_studies(a, b)?;
    if cells.is_empty() {
        anyhow::bail!(
            "{} and {} have no (architecture, strategy) cell in common",
            a.display(),
            b.display()
        );
    }
    println!("A = {}, B = {}\n", a.display(), b.display());
    print!("{}", comparison_markdown(&cells));
    let n = cells.len();
    let mse = cells
        .iter()
        .filter(|c| !c.mse.interval.contains_zero())
        .count();
    let shares: usize = cells
        .iter()
        .map(|c| c.shares.len() + c.shares_roi.len())
        .sum();
    let sig: usize = cells
        .iter()
        .flat_map(|c| c.shares.iter().chain(&c.shares_roi))
        .filter(|s| !s.interval.contains_zero())
        .count();
    let drives: Vec<_> = cells.iter().filter_map(|c| c.drive.as_ref()).collect();
    let drive_sig = drives
        .iter()
        .filter(|d| !d.interval.contains_zero())
        .count();
    println!(
        "\n{mse} of {n} MSE differences, {sig} of {shares} share differences and {drive_sig} of {} interventions/km differences are significant (unadjusted, 95 % each; about 5 % are expected by chance when nothing differs).",
        drives.len()
    );
    Ok(())
}
