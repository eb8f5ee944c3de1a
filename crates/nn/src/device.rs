//! Devices by name, as the `--device cpu|cuda|cuda:N` option of every neural subcommand
//! spells them: parsing (with the reason when a CUDA device is missing) and the line that
//! says which device was picked and why.

use crate::backend::cuda_status;
pub use crate::train::device_name;

/// A device name that cannot be used; the message names the `--device` option and says why
/// (`--device cuda: no CUDA device is available: …`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct DeviceError(String);

/// Parses a device name; `None` picks CUDA when available, else the CPU.
pub fn parse_device(s: Option<&str>) -> Result<tch::Device, DeviceError> {
    let d = match s {
        None => tch::Device::cuda_if_available(),
        Some("cpu") => tch::Device::Cpu,
        Some("cuda") => {
            if !tch::Cuda::is_available() {
                return Err(DeviceError(format!(
                    "--device cuda: no CUDA device is available: {}",
                    cuda_status()
                )));
            }
            tch::Device::Cuda(0)
        }
        Some(other) => match other.strip_prefix("cuda:").map(str::parse::<usize>) {
            Some(Ok(n)) => {
                let count = tch::Cuda::device_count() as usize;
                if n >= count {
                    return Err(DeviceError(format!(
                        "--device {other}: only {count} CUDA device(s) available ({})",
                        cuda_status()
                    )));
                }
                tch::Device::Cuda(n)
            }
            _ => {
                return Err(DeviceError(format!(
                    "--device {other:?}: expected cpu, cuda or cuda:N"
                )));
            }
        },
    };
    Ok(d)
}

/// The device line a subcommand prints: its name, and when none was asked for (`asked` is
/// `None`) why it was chosen, e.g. `cpu (no --device given; libtorch's CUDA backend is loaded
/// but sees no GPU …)`.
pub fn device_line(asked: Option<&str>, d: tch::Device) -> String {
    match asked {
        Some(_) => device_name(d),
        None => format!("{} (no --device given; {})", device_name(d), cuda_status()),
    }
}
