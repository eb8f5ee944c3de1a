//! `--device cpu|cuda|cuda:N` parsing shared by the neural subcommands.

use anyhow::{Result, bail};

/// Parses a device name; `None` picks CUDA when available, else the CPU.
pub fn parse_device(s: Option<&str>) -> Result<tch::Device> {
    let d = match s {
        None => tch::Device::cuda_if_available(),
        Some("cpu") => tch::Device::Cpu,
        Some("cuda") => {
            if !tch::Cuda::is_available() {
                bail!("--device cuda: no CUDA device is available (tch sees none)");
            }
            tch::Device::Cuda(0)
        }
        Some(other) => match other.strip_prefix("cuda:").map(str::parse::<usize>) {
            Some(Ok(n)) => {
                let count = tch::Cuda::device_count() as usize;
                if n >= count {
                    bail!("--device {other}: only {count} CUDA device(s) available");
                }
                tch::Device::Cuda(n)
            }
            _ => bail!("--device {other:?}: expected cpu, cuda or cuda:N"),
        },
    };
    Ok(d)
}

/// A device's name as the user writes it.
pub fn device_name(d: tch::Device) -> String {
    match d {
        tch::Device::Cpu => "cpu".into(),
        tch::Device::Cuda(n) => format!("cuda:{n}"),
        other => format!("{other:?}"),
    }
}
