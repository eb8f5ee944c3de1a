//! Mirroring: the horizontal flip of a frame with its steering angle negated.
//!
//! This is the paper's "flipped U.S." data: a right-hand-traffic frame mirrored left–right
//! looks like left-hand traffic (with mirrored signs and text). It is a cheap view computed when
//! a frame is read ([`crate::steer::SteerDataset::frame`] with `mirrored = true`), never a copy
//! of the dataset. Ground-truth lanes are mirrored too (x ↦ width − x, left and right swap).

use std::borrow::Cow;

use crate::steer::Frame;

/// Flips a planar `[C][H][W]` image left–right into `out`.
pub fn mirror_planar_into(image: &[u8], width: usize, out: &mut [u8]) {
    assert_eq!(image.len(), out.len());
    for (src, dst) in image.chunks_exact(width).zip(out.chunks_exact_mut(width)) {
        for (d, s) in dst.iter_mut().zip(src.iter().rev()) {
            *d = *s;
        }
    }
}

/// Flips a planar `[C][H][W]` image left–right.
///
/// ```
/// use steerlab_data::mirror::mirror_planar;
/// // Two planes of one row, three pixels wide.
/// assert_eq!(mirror_planar(&[1, 2, 3, 4, 5, 6], 3), vec![3, 2, 1, 6, 5, 4]);
/// ```
pub fn mirror_planar(image: &[u8], width: usize) -> Vec<u8> {
    let mut out = vec![0; image.len()];
    mirror_planar_into(image, width, &mut out);
    out
}

/// The mirrored frame: image flipped, steering negated, lanes mirrored.
pub fn mirror_frame(f: Frame<'_>, width: usize, _height: usize) -> Frame<'_> {
    Frame {
        image: Cow::Owned(mirror_planar(&f.image, width)),
        steering_deg: -f.steering_deg,
        lanes: f.lanes.map(|l| l.mirrored(width as f32)),
        ..f
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn mirror_twice_is_identity(w in 1usize..40, h in 1usize..10, seed in any::<u64>()) {
            let img: Vec<u8> = (0..3 * w * h).map(|i| (i as u64).wrapping_mul(seed | 1) as u8).collect();
            prop_assert_eq!(mirror_planar(&mirror_planar(&img, w), w), img);
        }
    }

    #[test]
    fn mirror_reverses_rows() {
        let img = vec![1, 2, 3, 4, 5, 6];
        assert_eq!(mirror_planar(&img, 3), vec![3, 2, 1, 6, 5, 4]);
    }
}
