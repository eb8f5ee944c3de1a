//! Fuzz target: the Csv reader on an arbitrary `labels.csv`. The first byte picks reader
//! options (skip bad rows, source FPS, norm range, camera, extreme scales);
//! with bit 7 set, the rest up to the first 0xFF byte is `labels.csv` and the remainder
//! `lanes.csv` beside it. Any error is fine; a panic is a finding.
#![no_main]

use libfuzzer_sys::fuzz_target;
use steerlab_data::readers::{Format, read_recording};
use steerlab_fuzz::{exercise, options, put, remove};

fuzz_target!(|data: &[u8]| {
    let Some((&flags, rest)) = data.split_first() else {
        return;
    };
    let (labels, lanes) = match rest.iter().position(|&b| b == 0xFF) {
        Some(i) if flags & 128 != 0 => (&rest[..i], Some(&rest[i + 1..])),
        _ => (rest, None),
    };
    match lanes {
        Some(l) => {
            put("lanes.csv", l);
        }
        None => remove("lanes.csv"),
    }
    let path = put("labels.csv", labels);
    if let Ok(rec) = read_recording(&path, Some(Format::Csv), &options(flags)) {
        exercise(&rec);
    }
});
