//! What a dataset movie shows (`steerlab movie`): the frames of a split, at most so many,
//! and its frame rate — asked for, else the dataset's, else [`FALLBACK_FPS`].

use std::path::Path;

use steerlab_data::{Split, SteerDataset};

use crate::error::{Result, bail};
use crate::movie::frame_rate;

/// Frame rate of the movie when the dataset's timestamps do not give one.
pub const FALLBACK_FPS: f64 = 10.0;

/// Refuses a frame rate outside (0, 1000] (named as the `--fps` it was given as).
pub fn check_fps(fps: Option<f64>) -> Result<()> {
    if let Some(f) = fps
        && (!f.is_finite() || f <= 0.0 || f > 1000.0)
    {
        bail!("--fps {f}: the frame rate must be a number in (0, 1000]");
    }
    Ok(())
}

/// The frames of `split` of `ds` (read from `data`), every frame for `None`, at most
/// `max_frames` of them (the first ones); an error when there are none.
pub fn split_frames(
    ds: &SteerDataset,
    data: &Path,
    split: Option<Split>,
    max_frames: Option<u64>,
) -> Result<Vec<usize>> {
    let mut frames: Vec<usize> = match split {
        Some(s) => ds.indices(s),
        None => (0..ds.len()).collect(),
    };
    if frames.is_empty() {
        bail!(
            "{}: the {} split has no frames",
            data.display(),
            split.map_or("all", Split::name)
        );
    }
    if let Some(n) = max_frames {
        frames.truncate(usize::try_from(n).unwrap_or(usize::MAX));
    }
    Ok(frames)
}

/// The movie's frame rate: `asked`, else that of `frames`' timestamps, else that of the whole
/// dataset's, else [`FALLBACK_FPS`].
pub fn movie_fps(ds: &SteerDataset, frames: &[usize], asked: Option<f64>) -> f64 {
    asked.unwrap_or_else(|| {
        frame_rate(ds, frames)
            .or_else(|| frame_rate(ds, &(0..ds.len()).collect::<Vec<_>>()))
            .unwrap_or(FALLBACK_FPS)
    })
}

/// A frame rate as text, without trailing zeros: `10`, `29.97`.
pub fn fps_text(fps: f64) -> String {
    let s = format!("{fps:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_rates_print_without_trailing_zeros() {
        assert_eq!(fps_text(10.0), "10");
        assert_eq!(fps_text(29.97), "29.97");
    }
}
