//! What a `.steer` dataset holds, as text ([`DatasetSummary`], what `steerlab inspect`
//! prints).

use std::fmt;

use crate::error::Result;
use crate::histogram::Histogram;
use crate::split::Split;
use crate::steer::SteerDataset;

/// The summary of a dataset: its frames, preprocessing, source, checksum, writer, duration,
/// splits, steering statistics and lanes, one `  key   value` line each, under the file's
/// path. A labelled dataset's text ends with the heading of its steering histogram, whose
/// bars [`DatasetSummary::steering_histogram`] draws; an empty one's with `  (empty)`.
#[derive(Clone, Copy)]
pub struct DatasetSummary<'a> {
    ds: &'a SteerDataset,
    mirrored: bool,
}

impl<'a> DatasetSummary<'a> {
    /// The summary of `ds`, of its mirrored view (steering negated) when `mirrored`.
    pub fn new(ds: &'a SteerDataset, mirrored: bool) -> Self {
        Self { ds, mirrored }
    }

    /// The steering angles summarised (negated for the mirrored view).
    fn steering(&self) -> Vec<f32> {
        let sign = if self.mirrored { -1.0 } else { 1.0 };
        self.ds.steering_deg().iter().map(|v| v * sign).collect()
    }

    /// The histogram of the steering angles in `bins` bins symmetric about 0, or `None` when
    /// the dataset is empty or unlabelled (its stored angles mean nothing).
    pub fn steering_histogram(&self, bins: usize) -> Result<Option<Histogram>> {
        if self.ds.is_empty() || !self.ds.is_labelled() {
            return Ok(None);
        }
        Histogram::symmetric_for(&self.steering(), bins).map(Some)
    }

    /// Seconds of driving: the span of each sequence, summed, and the number of sequences.
    fn duration_s(&self) -> (f64, usize) {
        let (ds, n) = (self.ds, self.ds.len());
        let ts = ds.timestamps_s();
        let mut seqs: Vec<u32> = ds.sequence_ids().to_vec();
        seqs.sort_unstable();
        seqs.dedup();
        let duration: f64 = seqs
            .iter()
            .map(|&s| {
                let t: Vec<f64> = (0..n)
                    .filter(|&i| ds.sequence_ids()[i] == s)
                    .map(|i| ts[i])
                    .collect();
                t.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
                    - t.iter().cloned().fold(f64::INFINITY, f64::min)
            })
            .sum();
        (duration, seqs.len())
    }

    /// The lines from `frames` to `writer`.
    fn header(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (ds, m) = (self.ds, self.ds.meta());
        writeln!(f, "{}", ds.path().display())?;
        writeln!(f, "  frames     {}", ds.len())?;
        writeln!(
            f,
            "  frame      {}×{}×{} {}",
            m.channels, m.height, m.width, m.color_space
        )?;
        writeln!(f, "  source     {}", m.source)?;
        if let Some([w, h]) = m.source_frame_size {
            writeln!(
                f,
                "  prepared   from {w}×{h}: crop top {} px, resize {:?} to {}×{}",
                m.preprocessing.crop_for_height(h),
                m.preprocessing.filter,
                m.width,
                m.height
            )?;
        }
        writeln!(f, "  checksum   {}", ds.checksum())?;
        writeln!(f, "  writer     {}", ds.header().writer)
    }

    /// The steering statistics of a labelled dataset of `n` > 0 frames.
    fn steering_stats(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.ds.len();
        let st = self.steering();
        let min = st.iter().cloned().fold(f32::INFINITY, f32::min);
        let max = st.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
        let mean = st.iter().map(|&v| v as f64).sum::<f64>() / n as f64;
        let sd = (st.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        writeln!(
            f,
            "  steering   min {min:.2}, mean {mean:.2}, sd {sd:.2}, max {max:.2} steering_deg (positive = left){}",
            if self.mirrored { ", mirrored" } else { "" }
        )
    }
}

impl fmt::Display for DatasetSummary<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.header(f)?;
        let (ds, m) = (self.ds, self.ds.meta());
        if ds.is_empty() {
            return writeln!(f, "  (empty)");
        }
        let (duration, sequences) = self.duration_s();
        writeln!(f, "  duration   {duration:.1} s in {sequences} sequence(s)")?;
        let counts: Vec<usize> = Split::ALL
            .iter()
            .map(|s| ds.splits().iter().filter(|x| *x == s).count())
            .collect();
        writeln!(
            f,
            "  splits     train {}, val {}, test {} ({} s blocks, target {:?})",
            counts[0], counts[1], counts[2], m.split.block_s, m.split.fractions
        )?;
        let lanes = if m.has_lanes {
            "ground truth stored"
        } else {
            "none"
        };
        if ds.is_labelled() {
            self.steering_stats(f)?;
            writeln!(f, "  lanes      {lanes}")?;
            writeln!(f, "steering histogram (steering_deg):")
        } else {
            // The stored 0.0 angles mean nothing: no statistics, no histogram.
            writeln!(
                f,
                "  labels     none (unlabelled recording: steering is not recorded)"
            )?;
            writeln!(f, "  lanes      {lanes}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::TinySteer;

    #[test]
    fn summary_lists_frames_splits_and_steering() {
        let (_dir, ds) = TinySteer::new(4)
            .steering(|i, _| i as f32 - 1.5)
            .open_in_temp_dir("s.steer");
        let text = DatasetSummary::new(&ds, false).to_string();
        assert!(text.starts_with(&format!("{}\n  frames     4\n", ds.path().display())));
        assert!(text.contains("  steering   min -1.50, mean 0.00, sd 1.12, max 1.50"));
        assert!(
            text.ends_with("steering histogram (steering_deg):\n"),
            "{text}"
        );
        let mirrored = DatasetSummary::new(&ds, true);
        assert!(
            mirrored
                .to_string()
                .contains("max 1.50 steering_deg (positive = left), mirrored")
        );
        let h = mirrored.steering_histogram(3).unwrap().unwrap();
        assert_eq!(h.total(), 4);
        assert!(mirrored.steering_histogram(0).is_err());
    }
}
