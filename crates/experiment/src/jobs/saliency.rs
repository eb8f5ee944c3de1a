//! The saliency jobs: a model's saliency and lane regions on its seeded sample of test images,
//! kept in `RUN/saliency/` (`saliency.json`, `shares.csv`, `mean_map.npy`, `mean_map.png`).

use steerlab_data::{Split, SteerDataset};
use steerlab_lanes::LaneDetector;
use steerlab_nn::Arch;
use steerlab_nn::saliency::sample_indices;
use steerlab_spec::run::files as run_files;
use steerlab_study::jobs::{saliency_images, saliency_sample_seed};
use steerlab_study::{ExperimentConfig, PlannedRun};

use super::Ctx;
use crate::Event;
use crate::attention::{self, SplitLanes};
use crate::error::{Result, ResultExt};

/// The saliency job of `planned`: its model's saliency and lane regions on its seeded sample
/// of test images ([`steerlab_study::jobs::saliency_images`] of them, drawn with
/// [`steerlab_study::jobs::saliency_sample_seed`]: every seed its own images, every strategy of
/// a seed the same ones), written to `RUN/saliency/`.
pub(crate) fn run(
    ctx: &Ctx<'_>,
    planned: &PlannedRun,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<()> {
    let (cfg, dir, device) = (ctx.cfg, ctx.dir, ctx.device);
    let test = &ctx.open(&ctx.paths.test)?;
    let a = &cfg.attention;
    a.saliency.validate()?;
    let detector = LaneDetector::new(a.lanes.clone())?;
    let lanes = SplitLanes::detect(&detector, test, Split::Test)?;
    let frames = sample(cfg, test, planned.arch, planned.seed, on_event);
    let run_dir = dir.join(planned.dir());
    let out = run_dir.join(run_files::SALIENCY_DIR);
    let name = planned.seeded_name();
    on_event(Event::Attention {
        name: &name,
        method: a.saliency.method.as_str(),
        images: frames.len(),
    });
    let (model, _) = steerlab_nn::load_model(run_dir.join(run_files::BEST), device)
        .with_context(|| format!("loading {}", run_dir.display()))?;
    let att = attention::analyse(
        &model,
        &run_dir,
        test,
        Split::Test,
        &frames,
        frames.len(),
        &a.saliency,
        &detector,
        &lanes,
        &a.trust,
    )?;
    attention::write_files(&att, &out)?;
    attention::heatmap_png(
        &format!(
            "{} · {} · mean of {} images",
            name,
            a.saliency.method,
            frames.len()
        ),
        &att.mean_map,
        &att.mean_frame,
        &out.join(run_files::MEAN_MAP_PNG),
    )
}

/// The test images of the saliency job of (`arch`, `seed`).
pub(crate) fn sample(
    cfg: &ExperimentConfig,
    test: &SteerDataset,
    arch: Arch,
    seed: u64,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Vec<usize> {
    let idx = test.indices(Split::Test);
    let want = saliency_images(cfg, arch);
    let (frames, clamped) = sample_indices(&idx, want, saliency_sample_seed(cfg, seed));
    if clamped {
        on_event(Event::Note(&format!(
            "attention: the test set has {} frames, fewer than the {want} images asked for; using all",
            idx.len(),
        )));
    }
    frames
}
