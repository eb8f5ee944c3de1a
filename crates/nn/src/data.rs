//! The batcher: frames of a `.steer` dataset → a [`SteeringBatch`] of normalised image tensors
//! and steering angles in degrees.
//!
//! Only the requested frames are read (from the memory-mapped file) and converted, so memory
//! use depends on the batch size, never on the dataset size. A mirrored item is the paper's
//! "flipped" frame: the image flipped left–right and the steering angle negated. The flip is
//! `steerlab_data::mirror::mirror_planar_into`, the same function behind
//! `SteerDataset::frame(i, true)`, applied while copying the frame into the batch buffer (no
//! per-frame allocation), so a mirrored batch equals the horizontal flip of the plain one.
//!
//! Images are normalised here by [`crate::model::normalize_batch`] (x / 127.5 − 1), the one
//! normalisation both architectures use. Steering stays in degrees (positive = left);
//! training divides it by the model's `target_scale_deg`
//! ([`crate::model::SteeringModel::target_from_deg`]).
//!
//! ## Reference
//!
//! M. Bojarski et al., "End to End Learning for Self-Driving Cars", 2016,
//! [arXiv:1604.07316](https://arxiv.org/abs/1604.07316) (input format and normalisation).

use steerlab_data::SteerDataset;
use steerlab_data::mirror::mirror_planar_into;
use tch::{Device, Tensor};

use crate::error::{NnError, Result};
use crate::model::{INPUT_CHANNELS, INPUT_HEIGHT, INPUT_WIDTH, channels_last, normalize_batch};

/// One frame of a batch: its index in the dataset and whether to mirror it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BatchItem {
    /// Frame index in the dataset.
    pub index: usize,
    /// Mirror the frame (flip the image left–right, negate the steering).
    pub mirrored: bool,
}

impl BatchItem {
    /// Frame `index` as stored.
    pub fn plain(index: usize) -> Self {
        Self {
            index,
            mirrored: false,
        }
    }

    /// Frame `index` mirrored.
    pub fn mirrored(index: usize) -> Self {
        Self {
            index,
            mirrored: true,
        }
    }
}

/// A batch ready for the models.
#[derive(Debug)]
pub struct SteeringBatch {
    /// `[batch_size, 3, 66, 200]` float images in [-1, 1] (YUV planes).
    pub images: Tensor,
    /// `[batch_size, 1]` float steering angles, degrees, positive = left (negated for mirrored
    /// items).
    pub steering_deg: Tensor,
}

impl SteeringBatch {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.images.size()[0] as usize
    }

    /// Whether the batch is empty (never, for a batch made by [`SteeringBatcher`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Turns dataset frames into [`SteeringBatch`]es on a device.
#[derive(Debug, Clone, Copy)]
pub struct SteeringBatcher {
    device: Device,
}

impl SteeringBatcher {
    /// A batcher producing tensors on `device`.
    pub fn new(device: Device) -> Self {
        Self { device }
    }

    /// The device of the batches.
    pub fn device(&self) -> Device {
        self.device
    }

    /// Checks that the frames of `dataset` are 3×66×200.
    pub fn check_dataset(dataset: &SteerDataset) -> Result<()> {
        let m = dataset.meta();
        let found = [m.channels, m.height, m.width];
        let expected = [INPUT_CHANNELS, INPUT_HEIGHT, INPUT_WIDTH].map(|d| d as u32);
        if found == expected {
            Ok(())
        } else {
            Err(NnError::FrameSize {
                path: dataset.path().into(),
                expected,
                found,
            })
        }
    }

    /// The batch of `items` (in order): images normalised, mirrored items flipped with their
    /// steering negated.
    ///
    /// Errors: an empty `items`, an index past the end of the dataset, or frames that are not
    /// 3×66×200.
    ///
    /// # Shapes
    /// - `images`: `[items.len(), 3, 66, 200]`, float in [-1, 1], on [`SteeringBatcher::device`]
    /// - `steering_deg`: `[items.len(), 1]`, float, degrees
    pub fn batch(&self, dataset: &SteerDataset, items: &[BatchItem]) -> Result<SteeringBatch> {
        Self::check_dataset(dataset)?;
        if items.is_empty() {
            return Err(NnError::EmptyBatch);
        }
        let len = dataset.len();
        if let Some(bad) = items.iter().find(|it| it.index >= len) {
            return Err(NnError::FrameIndex {
                path: dataset.path().into(),
                index: bad.index,
                len,
            });
        }
        let frame_bytes = (INPUT_CHANNELS * INPUT_HEIGHT * INPUT_WIDTH) as usize;
        let mut pixels = vec![0u8; items.len() * frame_bytes];
        let mut steering = Vec::with_capacity(items.len());
        let labels = dataset.steering_deg();
        for (item, out) in items.iter().zip(pixels.chunks_exact_mut(frame_bytes)) {
            let image = dataset.image(item.index);
            if item.mirrored {
                mirror_planar_into(image, INPUT_WIDTH as usize, out);
                steering.push(-labels[item.index]);
            } else {
                out.copy_from_slice(image);
                steering.push(labels[item.index]);
            }
        }
        let n = items.len() as i64;
        // [N, 3, 66, 200] u8, moved and made channels-last before normalising: a quarter of
        // the bytes of f32.
        let bytes = channels_last(
            &Tensor::from_slice(&pixels)
                .view([n, INPUT_CHANNELS, INPUT_HEIGHT, INPUT_WIDTH])
                .to_device(self.device),
        );
        let images = normalize_batch(&bytes);
        let steering_deg = Tensor::from_slice(&steering)
            .view([n, 1])
            .to_device(self.device);
        Ok(SteeringBatch {
            images,
            steering_deg,
        })
    }

    /// The batch of `indices`, all plain or all mirrored (e.g. the `--flip` dataset).
    ///
    /// # Shapes
    /// - as [`SteeringBatcher::batch`], with `indices.len()` frames
    pub fn batch_indices(
        &self,
        dataset: &SteerDataset,
        indices: &[usize],
        mirrored: bool,
    ) -> Result<SteeringBatch> {
        let items: Vec<BatchItem> = indices
            .iter()
            .map(|&index| BatchItem { index, mirrored })
            .collect();
        self.batch(dataset, &items)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::tiny_dataset;
    use tch::Kind;

    #[test]
    fn batch_holds_normalised_frames_and_degrees() {
        let (_dir, ds) = tiny_dataset(4);
        let b = SteeringBatcher::new(Device::Cpu)
            .batch_indices(&ds, &[2, 0], false)
            .unwrap();
        assert_eq!(b.images.size(), [2, 3, 66, 200]);
        assert_eq!(b.images.kind(), Kind::Float);
        assert_eq!(b.steering_deg.size(), [2, 1]);
        assert_eq!(b.len(), 2);
        let steer = Vec::<f32>::try_from(b.steering_deg.flatten(0, -1)).unwrap();
        assert_eq!(steer, [ds.steering_deg()[2], ds.steering_deg()[0]]);
        // Pixel-exact against the stored bytes.
        let raw = Tensor::from_slice(ds.image(2)).view([3, 66, 200]);
        assert!(
            b.images
                .get(0)
                .equal(&(raw.to_kind(Kind::Float) / 127.5 - 1.0))
        );
        let (lo, hi) = (
            b.images.min().double_value(&[]),
            b.images.max().double_value(&[]),
        );
        assert!((-1.0..=1.0).contains(&lo) && (-1.0..=1.0).contains(&hi));
    }

    #[test]
    fn mirrored_item_is_the_flip_of_the_plain_one_with_steering_negated() {
        let (_dir, ds) = tiny_dataset(3);
        let batcher = SteeringBatcher::new(Device::Cpu);
        let plain = batcher.batch_indices(&ds, &[1, 2], false).unwrap();
        let mirrored = batcher
            .batch(&ds, &[BatchItem::mirrored(1), BatchItem::mirrored(2)])
            .unwrap();
        assert!(mirrored.images.equal(&plain.images.flip([3])));
        assert!(mirrored.steering_deg.equal(&-&plain.steering_deg));
        // Same as the data crate's mirrored view.
        let view = ds.frame(1, true);
        let from_view = normalize_batch(&Tensor::from_slice(&view.image).view([3, 66, 200]));
        assert!(mirrored.images.get(0).equal(&from_view));
        // Mixed batch: per-item flags.
        let mixed = batcher
            .batch(&ds, &[BatchItem::plain(1), BatchItem::mirrored(1)])
            .unwrap();
        assert!(mixed.images.get(0).equal(&plain.images.get(0)));
        assert!(mixed.images.get(1).equal(&mirrored.images.get(0)));
    }

    #[test]
    fn bad_batches_are_errors() {
        let (_dir, ds) = tiny_dataset(2);
        let batcher = SteeringBatcher::new(Device::Cpu);
        assert!(matches!(batcher.batch(&ds, &[]), Err(NnError::EmptyBatch)));
        let e = batcher
            .batch_indices(&ds, &[0, 5], false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("frame index 5") && e.contains("2 frames"), "{e}");
        let (_dir2, small) = crate::test_util::tiny_dataset_sized(1, 100, 33);
        let e = batcher.batch_indices(&small, &[0], false).unwrap_err();
        assert!(
            matches!(
                e,
                NnError::FrameSize {
                    found: [3, 33, 100],
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("tiny.steer"), "{e}");
    }
}
