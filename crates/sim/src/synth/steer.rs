//! Output to a packed `.steer` file ([`synth_to_steer`]): only what the model sees is rendered.

use std::cell::RefCell;
use std::path::Path;

use rayon::prelude::*;
use steerlab_data::sidecars::{
    ConditionsCsv, RecoveryRow, conditions_sidecar, recovery_sidecar, remove_recovery_csv,
    write_recovery_csv,
};
use steerlab_data::{DatasetMeta, FrameRecord, PreprocessConfig, SplitOptions, SteerWriter};

use super::CHUNK;
use crate::driver::{FrameState, VehicleSnap};
use crate::recovery;
use crate::render::{self, Camera, Scene, View};
use crate::rng::Stream;
use crate::sim::{Sim, SynthSummary};
use crate::{Domain, SimConfig, SimError};

/// How the `.steer` path renders a frame: the native rows below the crop at
/// `steer_supersample` × the prepared size, box-averaged to the prepared size.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PreparedView {
    view: View,
    ss: usize,
    w: usize,
    h: usize,
}

impl PreparedView {
    pub fn new(cfg: &SimConfig, cam: &Camera, preprocess: &PreprocessConfig) -> Self {
        let ss = cfg.steer_supersample as usize;
        let (w, h) = (preprocess.width as usize, preprocess.height as usize);
        let crop = preprocess.crop_for_height(cfg.height) as f64;
        Self {
            view: View::below(cam, crop, w * ss, h * ss),
            ss,
            w,
            h,
        }
    }

    /// The prepared frame into `rgb` (interleaved) and `yuv` (planar), resized to it. The
    /// supersampled frame is rendered into this thread's [`render::Scratch`], so once the
    /// buffers have grown to the frame's size nothing is allocated.
    pub fn render_into(
        &self,
        scene: &Scene,
        st: &FrameState,
        vehicles: &[VehicleSnap],
        rgb: &mut Vec<u8>,
        yuv: &mut Vec<u8>,
    ) {
        thread_local! {
            static SCRATCH: RefCell<render::Scratch> = RefCell::default();
        }
        SCRATCH.with_borrow_mut(|scratch| {
            render::render_into(scene, st, vehicles, &self.view, scratch);
            let (w, h) = (self.w * self.ss, self.h * self.ss);
            box_downsample(&scratch.buf, w, h, self.ss, rgb);
        });
        yuv.resize(rgb.len(), 0);
        steerlab_data::color::rgb_interleaved_to_yuv_planar(rgb, yuv);
    }
}

/// [`synth_to_steer`] with the defaults: `frames` frames of `domain` from `seed` (every other
/// [`SimConfig`] field at its default), the default preprocessing (crop 400 of 1200 rows,
/// 200×66, YUV) and time-block splits, no progress callback. The quickest way to a simulated
/// dataset in a test, a benchmark or an example.
pub fn synth_steer(
    domain: Domain,
    seed: u64,
    frames: usize,
    out: &Path,
) -> Result<SynthSummary, SimError> {
    synth_config_steer(
        &SimConfig {
            domain,
            seed,
            frames,
            ..SimConfig::default()
        },
        out,
    )
}

/// [`synth_to_steer`] of `cfg` (e.g. with road conditions) with the default preprocessing and
/// time-block splits, no progress callback: [`synth_steer`] for any configuration.
pub fn synth_config_steer(cfg: &SimConfig, out: &Path) -> Result<SynthSummary, SimError> {
    synth_to_steer(
        cfg,
        out,
        &PreprocessConfig::default(),
        &SplitOptions::default(),
        &|_| {},
    )
}

/// Writes a packed `.steer` file directly (no JPEGs): each frame is rendered only below the
/// crop at `steer_supersample` × the prepared size, box-averaged, converted to YUV and stored
/// with its labels and lanes mapped to the prepared grid ([`PreprocessConfig::map_point`]).
/// `split` assigns train / val / test by time blocks. `progress(frames_done)` is called after
/// each chunk. Each frame's conditions go to the sidecar [`conditions_sidecar`] (and, when any
/// is on, the run's label to the header's `source`).
pub fn synth_to_steer(
    cfg: &SimConfig,
    out: &Path,
    preprocess: &PreprocessConfig,
    split: &SplitOptions,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<SynthSummary, SimError> {
    let all: Vec<usize> = (0..cfg.frames).collect();
    write_frames(cfg, out, preprocess, split, &all, "", progress)
}

/// [`synth_to_steer`] of the recorded frames `keep` only (ascending indices of the run, e.g.
/// a selection by steering variation of [`drive_labels`](crate::drive_labels)): the same
/// bytes as writing every frame and then keeping `keep` with
/// [`steerlab_data::steer::write_subset`] (the header's `source`, the run's description,
/// followed by `source_suffix`), without rendering the frames left out. Recovery views must be
/// off. `progress(frames_done)` counts the kept frames.
pub fn synth_subset_to_steer(
    cfg: &SimConfig,
    out: &Path,
    preprocess: &PreprocessConfig,
    split: &SplitOptions,
    keep: &[usize],
    source_suffix: &str,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<SynthSummary, SimError> {
    let bad = |value: String, reason: String| SimError::InvalidConfig {
        field: "keep",
        value,
        reason,
    };
    if !cfg.recovery.is_off() {
        return Err(bad(
            format!("{} frames", keep.len()),
            "a subset of a run's frames cannot have recovery views (each follows its recorded frame)".into(),
        ));
    }
    if let Some(w) = keep.windows(2).find(|w| w[0] >= w[1]) {
        return Err(bad(
            format!("[.., {}, {}, ..]", w[0], w[1]),
            "the kept frames must be ascending and distinct".into(),
        ));
    }
    if let Some(&last) = keep.last().filter(|&&i| i >= cfg.frames) {
        return Err(bad(
            last.to_string(),
            format!("is past the run's {} frames", cfg.frames),
        ));
    }
    write_frames(cfg, out, preprocess, split, keep, source_suffix, progress)
}

/// Renders and writes the recorded frames `indices` of the run `cfg` (each followed by its
/// recovery view, when drawn), `source_suffix` appended to the header's `source`.
fn write_frames(
    cfg: &SimConfig,
    out: &Path,
    preprocess: &PreprocessConfig,
    split: &SplitOptions,
    indices: &[usize],
    source_suffix: &str,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<SynthSummary, SimError> {
    preprocess.validate()?;
    split.validate()?;
    let sim = Sim::new(cfg)?;
    let mut meta = steer_meta(cfg, preprocess, split);
    meta.source.push_str(source_suffix);
    let mut writer = SteerWriter::create(out, meta)?;
    let frames = SteerFrames {
        cfg,
        sim: &sim,
        preprocess,
        view: PreparedView::new(cfg, &sim.cam, preprocess),
        views: recovery_draws(cfg),
    };
    let mut recovery_rows = Vec::new();
    let mut written = 0usize;
    for chunk in indices.chunks(CHUNK * 2) {
        let items: Vec<Vec<(Vec<u8>, FrameRecord)>> =
            chunk.par_iter().map(|&i| frames.render(i)).collect();
        for (&i, frame) in chunk.iter().zip(&items) {
            for (j, (img, rec)) in frame.iter().enumerate() {
                writer.push(img, rec)?;
                if j > 0 {
                    let (dd, dpsi) = frames.views[i].expect("a drawn view");
                    recovery_rows.push(RecoveryRow {
                        frame: written,
                        origin: written - 1,
                        offset_m: dd,
                        yaw_rad: dpsi,
                        steering_deg: rec.steering_deg,
                    });
                }
                written += 1;
            }
        }
        progress(written - recovery_rows.len());
    }
    writer.finish()?;
    write_sidecars(cfg, out, written, &recovery_rows)?;
    let mut summary = sim.summary();
    summary.recovery_views = recovery_rows.len();
    tracing::info!(frames = summary.frames, recovery_views = summary.recovery_views, out = %out.display(), "wrote simulator .steer");
    Ok(summary)
}

/// The header of the `.steer` file of the run `cfg`: the preprocessing, the splits and a
/// description naming the run (its look, shared world and conditions only when asked for).
fn steer_meta(cfg: &SimConfig, preprocess: &PreprocessConfig, split: &SplitOptions) -> DatasetMeta {
    let mut desc = format!(
        "steerlab-sim {} seed {} frames {} fps {} {}x{}",
        cfg.domain, cfg.seed, cfg.frames, cfg.fps, cfg.width, cfg.height
    );
    // The look and a shared world only when asked for (a domain's description is as it was).
    if let Some(look) = cfg.look {
        desc.push_str(&format!(" look {look}"));
    }
    if cfg.shared_world {
        desc.push_str(" shared-world");
    }
    if !cfg.conditions.is_clean() {
        desc.push_str(&format!(" conditions {}", cfg.conditions.label()));
    }
    let mut meta = DatasetMeta::yuv(preprocess.clone(), desc);
    meta.source_frame_size = Some([cfg.width, cfg.height]);
    meta.has_lanes = true;
    meta.split = split.clone();
    meta
}

/// What renders the `.steer` frames of a run: the simulated run, the prepared view and each
/// recorded frame's recovery view (if drawn).
struct SteerFrames<'a> {
    cfg: &'a SimConfig,
    sim: &'a Sim,
    preprocess: &'a PreprocessConfig,
    view: PreparedView,
    views: Vec<Option<(f64, f64)>>,
}

impl SteerFrames<'_> {
    /// Recorded frame `i` and, when one is drawn for it, its recovery view: each as the
    /// prepared YUV image and its record (lanes mapped to the prepared grid).
    fn render(&self, i: usize) -> Vec<(Vec<u8>, FrameRecord)> {
        let (cfg, sim, preprocess) = (self.cfg, self.sim, self.preprocess);
        let st = &sim.traj.frames[i];
        let shifted =
            self.views[i].map(|(dd, dpsi)| recovery::view(&sim.road, st, dd, dpsi, &cfg.recovery));
        std::iter::once(st)
            .chain(shifted.as_ref())
            .map(|st| {
                let vehicles = &sim.traj.vehicles[st.vehicles.clone()];
                let (mut rgb, mut yuv) = (Vec::new(), Vec::new());
                self.view
                    .render_into(&sim.scene(), st, vehicles, &mut rgb, &mut yuv);
                let lanes =
                    render::frame_lanes(&sim.scene(), st, cfg.lanes_max_dist_m).map(|[x, y]| {
                        let (px, py) = preprocess.map_point(cfg.width, cfg.height, x, y);
                        [px, py]
                    });
                let rec = FrameRecord {
                    steering_deg: st.steering_deg as f32,
                    timestamp_s: st.t,
                    sequence_id: 0,
                    speed_mps: Some(st.speed_mps as f32),
                    lanes: Some(lanes),
                };
                (yuv, rec)
            })
            .collect()
    }
}

/// Writes the sidecars of `out`: the conditions of each of its `written` frames and, when the
/// run has recovery views, their list (else a stale list is removed).
fn write_sidecars(
    cfg: &SimConfig,
    out: &Path,
    written: usize,
    recovery_rows: &[RecoveryRow],
) -> Result<(), SimError> {
    let mut conds = ConditionsCsv::create(&conditions_sidecar(out))?;
    for i in 0..written {
        conds.row(&i.to_string(), &cfg.conditions)?;
    }
    conds.commit()?;
    let side = recovery_sidecar(out);
    if cfg.recovery.is_off() {
        remove_recovery_csv(&side)?;
    } else {
        write_recovery_csv(&side, recovery_rows)?;
    }
    Ok(())
}

/// Per recorded frame of `cfg`, its recovery view's (shift m, rotation rad), or `None`: drawn
/// in frame order from the run's recovery stream (no other stream is touched).
fn recovery_draws(cfg: &SimConfig) -> Vec<Option<(f64, f64)>> {
    use rand::RngExt;
    let r = &cfg.recovery;
    if r.is_off() {
        return vec![None; cfg.frames];
    }
    let mut rng = cfg.rng(Stream::Recovery);
    (0..cfg.frames)
        .map(|_| {
            let take = rng.random::<f64>() < r.share;
            let dd = (2.0 * rng.random::<f64>() - 1.0) * r.max_offset_m;
            let dpsi = ((2.0 * rng.random::<f64>() - 1.0) * r.max_yaw_deg).to_radians();
            take.then_some((dd, dpsi))
        })
        .collect()
}

/// Averages each `k × k` block of an interleaved RGB image `w × h` (multiples of `k`) into
/// `out` (resized to `w / k × h / k × 3`), each mean rounded half up.
fn box_downsample(rgb: &[u8], w: usize, h: usize, k: usize, out: &mut Vec<u8>) {
    out.clear();
    if k == 1 {
        out.extend_from_slice(rgb);
        return;
    }
    let (ow, oh) = (w / k, h / k);
    out.resize(ow * oh * 3, 0);
    if k == 2 {
        return box_downsample_2(rgb, w, out);
    }
    let n = (k * k) as u32;
    for oy in 0..oh {
        for ox in 0..ow {
            let mut acc = [0u32; 3];
            for dy in 0..k {
                let row = (oy * k + dy) * w * 3;
                for dx in 0..k {
                    let p = row + (ox * k + dx) * 3;
                    acc[0] += rgb[p] as u32;
                    acc[1] += rgb[p + 1] as u32;
                    acc[2] += rgb[p + 2] as u32;
                }
            }
            let o = (oy * ow + ox) * 3;
            for c in 0..3 {
                out[o + c] = ((acc[c] + n / 2) / n) as u8;
            }
        }
    }
}

/// [`box_downsample`] by 2 (the default `steer_supersample`): the same sums and rounding,
/// `(a + b + c + d + 2) / 4`, over row pairs.
fn box_downsample_2(rgb: &[u8], w: usize, out: &mut [u8]) {
    let rb = w * 3;
    for (o_row, pair) in out.chunks_exact_mut(rb / 2).zip(rgb.chunks_exact(2 * rb)) {
        let (top, bot) = pair.split_at(rb);
        for ((o, t), b) in o_row
            .chunks_exact_mut(3)
            .zip(top.chunks_exact(6))
            .zip(bot.chunks_exact(6))
        {
            for c in 0..3 {
                let sum = t[c] as u32 + t[c + 3] as u32 + b[c] as u32 + b[c + 3] as u32;
                o[c] = ((sum + 2) / 4) as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_downsample_averages() {
        let mut out = Vec::new();
        let rgb = [0u8, 0, 0, 10, 10, 10, 20, 20, 20, 30, 30, 30];
        box_downsample(&rgb, 2, 2, 2, &mut out);
        assert_eq!(out, vec![15, 15, 15]);
        box_downsample(&rgb, 2, 2, 1, &mut out);
        assert_eq!(out, rgb);
    }

    /// The 2 × 2 path gives the general path's bytes (rounding half up included).
    #[test]
    fn box_downsample_by_2_is_the_general_average() {
        let (w, h) = (10, 6);
        let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i * 97 % 251) as u8).collect();
        let mut fast = Vec::new();
        box_downsample(&rgb, w, h, 2, &mut fast);
        let n = 4;
        for oy in 0..h / 2 {
            for ox in 0..w / 2 {
                for c in 0..3 {
                    let at = |x: usize, y: usize| rgb[(y * w + x) * 3 + c] as u32;
                    let sum = at(2 * ox, 2 * oy)
                        + at(2 * ox + 1, 2 * oy)
                        + at(2 * ox, 2 * oy + 1)
                        + at(2 * ox + 1, 2 * oy + 1);
                    assert_eq!(fast[(oy * w / 2 + ox) * 3 + c], ((sum + n / 2) / n) as u8);
                }
            }
        }
    }

    /// Rendering only the kept frames writes the bytes that rendering every frame and keeping
    /// the selection writes (the study's target drive renders its 1,500 of 7,800 this way).
    #[test]
    fn a_rendered_subset_is_the_subset_of_the_whole_run_byte_for_byte() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = SimConfig {
            domain: Domain::LeftHand,
            seed: 9,
            frames: 90,
            fps: 26.0,
            ..SimConfig::default()
        };
        let (pre, split) = (PreprocessConfig::default(), SplitOptions::default());
        let all = dir.path().join("all.steer");
        synth_to_steer(&cfg, &all, &pre, &split, &|_| {}).unwrap();
        let keep = [0, 3, 4, 17, 40, 41, 63, 64, 65, 70, 89];
        let suffix = " (11 frames kept)";
        let full = steerlab_data::SteerDataset::open(&all).unwrap();
        let want = dir.path().join("want.steer");
        let source = format!("{}{suffix}", full.meta().source);
        steerlab_data::steer::write_subset(&full, &keep, &want, &split, source).unwrap();
        let got = dir.path().join("got.steer");
        synth_subset_to_steer(&cfg, &got, &pre, &split, &keep, suffix, &|_| {}).unwrap();
        assert_eq!(std::fs::read(&got).unwrap(), std::fs::read(&want).unwrap());
        // The labels a selection reads are the file's.
        let (steering, times) = crate::drive_labels(&cfg).unwrap();
        assert_eq!(steering, full.steering_deg());
        assert_eq!(times, full.timestamps_s());
        let e = synth_subset_to_steer(&cfg, &got, &pre, &split, &[5, 5], "", &|_| {});
        assert!(
            e.unwrap_err()
                .to_string()
                .contains("ascending and distinct")
        );
        let e = synth_subset_to_steer(&cfg, &got, &pre, &split, &[90], "", &|_| {});
        assert!(
            e.unwrap_err()
                .to_string()
                .contains("past the run's 90 frames")
        );
    }
}
