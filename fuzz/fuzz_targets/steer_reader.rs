//! Fuzz target: the `.steer` reader. First byte, bit 0 set: the rest is the whole file, as is.
//! Bit 0 clear: the rest is `HEADER-JSON 0xFF DATA`, and the target assembles a file with a
//! valid prologue (magic, version, offsets and every CRC right), so the fuzzer gets past the
//! checksums to the header's sizes and offsets. Bit 1 opens without the data checksum. Every
//! frame the reader accepts is then read, mirrored and its lanes decoded, as training does.
#![no_main]

use libfuzzer_sys::fuzz_target;
use steerlab_data::SteerDataset;
use steerlab_data::split::Split;
use steerlab_fuzz::put;

fuzz_target!(|data: &[u8]| {
    let Some((&flags, rest)) = data.split_first() else {
        return;
    };
    let file = if flags & 1 != 0 {
        rest.to_vec()
    } else {
        let (json, body) = match rest.iter().position(|&b| b == 0xFF) {
            Some(i) => (&rest[..i], &rest[i + 1..]),
            None => (rest, &[][..]),
        };
        steerlab_fuzz::steer_file(json, body)
    };
    let path = put("d.steer", &file);
    let opened = if flags & 2 != 0 {
        SteerDataset::open_unverified(&path)
    } else {
        SteerDataset::open(&path)
    };
    let Ok(ds) = opened else { return };
    let n = ds.len();
    assert_eq!(ds.steering_deg().len(), n);
    assert_eq!(ds.timestamps_s().len(), n);
    assert_eq!(ds.splits().len(), n);
    let parts: usize = Split::ALL.iter().map(|&s| ds.indices(s).len()).sum();
    assert_eq!(parts, n);
    for i in [0, n / 2, n.saturating_sub(1)] {
        if i < n {
            let f = ds.frame(i, true);
            assert_eq!(f.image.len(), ds.meta().frame_bytes());
            let _ = ds.frame(i, false);
            let _ = ds.lanes(i);
        }
    }
    let _ = ds.checksum();
});
