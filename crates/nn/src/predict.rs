//! The steering angle of one prepared frame (`steerlab predict`), and of many at once in a
//! fixed, padded batch (closed-loop driving: [`BatchPredictor`]).

use tch::{Device, Kind, Tensor};

use crate::model::{INPUT_CHANNELS, INPUT_HEIGHT, INPUT_WIDTH, channels_last};
use crate::{NnError, Result, SteeringModel, normalize_batch};

/// Rows of every closed-loop forward pass ([`BatchPredictor`]): a car drives with the same
/// batch shape whether it is alone or one of many, so its drive does not depend on how many
/// others share its forward pass (a different batch size picks other kernels, whose last bits
/// differ, and a closed loop amplifies them). Unused rows are zero frames.
///
/// Ten rows, so that the study's 20 routes fill two passes with no padding: at 32 rows they
/// filled one pass of which 12 rows were zero frames, and a drive paid for 32 rows a step
/// until its last car finished. Measured side by side, twice (`STEERLAB_BENCH_THREADS=1 cargo
/// bench -p steerlab-experiment --bench drive`, one thread as a study job has, fp32, random
/// weights; frames per second over the cars, 32 rows → 10): K = 20 cars, ResNet-18 72 → 105
/// and 78 → 98, PilotNet 313 → 425 and 372 → 501; one car alone 3.6–3.9× (ResNet-18) and
/// 2.9–3.0× (PilotNet) faster; K = 32 cars (four passes of 10) ResNet-18 109 → 95 and 120 →
/// 80, PilotNet 390 → 342 and 445 → 422. Twenty rows measured no faster than ten at K = 20.
pub const DRIVE_BATCH: usize = 10;

/// Bytes of one prepared planar-YUV frame, `3 × 66 × 200`.
const FRAME_BYTES: usize = (INPUT_CHANNELS * INPUT_HEIGHT * INPUT_WIDTH) as usize;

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

/// Steering predictions for up to [`DRIVE_BATCH`] prepared frames per call, always as one
/// forward pass of exactly [`DRIVE_BATCH`] rows (the rows past the frames given are zero
/// frames). The host buffer the frames are gathered in, the input batch (float,
/// channels-last, on the model's device) and the output buffers are made once and reused: a
/// call copies the frames into the host buffer, hands it to libtorch as one `u8` tensor (the
/// one allocation a call makes: tch has no safe way to write into an existing tensor),
/// converts it into the input batch and normalises it there (as [`normalize_batch`]:
/// `x / 127.5 − 1`), three libtorch operations in all (each one parallel region), and runs
/// the model; the same shape every call lets oneDNN reuse its primitives.
pub struct BatchPredictor<'m> {
    model: &'m SteeringModel,
    device: Device,
    /// The frames, `DRIVE_BATCH × 3 × 66 × 200` bytes.
    host: Vec<u8>,
    /// `[DRIVE_BATCH, 3, 66, 200]`, float, channels-last.
    input: Tensor,
    out: Vec<f32>,
    degrees: Vec<f64>,
}

impl std::fmt::Debug for BatchPredictor<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BatchPredictor")
            .field("arch", &self.model.arch())
            .field("device", &self.device)
            .finish_non_exhaustive()
    }
}

impl<'m> BatchPredictor<'m> {
    /// A predictor for `model`, its batch on `device` (the model's).
    pub fn new(model: &'m SteeringModel, device: Device) -> Self {
        let shape = [
            DRIVE_BATCH as i64,
            INPUT_CHANNELS,
            INPUT_HEIGHT,
            INPUT_WIDTH,
        ];
        let input = channels_last(&Tensor::zeros(shape, (Kind::Float, device)));
        Self {
            model,
            device,
            host: vec![0; DRIVE_BATCH * FRAME_BYTES],
            input,
            out: vec![0.0; DRIVE_BATCH],
            degrees: Vec::with_capacity(DRIVE_BATCH),
        }
    }

    /// The model's steering, degrees (positive = left), for each of `frames` (planar YUV u8,
    /// `3 × 66 × 200`), in order. Errors: more than [`DRIVE_BATCH`] frames, a frame of
    /// another size, or libtorch running out of memory (naming the batch and the free memory).
    pub fn predict_deg(&mut self, frames: &[&[u8]]) -> Result<&[f64]> {
        let n = frames.len();
        if n > DRIVE_BATCH {
            return Err(NnError::InvalidConfig {
                key: "closed-loop batch".into(),
                value: n.to_string(),
                reason: format!("at most {DRIVE_BATCH} frames per forward pass"),
            });
        }
        if let Some(bad) = frames.iter().find(|f| f.len() != FRAME_BYTES) {
            return Err(NnError::InputShape {
                name: format!("closed-loop frame ({} bytes)", bad.len()),
                expected: vec![INPUT_CHANNELS, INPUT_HEIGHT, INPUT_WIDTH],
                found: vec![bad.len() as i64],
            });
        }
        self.degrees.clear();
        if n == 0 {
            return Ok(&self.degrees);
        }
        for (row, f) in self.host.chunks_exact_mut(FRAME_BYTES).zip(frames) {
            row.copy_from_slice(f);
        }
        self.host[n * FRAME_BYTES..].fill(0);
        let (model, device) = (self.model, self.device);
        let (host, input, out) = (&self.host, &mut self.input, &mut self.out);
        crate::memory::guard(device, "closed-loop forward pass", DRIVE_BATCH, || {
            tch::no_grad(|| {
                let shape = [
                    DRIVE_BATCH as i64,
                    INPUT_CHANNELS,
                    INPUT_HEIGHT,
                    INPUT_WIDTH,
                ];
                input.copy_(&Tensor::from_slice(host).view(shape).to_device(device));
                let _ = input.g_div_scalar_(127.5);
                let _ = input.g_sub_scalar_(1.0);
            });
            let y = forward_rows_deg(model, input, n)?.to_device(Device::Cpu);
            y.f_copy_data(out, n).map_err(|source| NnError::Torch {
                context: "reading the closed-loop predictions".into(),
                source,
            })
        })?;
        self.degrees
            .extend(self.out[..n].iter().map(|&d| f64::from(d)));
        Ok(&self.degrees)
    }
}

/// The steering, degrees, of the first `n` rows of the padded batch `input`, each row's bits
/// independent of the others and of its position: the convolutions run on the whole batch
/// (oneDNN's kernels give a row the same bits in any row: measured), the regression head then
/// runs row by row (the BLAS matrix product of a batch gives some rows other last bits than
/// the same row alone: measured for PilotNet's head on rows 13, 15, 25, 27, 29 and 31 of 32
/// at 2 threads, and for ResNet-18's on row 9 of 10).
fn forward_rows_deg(model: &SteeringModel, input: &Tensor, n: usize) -> Result<Tensor> {
    SteeringModel::check_input(input)?;
    Ok(model.forward_rows(input, n).to_kind(Kind::Float) * model.config().target_scale_deg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Arch, ModelConfig};

    fn frame(seed: i64) -> Vec<u8> {
        tch::manual_seed(seed);
        let t = Tensor::randint(256, [FRAME_BYTES as i64], (Kind::Uint8, Device::Cpu));
        Vec::<u8>::try_from(t).unwrap()
    }

    #[test]
    fn a_frame_gets_the_same_bits_in_any_row_of_the_padded_batch() {
        tch::manual_seed(3);
        for arch in [Arch::PilotNet, Arch::ResNet18] {
            let model = ModelConfig::new(arch).init(Device::Cpu).unwrap();
            let mut p = BatchPredictor::new(&model, Device::Cpu);
            let me = frame(1);
            let alone = p.predict_deg(&[&me]).unwrap()[0];
            // The second-to-last row of a full batch of other frames.
            let mine = DRIVE_BATCH - 2;
            let others: Vec<Vec<u8>> = (0..DRIVE_BATCH as i64).map(|i| frame(100 + i)).collect();
            let mut rows: Vec<&[u8]> = others.iter().map(|f| &f[..]).collect();
            rows[mine] = &me;
            let full = p.predict_deg(&rows).unwrap().to_vec();
            assert_eq!(
                alone.to_bits(),
                full[mine].to_bits(),
                "{arch}: {alone} vs {}",
                full[mine]
            );
            // Every row of the full batch against the same frame alone in row 0, and in a
            // batch of three.
            // (A ResNet-18 pass takes a fraction of a second on 2 cores: a few rows only.)
            let check: Vec<usize> = match arch {
                Arch::PilotNet => (0..DRIVE_BATCH).collect(),
                Arch::ResNet18 => vec![1, DRIVE_BATCH / 2, DRIVE_BATCH - 1],
            };
            for (i, f) in check.into_iter().map(|i| (i, rows[i])) {
                let a = p.predict_deg(&[f]).unwrap()[0];
                assert_eq!(
                    a.to_bits(),
                    full[i].to_bits(),
                    "{arch}, row {i}: {a} vs {}",
                    full[i]
                );
            }
            let three = p.predict_deg(&rows[mine - 2..mine + 1]).unwrap().to_vec();
            assert_eq!(three, full[mine - 2..mine + 1], "{arch}");
            // The others do not move the frame either way, and the prediction is the model's
            // (batch 1 differs in the last bits only).
            assert_ne!(
                full[mine - 1],
                full[mine],
                "{arch}: different frames, one output"
            );
            let single = model.predict_frame_deg(&me, 200, 66, Device::Cpu).unwrap();
            assert!((single - alone).abs() < 1e-3, "{arch}: {single} vs {alone}");
        }
    }

    #[test]
    fn too_many_or_wrongly_sized_frames_are_refused() {
        let model = ModelConfig::new(Arch::PilotNet).init(Device::Cpu).unwrap();
        let mut p = BatchPredictor::new(&model, Device::Cpu);
        let f = vec![0u8; FRAME_BYTES];
        let many = vec![&f[..]; DRIVE_BATCH + 1];
        let e = p.predict_deg(&many).unwrap_err().to_string();
        let (given, most) = (DRIVE_BATCH + 1, DRIVE_BATCH);
        assert!(
            e.contains(&format!("{given}")) && e.contains(&format!("at most {most}")),
            "{e}"
        );
        let short = vec![0u8; 100];
        let e = p.predict_deg(&[&short]).unwrap_err().to_string();
        assert!(e.contains("100 bytes"), "{e}");
        assert!(p.predict_deg(&[]).unwrap().is_empty());
    }
}
