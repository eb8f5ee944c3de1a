//! Coverage and power of the seed-paired interval (`steerlab_report::interval`) on simulated
//! studies: skewed per-frame squared errors, 20 AR(1)-correlated test blocks, per-seed
//! training effects and a strategy × block interaction, with a true difference of 0 (coverage)
//! and of 1, 2 and 4 sd of the per-seed paired difference (power).
//!
//! ```text
//! cargo run -p steerlab-report --example interval_coverage [STUDIES]
//! ```

use steerlab_report::interval::simulation::{self, BLOCKS, FRAMES, RHO};

fn main() {
    let studies: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().expect("STUDIES: a number"))
        .unwrap_or(1000);
    println!(
        "{studies} simulated studies per row; {BLOCKS} test blocks of {}–{} frames, AR(1) ρ = {RHO}; 95 % intervals",
        FRAMES.0, FRAMES.1
    );
    println!("| seeds | coverage of 0 | power at 1 sd | 2 sd | 4 sd | mean MDD (80 %) |");
    println!("|---|---|---|---|---|---|");
    for (seeds, seed) in [(3, 14), (5, 15)] {
        let c = simulation::coverage(seeds, studies, &[1.0, 2.0, 4.0], seed);
        println!("{}", c.markdown_row());
    }
    println!(
        "sd: the sd of the per-seed paired difference (√ of the mean within-study variance of d_s); power: share of studies whose interval excludes 0 when B's per-frame squared errors are shifted by that many sd."
    );
}
