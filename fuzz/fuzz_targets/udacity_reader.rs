//! Fuzz target: the Udacity reader on an arbitrary `driving_log.csv`. The first byte picks reader
//! options (skip bad rows, source FPS, norm range, camera, extreme scales). Any error is fine; a panic is a finding.
#![no_main]

use libfuzzer_sys::fuzz_target;
use steerlab_data::readers::{Format, read_recording};
use steerlab_fuzz::{exercise, options, put};

fuzz_target!(|data: &[u8]| {
    let Some((&flags, rest)) = data.split_first() else {
        return;
    };
    let path = put("driving_log.csv", rest);
    if let Ok(rec) = read_recording(&path, Some(Format::Udacity), &options(flags)) {
        exercise(&rec);
    }
});
