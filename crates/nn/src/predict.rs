//! The steering angle of one prepared frame (`steerlab predict`).

use crate::{Result, SteeringModel, normalize_batch};

impl SteeringModel {
    /// The steering angle, degrees (positive = left), this model predicts for one prepared
    /// frame: `yuv` planar, `width` × `height`, u8, moved to `device`.
    pub fn predict_frame_deg(
        &self,
        yuv: &[u8],
        width: u32,
        height: u32,
        device: tch::Device,
    ) -> Result<f64> {
        let x = tch::Tensor::from_slice(yuv)
            .view([1, 3, i64::from(height), i64::from(width)])
            .to_device(device);
        Ok(self
            .predict_deg(&normalize_batch(&x))?
            .double_value(&[0, 0]))
    }
}
