//! The side × look ablation ([`steerlab_study::shift`]): Table A (every model's test MSE and
//! autonomy in the four worlds of driving side × look), its findings (how much of the
//! right-hand → left-hand gap is geometry and how much appearance, how much of each mirroring
//! closes, whether fine-tuning is still needed once the geometry matches), each a contrast of
//! per-world MSEs with a seed-paired interval over seeds and routes, and the 2 × 2 figure per
//! architecture.
//!
//! Every contrast is `Σ_k c_k · MSE(strategy_k, world_k)` with coefficients ±1, computed per
//! seed and per route (the worlds share their road seeds, so route *k* is the same road,
//! mirrored, in every world) and given to [`BlockSums`]: a route is the block, a seed the
//! unit of training randomness, exactly like the Table I comparisons.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use steerlab_data::Split;
use steerlab_spec::Arch;
use steerlab_spec::run::files as run_files;
use steerlab_study::{Results, ShiftRow, Strategy, Summary, World};

use crate::budget::mean_interval;
use crate::canvas::{self, DrawContext, Swatch};
use crate::error::{ReportError, Result};
use crate::findings::verdict;
use crate::interval::{BlockSums, PairedInterval};
use crate::palette;
use crate::study::{open_data, read_predictions};
use crate::table::mean_sd;
use crate::validate::{finite, non_empty};

/// The rows of `arch` and `strategy` in Table A, by world.
fn cell(results: &Results, arch: Arch, strategy: Strategy, world: World) -> Option<&ShiftRow> {
    results
        .shift
        .iter()
        .find(|r| r.arch == arch && r.strategy == strategy && r.world == world)
}

/// The (architecture, strategy) pairs of Table A, in the results' order.
fn models(results: &Results) -> Vec<(Arch, Strategy)> {
    let mut out: Vec<(Arch, Strategy)> = Vec::new();
    for r in &results.shift {
        if !out.contains(&(r.arch, r.strategy)) {
            out.push((r.arch, r.strategy));
        }
    }
    out
}

/// `right-hand · us`: a world as a column header.
fn world_header(w: World) -> String {
    format!("{} · {}", w.side, w.look)
}

/// One table of Table A: a metric's mean ± sd over seeds per model (rows) and world
/// (columns).
#[derive(Debug, Clone, PartialEq)]
pub struct ShiftTable {
    /// `Test MSE (deg²)`, `Autonomy (%)`.
    pub title: &'static str,
    /// Column headers: Model, Strategy, then the worlds in [`World::ALL`]'s order.
    pub header: Vec<String>,
    /// One row per (architecture, strategy) of the ablation.
    pub rows: Vec<Vec<String>>,
}

/// What the worlds of Table A's columns are, in one sentence.
pub const WORLDS_NOTE: &str = "Worlds: right-hand · us is the source's world; left-hand · us changes the geometry only; left-hand · au is the target's world; right-hand · au changes the appearance only. Every model is evaluated on the same held-out routes in all four (the left-hand routes are the right-hand ones mirrored); mean ± sd over seeds. Constant predictor: always the target train split's mean angle, the MSE any model must beat.";

/// A metric of Table A: its title, its value of a seed's model, and the digits shown.
type Metric = (
    &'static str,
    fn(&steerlab_study::SeedRow) -> Option<f64>,
    usize,
);

/// Table A: the test MSE (deg²) of every model of the ablation in every world and, where the
/// models drove, the autonomy (%); each cell the mean ± sd over seeds.
pub fn tables(results: &Results) -> Vec<ShiftTable> {
    let ms = models(results);
    let mut header = vec!["Model".to_string(), "Strategy".to_string()];
    header.extend(World::ALL.iter().map(|&w| world_header(w)));
    let metrics: [Metric; 2] = [
        ("Test MSE (deg²)", |s| Some(s.mse_deg2), 3),
        ("Autonomy (%)", |s| s.autonomy_pct, 1),
    ];
    let mut out = Vec::new();
    for (title, f, digits) in metrics {
        let mut any = false;
        let mut rows: Vec<Vec<String>> = ms
            .iter()
            .map(|&(arch, strategy)| {
                let mut row = vec![arch.display_name().to_string(), strategy.to_string()];
                row.extend(World::ALL.iter().map(|&w| {
                    let text = cell(results, arch, strategy, w).and_then(|r| {
                        r.as_row()
                            .summary(f)
                            .map(|x: Summary| mean_sd(x, digits, r.seeds.len()))
                    });
                    any |= text.is_some();
                    text.unwrap_or_else(|| "–".into())
                }));
                row
            })
            .collect();
        if title.starts_with("Test MSE") && !results.shift_data.is_empty() {
            let mut row = vec!["–".to_string(), "constant predictor".to_string()];
            row.extend(World::ALL.iter().map(|&w| {
                results
                    .shift_data
                    .iter()
                    .find(|d| d.world == w)
                    .map_or("–".into(), |d| {
                        format!("{:.3}", d.constant_baseline_mse_deg2)
                    })
            }));
            rows.push(row);
        }
        if any {
            out.push(ShiftTable {
                title,
                header: header.clone(),
                rows,
            });
        }
    }
    out
}

/// `table_shift.md`: [`tables`] as Markdown.
pub fn markdown(results: &Results) -> String {
    let mut md = String::from("# Table A: the side × look ablation\n\n");
    for t in tables(results) {
        md += &format!(
            "## {}\n\n| {} |\n|{}\n",
            t.title,
            t.header.join(" | "),
            "---|".repeat(t.header.len())
        );
        for r in &t.rows {
            md += &format!("| {} |\n", r.join(" | "));
        }
        md += "\n";
    }
    md += WORLDS_NOTE;
    md += "\n";
    md
}

/// One term of a contrast: `coefficient × MSE(strategy, world)`.
type Term = (f64, Strategy, World);

/// Every model's per-route errors in every world, each `predictions.csv` read once.
struct Errors<'a> {
    dir: &'a Path,
    /// Per world: test frame → route (the block).
    routes: HashMap<World, BTreeMap<usize, u32>>,
    /// The routes of all worlds, ascending.
    keys: Vec<u32>,
    /// What was read, by (run, world).
    read: HashMap<(String, World), RouteErrors>,
}

impl<'a> Errors<'a> {
    /// Every world's routes, from its `.steer` file.
    fn new(dir: &'a Path, results: &Results) -> Result<Self> {
        let mut routes = HashMap::new();
        for d in &results.shift_data {
            let ds = open_data(dir, &d.data.path)?;
            let seq = ds.sequence_ids();
            let frames: BTreeMap<usize, u32> = ds
                .indices(Split::Test)
                .into_iter()
                .map(|i| (i, seq[i]))
                .collect();
            routes.insert(d.world, frames);
        }
        let mut keys: Vec<u32> = routes.values().flat_map(|m| m.values().copied()).collect();
        keys.sort_unstable();
        keys.dedup();
        Ok(Self {
            dir,
            routes,
            keys,
            read: HashMap::new(),
        })
    }

    /// Per route: (sum of squared errors, frames) of the model `run` in `world`.
    fn of(&mut self, run: &str, world: World) -> Result<RouteErrors> {
        let key = (run.to_string(), world);
        if let Some(e) = self.read.get(&key) {
            return Ok(e.clone());
        }
        let path = self
            .dir
            .join(run)
            .join(world.run_subdir())
            .join(run_files::PREDICTIONS);
        let p = read_predictions(&path)?;
        let map = self
            .routes
            .get(&world)
            .ok_or(ReportError::NoWorldData { world })?;
        let mut out = RouteErrors::new();
        for (k, &i) in p.index.iter().enumerate() {
            let Some(&route) = map.get(&i) else {
                return Err(ReportError::NotAWorldFrame {
                    path,
                    frame: i,
                    world,
                });
            };
            let e = out.entry(route).or_default();
            e.0 += (p.pred[k] - p.truth[k]).powi(2);
            e.1 += 1.0;
        }
        self.read.insert(key, out.clone());
        Ok(out)
    }
}

/// The seed-paired interval of the contrast `terms` of `arch`'s models, deg², over the seeds
/// every term's row has; `None` when a row is missing or no interval can be formed.
fn contrast(
    results: &Results,
    arch: Arch,
    terms: &[Term],
    errors: &mut Errors<'_>,
) -> Result<Option<PairedInterval>> {
    let mut rows = Vec::new();
    for &(_, s, w) in terms {
        let Some(r) = cell(results, arch, s, w) else {
            return Ok(None);
        };
        rows.push(r);
    }
    let seeds: Vec<u64> = rows[0]
        .seeds
        .iter()
        .map(|s| s.seed)
        .filter(|seed| rows.iter().all(|r| r.seeds.iter().any(|x| x.seed == *seed)))
        .collect();
    let mut per_seed = Vec::new();
    for seed in seeds {
        let mut per_term = Vec::new();
        for (&(c, _, w), r) in terms.iter().zip(&rows) {
            let run = &r.seeds.iter().find(|x| x.seed == seed).expect("paired").run;
            per_term.push((c, errors.of(run, w)?));
        }
        per_seed.push(per_term);
    }
    Ok(contrast_sums(&errors.keys, &per_seed).interval())
}

/// Per route: (sum of squared errors, frames).
type RouteErrors = BTreeMap<u32, (f64, f64)>;

/// The block sums of a contrast: for every seed, its terms as (coefficient, per-route
/// errors). Route `key`'s difference is `w · Σ_k c_k · MSE_k(route)` with `w` the route's
/// mean frame count over the terms; a route missing from a term is left out of that seed.
fn contrast_sums(keys: &[u32], per_seed: &[Vec<(f64, RouteErrors)>]) -> BlockSums {
    let mut sums = BlockSums::new(keys.len());
    for per_term in per_seed {
        let mut delta = vec![0.0; keys.len()];
        let mut weight = vec![0.0; keys.len()];
        for (b, key) in keys.iter().enumerate() {
            // A route's weight: its frames (the same in every world, up to selection ties).
            let n: Vec<f64> = per_term
                .iter()
                .map(|(_, m)| m.get(key).map_or(0.0, |x| x.1))
                .collect();
            if n.contains(&0.0) {
                continue;
            }
            let w = n.iter().sum::<f64>() / n.len() as f64;
            weight[b] = w;
            delta[b] = per_term
                .iter()
                .map(|(c, m)| {
                    let (sq, frames) = m[key];
                    c * w * sq / frames
                })
                .sum();
        }
        sums.push_seed(delta, weight);
    }
    sums
}

/// `+0.123 [+0.050, +0.196] deg², significant`.
fn stated(i: &PairedInterval) -> String {
    format!(
        "{:+.3} [{:+.3}, {:+.3}] deg², {}",
        i.diff,
        i.ci95[0],
        i.ci95[1],
        verdict(i)
    )
}

/// `over 3 seeds and 8 routes`.
fn over(i: &PairedInterval) -> String {
    crate::findings::over(i, "routes")
}

/// `a`'s share of the gap `b` as a percentage followed by `what` (`42 % of the gap`), only
/// when `b`'s interval excludes 0: a share of a gap that may be nothing is not stated.
fn share(a: f64, b: &PairedInterval, what: &str) -> String {
    if !b.significant() || b.diff.abs() < 1e-12 {
        "no share: the gap itself is not significant".into()
    } else {
        format!("{:.0} % {what}", 100.0 * a / b.diff)
    }
}

const RU: World = World::ALL[0];
const LU: World = World::ALL[1];
const LA: World = World::ALL[2];

/// The ablation's questions, named before any result.
pub const QUESTIONS: [&str; 4] = [
    "(Side × look ablation) How much of the right-hand → left-hand gap of the right-hand model is geometry (right-hand · us → left-hand · us) and how much appearance (left-hand · us → left-hand · au)?",
    "(Side × look ablation) How much of the geometry gap does mirroring close?",
    "(Side × look ablation) How much of the appearance gap does mirroring close?",
    "(Side × look ablation) Is fine-tuning still needed once the geometry matches?",
];

/// The ablation's findings of every architecture: (question, sentence) pairs and the number of
/// intervals drawn. Empty without Table A rows.
pub fn findings(dir: &Path, results: &Results) -> Result<(Vec<(String, String)>, usize)> {
    let mut out = Vec::new();
    if results.shift.is_empty() {
        return Ok((out, 0));
    }
    let mut errors = Errors::new(dir, results)?;
    let mut c = Contrasts {
        results,
        errors: &mut errors,
        drawn: 0,
    };
    let (src, flip, ftf) = (SRC, FLIP, FTF);
    for &arch in &results.config.archs {
        let model = arch.display_name();
        let geometry = c.of(arch, &[(1.0, src, LU), (-1.0, src, RU)])?;
        let appearance = c.of(arch, &[(1.0, src, LA), (-1.0, src, LU)])?;
        let total = c.of(arch, &[(1.0, src, LA), (-1.0, src, RU)])?;
        out.extend(gap_finding(model, geometry, appearance, total));
        let closed = c.of(arch, &[(1.0, flip, LU), (-1.0, src, LU)])?;
        let residual = c.of(arch, &[(1.0, flip, LU), (-1.0, src, RU)])?;
        out.extend(geometry_finding(model, geometry, closed, residual));
        let app_flip = c.of(arch, &[(1.0, flip, LA), (-1.0, flip, LU)])?;
        let app_closed = c.of(
            arch,
            &[
                (1.0, flip, LA),
                (-1.0, flip, LU),
                (-1.0, src, LA),
                (1.0, src, LU),
            ],
        )?;
        out.extend(appearance_finding(model, appearance, app_flip, app_closed));
        let ft = c.of(arch, &[(1.0, ftf, LA), (-1.0, flip, LA)])?;
        let ft_us = c.of(arch, &[(1.0, ftf, LU), (-1.0, flip, LU)])?;
        out.extend(ft.map(|f| fine_tuning_finding(model, f, ft_us)));
    }
    let routes = results.config.ablation.routes.road_seeds.len();
    if let Some(note) = crate::findings::few_blocks_note("ablation's route set", routes) {
        for (_, text) in &mut out {
            *text += &format!(" Warning: {note}");
        }
    }
    Ok((out, c.drawn))
}

/// The contrasts of [`findings`], counting the intervals drawn.
struct Contrasts<'r, 'e, 'a> {
    results: &'r Results,
    errors: &'e mut Errors<'a>,
    drawn: usize,
}

impl Contrasts<'_, '_, '_> {
    /// [`contrast`] of `arch`'s models.
    fn of(&mut self, arch: Arch, terms: &[Term]) -> Result<Option<PairedInterval>> {
        let r = contrast(self.results, arch, terms, self.errors)?;
        self.drawn += usize::from(r.is_some());
        Ok(r)
    }
}

const SRC: Strategy = Strategy::Source;
const FLIP: Strategy = Strategy::SourceFlipped;
const FTF: Strategy = Strategy::FinetunedFlipped;

/// Question 1: the right-hand → left-hand gap split into geometry and appearance.
fn gap_finding(
    model: &str,
    geometry: Option<PairedInterval>,
    appearance: Option<PairedInterval>,
    total: Option<PairedInterval>,
) -> Option<(String, String)> {
    let (g, a, t) = (geometry?, appearance?, total?);
    let src = SRC;
    Some((
        QUESTIONS[0].to_string(),
        format!(
            "{model}: from right-hand · us to left-hand · au the {src} model's test MSE changes by {}; the geometry (right-hand · us → left-hand · us) by {} ({}), the appearance (left-hand · us → au) by {} ({}); seed-paired contrasts {}.",
            stated(&t),
            stated(&g),
            share(g.diff, &t, "of the gap"),
            stated(&a),
            share(a.diff, &t, "of the gap"),
            over(&t)
        ),
    ))
}

/// Question 2: how much of the geometry gap mirroring closes.
fn geometry_finding(
    model: &str,
    geometry: Option<PairedInterval>,
    closed: Option<PairedInterval>,
    residual: Option<PairedInterval>,
) -> Option<(String, String)> {
    let (g, cl, res) = (geometry?, closed?, residual?);
    let (src, flip) = (SRC, FLIP);
    Some((
        QUESTIONS[1].to_string(),
        format!(
            "{model}: in the left-hand · us world, {flip} − {src} is {}; {}; the geometry gap left after mirroring ({flip} in left-hand · us − {src} in its own right-hand · us world) is {}; {}.",
            stated(&cl),
            if !g.significant() {
                format!(
                    "the geometry gap itself ({}) is not significant, so no share of it is stated",
                    stated(&g)
                )
            } else {
                format!(
                    "mirroring closes {:.0} % of the geometry gap of {}",
                    -100.0 * cl.diff / g.diff,
                    stated(&g)
                )
            },
            stated(&res),
            over(&cl)
        ),
    ))
}

/// Question 3: how much of the appearance gap mirroring closes.
fn appearance_finding(
    model: &str,
    appearance: Option<PairedInterval>,
    app_flip: Option<PairedInterval>,
    app_closed: Option<PairedInterval>,
) -> Option<(String, String)> {
    let (a, af, d) = (appearance?, app_flip?, app_closed?);
    let (src, flip) = (SRC, FLIP);
    Some((
        QUESTIONS[2].to_string(),
        format!(
            "{model}: the appearance gap (left-hand · us → au) is {} for {src} and {} for {flip}; {flip}'s minus {src}'s (negative: mirroring shrinks it) is {} ({}); {}.",
            stated(&a),
            stated(&af),
            stated(&d),
            share(-d.diff, &a, "closed"),
            over(&d)
        ),
    ))
}

/// Question 4: whether fine-tuning the mirrored model still helps (`f` in the target's world,
/// `ft_us` in the left-hand · us world).
fn fine_tuning_finding(
    model: &str,
    f: PairedInterval,
    ft_us: Option<PairedInterval>,
) -> (String, String) {
    let (flip, ftf) = (FLIP, FTF);
    let yes = f.significant() && f.diff < 0.0;
    let us = ft_us.map_or(String::new(), |u| {
        format!(
            " In the left-hand · us world (geometry alone) it is {}.",
            stated(&u)
        )
    });
    (
        QUESTIONS[3].to_string(),
        format!(
            "{model}: {} In the target's left-hand · au world, {ftf} − {flip} is {} {}.{us}",
            if yes {
                "yes: fine-tuning the mirrored model on left-hand data still lowers its test MSE significantly."
            } else {
                "not shown: fine-tuning the mirrored model does not lower its test MSE significantly."
            },
            stated(&f),
            over(&f)
        ),
    )
}

/// The file name of `arch`'s 2 × 2 figure in `figures/`.
pub fn figure_name(arch: Arch) -> String {
    format!("shift_{arch}.png")
}

/// One panel of the 2 × 2 figure: a world and each strategy's (mean, lo, hi) test MSE.
#[derive(Debug, Clone, PartialEq)]
pub struct ShiftPanel {
    /// The world.
    pub world: World,
    /// (strategy, mean, 95 % t interval low, high) per strategy.
    pub bars: Vec<(String, f64, f64, f64)>,
}

/// Draws the 2 × 2 figure (rows: driving side; columns: look), one bar per strategy with its
/// 95 % t interval over seeds, on one shared MSE axis. Writes a [`crate::FIGURE_SIZE`] PNG.
///
/// # Errors
///
/// [`ReportError`] naming `out` when there is no panel or bar or a value
/// is not finite; or when drawing or writing fails.
pub fn shift_figure(panels: &[ShiftPanel], title: &str, out: &Path) -> Result<PathBuf> {
    non_empty(out, "panels", panels.len())?;
    let bars = || panels.iter().flat_map(|p| p.bars.iter());
    non_empty(out, "bars", bars().count())?;
    finite(out, "bars", bars().flat_map(|b| [b.1, b.2, b.3]))?;
    let hi = bars().map(|b| b.3.max(b.1)).fold(0.0_f64, f64::max);
    let hi = if hi > 0.0 { hi * 1.1 } else { 1.0 };
    let labels: Vec<String> = {
        let mut l: Vec<String> = Vec::new();
        for b in bars() {
            if !l.contains(&b.0) {
                l.push(b.0.clone());
            }
        }
        l
    };
    let mut data = canvas::FigureData::new(&[
        "world",
        "strategy",
        "mse_deg2",
        "ci95_low_mse_deg2",
        "ci95_high_mse_deg2",
    ]);
    for p in panels {
        for b in &p.bars {
            data.row(vec![
                p.world.to_string(),
                b.0.clone(),
                canvas::num(b.1),
                canvas::num(b.2),
                canvas::num(b.3),
            ]);
        }
    }
    let items: Vec<(String, Swatch)> = labels
        .iter()
        .enumerate()
        .map(|(k, l)| (l.clone(), Swatch::Box(palette::of_label(l, k))))
        .collect();
    canvas::figure_with_data(
        &data,
        out,
        crate::FIGURE_SIZE,
        Some(title),
        &items,
        |_, body, path| {
            let cells = body.split_evenly((2, 2));
            let order = [World::ALL[0], World::ALL[3], World::ALL[1], World::ALL[2]];
            for (area, world) in cells.iter().zip(order) {
                if let Some(p) = panels.iter().find(|p| p.world == world) {
                    draw_shift_panel(area, p, &labels, hi, path)?;
                }
            }
            Ok(())
        },
    )
}

/// One world's panel of [`shift_figure`] on `area`: a bar per strategy (coloured by its place
/// in `labels`) with its interval and mean, on the shared axis 0..`hi`.
fn draw_shift_panel(
    area: &canvas::Area<'_>,
    p: &ShiftPanel,
    labels: &[String],
    hi: f64,
    path: &Path,
) -> Result<()> {
    let world = p.world;
    let n = labels.len() as f64;
    let mut chart = ChartBuilder::on(area)
        .caption(world_header(world), canvas::bold(22.0))
        .margin(10)
        .x_label_area_size(10)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.6..n - 0.4, 0.0..hi)
        .ctx(path)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .y_desc("test MSE (deg²)")
        .y_label_formatter(&|v| canvas::fmt_tick(*v))
        .label_style(canvas::text(16.0))
        .axis_desc_style(canvas::text(18.0))
        .bold_line_style(RGBColor(225, 225, 225))
        .light_line_style(TRANSPARENT)
        .draw()
        .ctx(path)?;
    for (name, mean, lo, h) in &p.bars {
        let k = labels.iter().position(|l| l == name).unwrap_or(0);
        let x = k as f64;
        let c = palette::of_label(name, k);
        chart
            .draw_series([Rectangle::new(
                [(x - 0.35, 0.0), (x + 0.35, *mean)],
                c.filled(),
            )])
            .ctx(path)?;
        chart
            .draw_series([PathElement::new(
                vec![(x, *lo), (x, *h)],
                BLACK.stroke_width(2),
            )])
            .ctx(path)?;
        // The mean, written beside the bar's top.
        chart
            .draw_series([Text::new(
                canvas::fmt_value(*mean, 3),
                (x + 0.12, *mean),
                canvas::anchored(canvas::text(16.0), HPos::Left, VPos::Bottom),
            )])
            .ctx(path)?;
        for y in [*lo, *h] {
            chart
                .draw_series([PathElement::new(
                    vec![(x - 0.1, y), (x + 0.1, y)],
                    BLACK.stroke_width(2),
                )])
                .ctx(path)?;
        }
    }
    Ok(())
}

/// Draws every architecture's 2 × 2 figure into `figures`; returns the paths written.
pub fn shift_figures(results: &Results, figures: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for &arch in &results.config.archs {
        let panels: Vec<ShiftPanel> = World::ALL
            .iter()
            .map(|&world| ShiftPanel {
                world,
                bars: results
                    .shift
                    .iter()
                    .filter(|r| r.arch == arch && r.world == world)
                    .filter_map(|r| {
                        let v = r.as_row().values(|s| Some(s.mse_deg2));
                        let (m, lo, hi) = mean_interval(&v)?;
                        Some((r.strategy.to_string(), m, lo, hi))
                    })
                    .collect(),
            })
            .filter(|p| !p.bars.is_empty())
            .collect();
        if panels.is_empty() {
            continue;
        }
        let title = format!(
            "{} · test MSE by side (rows) × look (columns), 95 % t intervals",
            arch.display_name()
        );
        out.push(shift_figure(
            &panels,
            &title,
            &figures.join(figure_name(arch)),
        )?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Per-route errors with `frames` frames of squared error `mse` each.
    fn routes(mse: &[f64], frames: f64) -> RouteErrors {
        mse.iter()
            .enumerate()
            .map(|(k, &m)| (k as u32, (m * frames, frames)))
            .collect()
    }

    #[test]
    fn a_contrast_is_the_signed_sum_of_the_terms_mses() {
        let keys = [0, 1, 2];
        // Two seeds; world B is world A + 0.5 on every route, world C is B + 0.25.
        let a = [[1.0, 2.0, 3.0], [1.5, 2.5, 2.0]];
        let seeds: Vec<Vec<(f64, RouteErrors)>> = a
            .iter()
            .map(|m| {
                let b: Vec<f64> = m.iter().map(|x| x + 0.5).collect();
                vec![(1.0, routes(&b, 10.0)), (-1.0, routes(m, 10.0))]
            })
            .collect();
        let i = contrast_sums(&keys, &seeds).interval().unwrap();
        assert!((i.diff - 0.5).abs() < 1e-12, "{i:?}");
        // The same shift on every route and seed: no spread, a zero-width interval.
        assert!((i.ci95[1] - i.ci95[0]).abs() < 1e-9, "{i:?}");
        assert_eq!((i.seeds, i.blocks), (2, 3));
        // A difference of differences: (C − B) − (B − A) = 0.25 − 0.5.
        let dd: Vec<Vec<(f64, RouteErrors)>> = a
            .iter()
            .map(|m| {
                let b: Vec<f64> = m.iter().map(|x| x + 0.5).collect();
                let c: Vec<f64> = b.iter().map(|x| x + 0.25).collect();
                vec![
                    (1.0, routes(&c, 8.0)),
                    (-1.0, routes(&b, 8.0)),
                    (-1.0, routes(&b, 8.0)),
                    (1.0, routes(m, 8.0)),
                ]
            })
            .collect();
        let i = contrast_sums(&keys, &dd).interval().unwrap();
        assert!((i.diff + 0.25).abs() < 1e-12, "{i:?}");
        // Seeds that disagree widen the interval around their mean.
        let mixed = vec![
            vec![
                (1.0, routes(&[2.0, 2.0, 2.0], 5.0)),
                (-1.0, routes(&[1.0, 1.0, 1.0], 5.0)),
            ],
            vec![
                (1.0, routes(&[1.0, 1.2, 0.8], 5.0)),
                (-1.0, routes(&[1.0, 1.0, 1.0], 5.0)),
            ],
        ];
        let i = contrast_sums(&keys, &mixed).interval().unwrap();
        assert!((i.diff - 0.5).abs() < 1e-12, "{i:?}");
        assert!(i.contains_zero(), "two seeds of +1 and 0: {i:?}");
    }

    #[test]
    fn a_share_is_stated_only_of_a_significant_gap() {
        let gap = |diff: f64, lo: f64, hi: f64| PairedInterval {
            diff,
            seeds: 3,
            blocks: 8,
            seed_var: Some(0.01),
            test_var: 0.01,
            se: 0.14,
            df: 5.0,
            ci95: [lo, hi],
            mdd80: 0.5,
            test_df: 4.0,
            no_spread: false,
            same_model: false,
        };
        assert_eq!(
            share(0.25, &gap(1.0, 0.5, 1.5), "of the gap"),
            "25 % of the gap"
        );
        assert!(share(0.25, &gap(1.0, -0.5, 2.5), "closed").starts_with("no share"));
    }

    #[test]
    fn the_figure_draws_four_worlds_and_refuses_bad_values() {
        let dir = tempfile::tempdir().unwrap();
        let panels: Vec<ShiftPanel> = World::ALL
            .iter()
            .enumerate()
            .map(|(k, &world)| ShiftPanel {
                world,
                bars: vec![
                    (
                        "source".into(),
                        1.0 + k as f64,
                        0.8 + k as f64,
                        1.2 + k as f64,
                    ),
                    ("source-flipped".into(), 1.5, 1.2, 1.8),
                ],
            })
            .collect();
        let p = shift_figure(&panels, "shift", &dir.path().join("s.png")).unwrap();
        let img = image::open(&p).unwrap();
        assert_eq!((img.width(), img.height()), crate::FIGURE_SIZE);
        let mut bad = panels.clone();
        bad[0].bars[0].1 = f64::NAN;
        let e = shift_figure(&bad, "t", &dir.path().join("b.png"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("bars"), "{e}");
    }
}
