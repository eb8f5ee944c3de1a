//! A minimal `.npy` writer and reader for float32 arrays: attributions `[3, 66, 200]` and
//! saliency maps `[66, 200]`, loadable with `numpy.load`.
//!
//! Files are NPY format version 1.0: the magic `\x93NUMPY`, version bytes `1, 0`, a
//! little-endian `u16` header length, then an ASCII Python dict
//! `{'descr': '<f4', 'fortran_order': False, 'shape': (66, 200), }` padded with spaces and
//! ended by `\n` so the data starts at a multiple of 64 bytes, then the values as
//! little-endian float32 in C (row-major) order. The reader accepts exactly that (versions
//! 1.0 and 2.0, `'<f4'`, C order).
//!
//! ## Reference
//!
//! NumPy Enhancement Proposal 1, "A Simple File Format for NumPy Arrays",
//! <https://numpy.org/neps/nep-0001-npy-format.html>.

use std::path::Path;

use tch::{Device, Kind, Tensor};

use crate::error::{NnError, Result};
use crate::model::{INPUT_CHANNELS, INPUT_HEIGHT, INPUT_WIDTH};
use crate::safetensors::write_bytes_atomic;

const MAGIC: &[u8; 6] = b"\x93NUMPY";

/// The bytes of a version-1.0 `.npy` file holding `data` with `shape` (C order). Errors when
/// the shape's product is not `data.len()` or the header would not fit its `u16` length.
pub fn npy_bytes(data: &[f32], shape: &[usize]) -> Result<Vec<u8>> {
    let count: usize = shape.iter().product();
    if count != data.len() {
        return Err(NnError::InputShape {
            name: "npy data".into(),
            expected: shape.iter().map(|&d| d as i64).collect(),
            found: vec![data.len() as i64],
        });
    }
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    let tuple = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {tuple}, }}");
    let unpadded = MAGIC.len() + 2 + 2 + header.len() + 1;
    header.push_str(&" ".repeat(unpadded.next_multiple_of(64) - unpadded));
    header.push('\n');
    let len = u16::try_from(header.len()).map_err(|_| NnError::InputShape {
        name: "npy shape (header too long)".into(),
        expected: vec![],
        found: shape.iter().map(|&d| d as i64).collect(),
    })?;
    let mut out = Vec::with_capacity(10 + header.len() + 4 * data.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    Ok(out)
}

/// Writes `data` with `shape` to `path` as `.npy` (atomically: a temporary file renamed).
pub fn write_npy(path: &Path, data: &[f32], shape: &[usize]) -> Result<()> {
    write_bytes_atomic(path, &npy_bytes(data, shape)?)
}

/// Writes a tensor (any shape and float kind, any device) to `path` as float32 `.npy`.
pub fn write_npy_tensor(path: &Path, tensor: &Tensor) -> Result<()> {
    let shape: Vec<usize> = tensor.size().iter().map(|&d| d as usize).collect();
    let flat = tensor
        .to_device(Device::Cpu)
        .to_kind(Kind::Float)
        .contiguous()
        .view([-1]);
    let data = Vec::<f32>::try_from(&flat).map_err(|e| NnError::torch("reading a tensor", e))?;
    write_npy(path, &data, &shape)
}

/// Writes one image's attributions, shape `[3, 66, 200]`, to `path` as float32 `.npy`.
///
/// # Shapes
/// - `attributions`: `[3, 66, 200]`
pub fn write_attributions_npy(path: &Path, attributions: &Tensor) -> Result<()> {
    check_shape(
        "attributions",
        attributions,
        &[INPUT_CHANNELS, INPUT_HEIGHT, INPUT_WIDTH],
    )?;
    write_npy_tensor(path, attributions)
}

/// Writes one saliency map, shape `[66, 200]`, to `path` as float32 `.npy`.
///
/// # Shapes
/// - `map`: `[66, 200]`
pub fn write_map_npy(path: &Path, map: &Tensor) -> Result<()> {
    check_shape("saliency map", map, &[INPUT_HEIGHT, INPUT_WIDTH])?;
    write_npy_tensor(path, map)
}

fn check_shape(name: &str, t: &Tensor, expected: &[i64]) -> Result<()> {
    if t.size() == expected {
        Ok(())
    } else {
        Err(NnError::InputShape {
            name: name.into(),
            expected: expected.to_vec(),
            found: t.size(),
        })
    }
}

/// Reads a float32 `.npy` file: its shape and values in C order.
pub fn read_npy(path: &Path) -> Result<(Vec<usize>, Vec<f32>)> {
    let bytes = std::fs::read(path).map_err(|e| NnError::io(path, e))?;
    parse_npy(&bytes).map_err(|reason| NnError::BadNpy {
        path: path.into(),
        reason,
    })
}

/// Parses the bytes of a float32 `.npy` file (see [`read_npy`]); the error says what is wrong.
pub fn parse_npy(bytes: &[u8]) -> std::result::Result<(Vec<usize>, Vec<f32>), String> {
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err("no \\x93NUMPY magic".into());
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => return Err(format!("unsupported format version {v}.{}", bytes[7])),
    };
    let header = bytes
        .get(start..start + header_len)
        .ok_or_else(|| format!("header of {header_len} bytes is cut short"))?;
    let header = std::str::from_utf8(header).map_err(|_| "header is not text".to_string())?;
    let field = |key: &str| -> std::result::Result<&str, String> {
        let pat = format!("'{key}':");
        let at = header
            .find(&pat)
            .ok_or_else(|| format!("header has no '{key}'"))?;
        Ok(header[at + pat.len()..].trim_start())
    };
    if !field("descr")?.starts_with("'<f4'") {
        return Err(format!(
            "dtype is not little-endian float32 ('<f4'): {header}"
        ));
    }
    if !field("fortran_order")?.starts_with("False") {
        return Err("Fortran order is not supported".into());
    }
    let shape = field("shape")?;
    let close = shape
        .find(')')
        .filter(|_| shape.starts_with('('))
        .ok_or_else(|| format!("malformed shape in {header}"))?;
    let dims = shape[1..close]
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| {
            d.parse::<usize>()
                .map_err(|_| format!("bad dimension {d:?}"))
        })
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let count: usize = dims.iter().product();
    let data = &bytes[start + header_len..];
    if data.len() != 4 * count {
        return Err(format!(
            "shape {dims:?} needs {} data bytes, the file has {}",
            4 * count,
            data.len()
        ));
    }
    let values = data
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    Ok((dims, values))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_is_numpys_version_1_layout() {
        let data: Vec<f32> = (0..66 * 200).map(|i| i as f32 * 0.5).collect();
        let bytes = npy_bytes(&data, &[66, 200]).unwrap();
        assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
        let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + len) % 64, 0, "data must start 64-byte aligned");
        let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
        assert!(
            header.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (66, 200), }"),
            "{header}"
        );
        assert!(header.ends_with(" \n"));
        assert_eq!(bytes.len(), 10 + len + 4 * data.len());
        assert_eq!(&bytes[10 + len + 4..10 + len + 8], &0.5f32.to_le_bytes());
        let (shape, back) = parse_npy(&bytes).unwrap();
        assert_eq!(shape, [66, 200]);
        assert_eq!(back, data);
    }

    #[test]
    fn npy_round_trips_tensors_and_one_dimensional_shapes() {
        let dir = tempfile::tempdir().unwrap();
        let t = Tensor::rand([3, 66, 200], (Kind::Float, Device::Cpu));
        let path = dir.path().join("a.npy");
        write_attributions_npy(&path, &t).unwrap();
        let (shape, v) = read_npy(&path).unwrap();
        assert_eq!(shape, [3, 66, 200]);
        assert_eq!(v, Vec::<f32>::try_from(t.flatten(0, -1)).unwrap());
        let bytes = npy_bytes(&[1.0, 2.0], &[2]).unwrap();
        assert!(
            std::str::from_utf8(&bytes[10..70])
                .unwrap()
                .contains("'shape': (2,)")
        );
        assert_eq!(parse_npy(&bytes).unwrap(), (vec![2], vec![1.0, 2.0]));
        // Wrong shapes are refused before writing.
        assert!(write_map_npy(&path, &t).is_err());
        assert!(npy_bytes(&[1.0], &[2]).is_err());
    }

    #[test]
    fn npy_reader_names_what_is_wrong() {
        let mut bytes = npy_bytes(&[1.0, 2.0, 3.0], &[3]).unwrap();
        assert!(
            parse_npy(&bytes[..bytes.len() - 1])
                .unwrap_err()
                .contains("data bytes")
        );
        let at = bytes.windows(3).position(|w| w == b"<f4").unwrap();
        bytes[at + 2] = b'8';
        assert!(parse_npy(&bytes).unwrap_err().contains("float32"));
        assert!(parse_npy(b"PK\x03\x04").unwrap_err().contains("magic"));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.npy");
        std::fs::write(&path, b"not npy at all").unwrap();
        let e = read_npy(&path).unwrap_err().to_string();
        assert!(e.contains("bad.npy") && e.contains("magic"), "{e}");
    }
}
