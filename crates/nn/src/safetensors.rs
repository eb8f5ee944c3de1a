//! Reading and writing the [safetensors] format, with full validation and atomic writes.
//!
//! tch 0.27 can read and write safetensors but neither writes metadata nor reports *which*
//! tensor of a file is bad; this module does both, so checkpoints can carry their training
//! state in the header's `__metadata__` and every error names the file and the tensor.
//!
//! # Layout
//!
//! ```text
//! u64 little-endian  N = header length
//! N bytes            JSON: {"__metadata__": {str: str},
//!                           "<name>": {"dtype": "F32", "shape": [..], "data_offsets": [begin, end]}, ..}
//!                    padded with spaces to a multiple of 8 bytes
//! data               tensors back to back, little-endian, row-major; offsets relative to here
//! ```
//!
//! Files written here list tensors sorted by name with contiguous offsets, which is what the
//! reference implementation (`safetensors` in Python and Rust, `safetensors.torch.load_file`)
//! accepts. [`write_atomic`] writes a temporary file in the destination folder, syncs it and
//! renames it over the destination, so readers see the old file or the new one, never half.
//!
//! ## Reference
//!
//! Hugging Face, safetensors format specification, <https://github.com/huggingface/safetensors>.
//!
//! [safetensors]: https://github.com/huggingface/safetensors

use std::collections::BTreeMap;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

use crate::error::{NnError, Result};

/// Largest JSON header accepted (100 MB, the reference implementation's limit).
pub const MAX_HEADER_BYTES: u64 = 100_000_000;

/// The safetensors spelling of a tch [`Kind`] (`F32`, `I64`, …), or `None` when the format
/// has no such dtype.
pub fn dtype_name(kind: Kind) -> Option<&'static str> {
    Some(match kind {
        Kind::Bool => "BOOL",
        Kind::Uint8 => "U8",
        Kind::Int8 => "I8",
        Kind::Int16 => "I16",
        Kind::Int => "I32",
        Kind::Int64 => "I64",
        Kind::BFloat16 => "BF16",
        Kind::Half => "F16",
        Kind::Float => "F32",
        Kind::Double => "F64",
        _ => return None,
    })
}

/// The tch [`Kind`] of a safetensors dtype name.
pub fn kind_of_dtype(dtype: &str) -> Option<Kind> {
    Some(match dtype {
        "BOOL" => Kind::Bool,
        "U8" => Kind::Uint8,
        "I8" => Kind::Int8,
        "I16" => Kind::Int16,
        "I32" => Kind::Int,
        "I64" => Kind::Int64,
        "BF16" => Kind::BFloat16,
        "F16" => Kind::Half,
        "F32" => Kind::Float,
        "F64" => Kind::Double,
        _ => return None,
    })
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawInfo {
    dtype: String,
    shape: Vec<u64>,
    data_offsets: [u64; 2],
}

/// One tensor's entry in a file's header.
#[derive(Debug, Clone, PartialEq)]
pub struct TensorInfo {
    /// Element type.
    pub kind: Kind,
    /// Shape (empty for a scalar).
    pub shape: Vec<i64>,
    /// Byte range in the data section.
    pub data: (usize, usize),
}

/// A safetensors file read and validated: header, metadata and (unless only the header was
/// read) the tensor bytes.
#[derive(Debug)]
pub struct SafeTensorsFile {
    path: PathBuf,
    metadata: BTreeMap<String, String>,
    tensors: BTreeMap<String, TensorInfo>,
    data: Vec<u8>,
}

impl SafeTensorsFile {
    /// Reads and validates the whole file (header, offsets, sizes against the file length).
    pub fn read(path: impl AsRef<Path>) -> Result<Self> {
        Self::read_with(path.as_ref(), true)
    }

    /// Reads and validates only the header (cheap: metadata and tensor shapes). The file
    /// length is still checked against the offsets; [`SafeTensorsFile::tensor`] then fails.
    pub fn read_header(path: impl AsRef<Path>) -> Result<Self> {
        Self::read_with(path.as_ref(), false)
    }

    fn read_with(path: &Path, with_data: bool) -> Result<Self> {
        let io = |e| NnError::io(path, e);
        let mut file = File::open(path).map_err(io)?;
        let file_len = file.metadata().map_err(io)?.len();
        let header = read_header_bytes(&mut file, path, file_len)?;
        let header_len = header.len() as u64;
        let (metadata, mut entries) = parse_header(path, &header)?;
        let data_len = check_layout(path, &mut entries, file_len, header_len)?;
        let data = if with_data {
            let mut data = vec![0u8; data_len as usize];
            file.read_exact(&mut data).map_err(io)?;
            data
        } else {
            Vec::new()
        };
        let tensors = entries
            .into_iter()
            .map(|e| {
                let info = TensorInfo {
                    kind: e.kind,
                    shape: e.shape,
                    data: (e.begin as usize, e.end as usize),
                };
                (e.name, info)
            })
            .collect();
        Ok(Self {
            path: path.into(),
            metadata,
            tensors,
            data,
        })
    }

    /// The file path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The `__metadata__` map (empty when absent).
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    /// The header entries, by name.
    pub fn tensors(&self) -> &BTreeMap<String, TensorInfo> {
        &self.tensors
    }

    /// The entry of tensor `name`.
    pub fn info(&self, name: &str) -> Option<&TensorInfo> {
        self.tensors.get(name)
    }

    /// Tensor `name` as a CPU tensor of its stored kind, or [`NnError::MissingTensor`]
    /// (with an empty expected shape: the caller knows it better).
    pub fn tensor(&self, name: &str) -> Result<Tensor> {
        let info = self
            .tensors
            .get(name)
            .ok_or_else(|| NnError::MissingTensor {
                path: self.path.clone(),
                name: name.into(),
                expected: Vec::new(),
            })?;
        let bytes = self
            .data
            .get(info.data.0..info.data.1)
            .ok_or_else(|| NnError::Corrupt {
                path: self.path.clone(),
                reason: format!("tensor `{name}`: data not loaded (header-only read)"),
            })?;
        // from_data_size copies `numel × element size` bytes: `read_with` checked that this is
        // exactly the slice's length.
        Tensor::f_from_data_size(bytes, &info.shape, info.kind)
            .map_err(|e| NnError::torch(format!("reading tensor `{name}`"), e))
    }
}

/// A tensor's header entry as read, before the layout is checked.
struct Entry {
    name: String,
    kind: Kind,
    shape: Vec<i64>,
    begin: u64,
    end: u64,
}

fn corrupt(path: &Path, reason: String) -> NnError {
    NnError::Corrupt {
        path: path.into(),
        reason,
    }
}

/// The JSON header of the file `path` of `file_len` bytes, read from its start: the 8-byte
/// length, checked against [`MAX_HEADER_BYTES`] and the file length, then that many bytes.
fn read_header_bytes(file: &mut File, path: &Path, file_len: u64) -> Result<Vec<u8>> {
    let io = |e| NnError::io(path, e);
    if file_len < 8 {
        return Err(NnError::Truncated {
            path: path.into(),
            what: "the 8-byte header length".into(),
            expected_bytes: 8,
            found_bytes: file_len,
        });
    }
    let mut len_bytes = [0u8; 8];
    file.read_exact(&mut len_bytes).map_err(io)?;
    let header_len = u64::from_le_bytes(len_bytes);
    if header_len > MAX_HEADER_BYTES {
        return Err(corrupt(
            path,
            format!(
                "header length {header_len} exceeds {MAX_HEADER_BYTES} bytes (not a safetensors file?)"
            ),
        ));
    }
    if 8 + header_len > file_len {
        return Err(NnError::Truncated {
            path: path.into(),
            what: "the JSON header".into(),
            expected_bytes: 8 + header_len,
            found_bytes: file_len,
        });
    }
    let mut header = vec![0u8; header_len as usize];
    file.read_exact(&mut header).map_err(io)?;
    Ok(header)
}

/// The `__metadata__` map and the tensor entries of the JSON `header`, in name order, each
/// with a known dtype and a shape that matches its offsets.
fn parse_header(path: &Path, header: &[u8]) -> Result<(BTreeMap<String, String>, Vec<Entry>)> {
    let raw: BTreeMap<String, serde_json::Value> = serde_json::from_slice(header)
        .map_err(|e| corrupt(path, format!("header is not a JSON object: {e}")))?;
    let mut metadata = BTreeMap::new();
    let mut entries = Vec::new();
    for (name, value) in raw {
        if name == "__metadata__" {
            metadata = serde_json::from_value(value).map_err(|e| {
                corrupt(path, format!("`__metadata__` is not a map of strings: {e}"))
            })?;
            continue;
        }
        entries.push(parse_entry(path, name, value)?);
    }
    Ok((metadata, entries))
}

/// The header entry of tensor `name`, checked: a known dtype, a shape that matches its offsets.
fn parse_entry(path: &Path, name: String, value: serde_json::Value) -> Result<Entry> {
    let info: RawInfo = serde_json::from_value(value)
        .map_err(|e| corrupt(path, format!("entry of tensor `{name}` is not valid: {e}")))?;
    let kind = kind_of_dtype(&info.dtype).ok_or_else(|| {
        corrupt(
            path,
            format!("tensor `{name}` has unsupported dtype {:?}", info.dtype),
        )
    })?;
    let [begin, end] = info.data_offsets;
    let numel = info
        .shape
        .iter()
        .try_fold(1u64, |acc, &d| acc.checked_mul(d))
        .and_then(|n| n.checked_mul(kind.elt_size_in_bytes() as u64));
    if end < begin || numel != Some(end - begin) {
        return Err(corrupt(
            path,
            format!(
                "tensor `{name}`: shape {:?} of {} does not match its data offsets [{begin}, {end}]",
                info.shape, info.dtype
            ),
        ));
    }
    let shape = info.shape.iter().map(|&d| d as i64).collect();
    Ok(Entry {
        name,
        kind,
        shape,
        begin,
        end,
    })
}

/// Sorts `entries` by their offsets and checks that they tile the data section of a file of
/// `file_len` bytes with a `header_len`-byte header exactly; returns the data length.
fn check_layout(path: &Path, entries: &mut [Entry], file_len: u64, header_len: u64) -> Result<u64> {
    entries.sort_by_key(|e| (e.begin, e.end));
    let mut expect = 0u64;
    for Entry {
        name, begin, end, ..
    } in entries.iter()
    {
        if *begin != expect {
            return Err(corrupt(
                path,
                format!(
                    "tensor `{name}` starts at data byte {begin}, expected {expect} (overlapping or gapped offsets)"
                ),
            ));
        }
        expect = *end;
    }
    let data_len = file_len - 8 - header_len;
    if data_len < expect {
        let last = entries.last().map(|e| e.name.as_str()).unwrap_or_default();
        return Err(NnError::Truncated {
            path: path.into(),
            what: format!("the data of tensor `{last}`"),
            expected_bytes: 8 + header_len + expect,
            found_bytes: file_len,
        });
    }
    if data_len > expect {
        return Err(corrupt(
            path,
            format!("{} bytes after the last tensor's data", data_len - expect),
        ));
    }
    Ok(data_len)
}

/// Serialises `tensors` (any device; written as contiguous little-endian data) and `metadata`
/// into the safetensors layout, tensors sorted by name.
pub fn serialize(
    tensors: &[(String, Tensor)],
    metadata: &BTreeMap<String, String>,
) -> Result<Vec<u8>> {
    let mut sorted: Vec<&(String, Tensor)> = tensors.iter().collect();
    sorted.sort_by(|a, b| a.0.cmp(&b.0));
    let mut header = serde_json::Map::new();
    if !metadata.is_empty() {
        header.insert(
            "__metadata__".into(),
            serde_json::to_value(metadata).expect("string map"),
        );
    }
    let mut blobs = Vec::with_capacity(sorted.len());
    let mut offset = 0u64;
    for (name, t) in sorted {
        let kind = t.kind();
        let dtype = dtype_name(kind).ok_or_else(|| NnError::DtypeMismatch {
            path: PathBuf::new(),
            name: name.clone(),
            expected: "a safetensors dtype".into(),
            found: format!("{kind:?}"),
        })?;
        let t = t.to_device(Device::Cpu).contiguous();
        let numel = t.numel();
        let mut bytes = vec![0u8; numel * kind.elt_size_in_bytes()];
        t.f_copy_data_u8(&mut bytes, numel)
            .map_err(|e| NnError::torch(format!("copying tensor `{name}`"), e))?;
        let len = bytes.len() as u64;
        let info = RawInfo {
            dtype: dtype.into(),
            shape: t.size().iter().map(|&d| d as u64).collect(),
            data_offsets: [offset, offset + len],
        };
        header.insert(
            name.clone(),
            serde_json::to_value(info).expect("plain struct"),
        );
        offset += len;
        blobs.push(bytes);
    }
    let mut json = serde_json::to_vec(&header).expect("JSON map");
    while json.len() % 8 != 0 {
        json.push(b' ');
    }
    let mut out = Vec::with_capacity(8 + json.len() + offset as usize);
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    for b in blobs {
        out.extend_from_slice(&b);
    }
    Ok(out)
}

/// Writes `bytes` to `path` atomically with [`steerlab_data::atomic::write_atomic`] (a
/// temporary file in the same folder, unique to this process and write, synced, then renamed
/// over `path`); a failure is an [`NnError::Io`] naming `path` and the step that failed.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    steerlab_data::atomic::write_atomic(path, bytes).map_err(NnError::from)
}

impl From<steerlab_data::atomic::AtomicWriteError> for NnError {
    /// An [`NnError::Io`] on the destination, the failed step in the message.
    fn from(e: steerlab_data::atomic::AtomicWriteError) -> Self {
        let kind = e.source.kind();
        Self::io(
            e.path,
            std::io::Error::new(kind, format!("{}: {}", e.action, e.source)),
        )
    }
}

/// Writes `tensors` and `metadata` to `path` as safetensors, atomically ([`serialize`] +
/// [`write_bytes_atomic`]).
pub fn write_atomic(
    path: impl AsRef<Path>,
    tensors: &[(String, Tensor)],
    metadata: &BTreeMap<String, String>,
) -> Result<()> {
    let path = path.as_ref();
    let bytes = serialize(tensors, metadata).map_err(|e| match e {
        NnError::DtypeMismatch {
            name,
            expected,
            found,
            ..
        } => NnError::DtypeMismatch {
            path: path.into(),
            name,
            expected,
            found,
        },
        e => e,
    })?;
    write_bytes_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Vec<(String, Tensor)> {
        vec![
            (
                "b.weight".into(),
                Tensor::from_slice(&[1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0]).view([2, 3]),
            ),
            ("a.count".into(), Tensor::from(7i64)),
            ("c.bytes".into(), Tensor::from_slice(&[1u8, 2, 3])),
        ]
    }

    #[test]
    fn round_trip_keeps_tensors_and_metadata() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.safetensors");
        let meta = BTreeMap::from([("k".to_string(), "v".to_string())]);
        write_atomic(&path, &sample(), &meta).unwrap();
        let f = SafeTensorsFile::read(&path).unwrap();
        assert_eq!(f.metadata(), &meta);
        assert_eq!(f.tensors().len(), 3);
        for (name, t) in sample() {
            let r = f.tensor(&name).unwrap();
            assert_eq!(r.kind(), t.kind());
            assert_eq!(r.size(), t.size());
            assert!(r.equal(&t), "{name}");
        }
        // No temporary file is left behind.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn files_are_readable_by_the_reference_safetensors_crate() {
        // tch's reader is the `safetensors` crate, which enforces the specification.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.safetensors");
        write_atomic(
            &path,
            &sample(),
            &BTreeMap::from([("a".into(), "b".into())]),
        )
        .unwrap();
        let read = Tensor::read_safetensors(&path).unwrap();
        assert_eq!(read.len(), 3);
        for (name, t) in sample() {
            let (_, r) = read.iter().find(|(n, _)| *n == name).unwrap();
            assert!(r.equal(&t), "{name}");
        }
        let bytes = std::fs::read(&path).unwrap();
        let header_len = u64::from_le_bytes(bytes[..8].try_into().unwrap());
        assert_eq!(header_len % 8, 0);
    }

    #[test]
    fn truncated_and_corrupt_files_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.safetensors");
        write_atomic(&path, &sample(), &BTreeMap::new()).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let cut = dir.path().join("cut.safetensors");
        std::fs::write(&cut, &bytes[..bytes.len() - 5]).unwrap();
        let e = SafeTensorsFile::read(&cut).unwrap_err();
        assert!(matches!(e, NnError::Truncated { .. }), "{e}");
        assert!(e.to_string().contains("cut.safetensors"), "{e}");
        std::fs::write(&cut, &bytes[..20]).unwrap();
        assert!(matches!(
            SafeTensorsFile::read(&cut),
            Err(NnError::Truncated { .. })
        ));
        std::fs::write(&cut, &bytes[..3]).unwrap();
        assert!(matches!(
            SafeTensorsFile::read(&cut),
            Err(NnError::Truncated { .. })
        ));
        let mut garbage = bytes.clone();
        garbage[8..16].copy_from_slice(b"not json");
        std::fs::write(&cut, &garbage).unwrap();
        assert!(matches!(
            SafeTensorsFile::read(&cut),
            Err(NnError::Corrupt { .. })
        ));
        let e = SafeTensorsFile::read(dir.path().join("absent")).unwrap_err();
        assert!(matches!(e, NnError::Io { .. }), "{e}");
    }
}
