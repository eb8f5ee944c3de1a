//! `--device cpu|cuda|cuda:N` parsing shared by the neural subcommands.

use anyhow::{Result, bail};

/// Parses a device name; `None` picks CUDA when available, else the CPU.
pub fn parse_device(s: Option<&str>) -> Result<tch::Device> {
    let d = match s {
        None => tch::Device::cuda_if_available(),
        Some("cpu") => tch::Device::Cpu,
        Some("cuda") => {
            if !tch::Cuda::is_available() {
                bail!(
                    "--device cuda: no CUDA device is available: {}",
                    steerlab_nn::backend::cuda_status()
                );
            }
            tch::Device::Cuda(0)
        }
        Some(other) => match other.strip_prefix("cuda:").map(str::parse::<usize>) {
            Some(Ok(n)) => {
                let count = tch::Cuda::device_count() as usize;
                if n >= count {
                    bail!(
                        "--device {other}: only {count} CUDA device(s) available ({})",
                        steerlab_nn::backend::cuda_status()
                    );
                }
                tch::Device::Cuda(n)
            }
            _ => bail!("--device {other:?}: expected cpu, cuda or cuda:N"),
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
        None => format!(
            "{} (no --device given; {})",
            device_name(d),
            steerlab_nn::backend::cuda_status()
        ),
    }
}

/// A device's name as the user writes it.
pub fn device_name(d: tch::Device) -> String {
    match d {
        tch::Device::Cpu => "cpu".into(),
        tch::Device::Cuda(n) => format!("cuda:{n}"),
        other => format!("{other:?}"),
    }
}
