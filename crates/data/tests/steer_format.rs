//! The packed `.steer` format under good and bad input: a round trip of a small dataset, then
//! every kind of damage (empty, truncated, bit flips, foreign files, future versions, absurd
//! headers) must give an error naming the file and the problem, never a panic.
//!
//! A counting global allocator records the largest single allocation, so that the test of a
//! header claiming 10^12 frames can check that it is rejected without allocating for them.
#![allow(unsafe_code)] // the counting allocator below

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use steerlab_data::lanes::{FrameLanes, LANES_RECORD_F32};
use steerlab_data::mirror::mirror_planar;
use steerlab_data::preprocess::PreprocessConfig;
use steerlab_data::split::{SplitOptions, assign_splits};
use steerlab_data::steer::{DatasetMeta, FrameRecord, SteerDataset, SteerWriter};

/// Largest single allocation request (bytes) since the last reset.
static LARGEST_ALLOC: AtomicUsize = AtomicUsize::new(0);

struct CountingAlloc;

// SAFETY (of the impl): a test-only allocator forwarding every call unchanged to `System`.
// Benefit: lets `absurd_frame_count_is_rejected_without_allocating` prove that no allocation of
// the claimed size happens (nothing else can observe that). Correctness: each method passes its
// arguments straight to the same method of `System`, which upholds the `GlobalAlloc` contract;
// the only addition is a relaxed atomic maximum, which neither allocates nor panics.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST_ALLOC.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: the caller upholds `GlobalAlloc::alloc`'s contract (non-zero size), which
        // is `System.alloc`'s.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        LARGEST_ALLOC.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: as `alloc`: the caller's contract is `System.alloc_zeroed`'s.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` was allocated by this allocator, i.e. by `System`, with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST_ALLOC.fetch_max(new_size, Ordering::Relaxed);
        // SAFETY: `ptr` came from `System` with `layout`; the caller guarantees a valid
        // non-zero `new_size`, as `System.realloc` requires.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

const W: u32 = 8;
const H: u32 = 6;
const N: usize = 10;

fn meta(has_lanes: bool) -> DatasetMeta {
    let pre = PreprocessConfig {
        width: W,
        height: H,
        ..PreprocessConfig::default()
    };
    let mut m = DatasetMeta::yuv(pre, "steer_format test");
    m.has_lanes = has_lanes;
    m.split = SplitOptions {
        fractions: [0.6, 0.2, 0.2],
        block_s: 1.0,
    };
    m
}

/// Frame `i`: distinct bytes per frame, row and column, so flips and mix-ups show.
fn image(i: usize) -> Vec<u8> {
    (0..3 * H * W)
        .map(|p| (i as u32 * 37 + p * 11 + p / W) as u8)
        .collect()
}

fn record(i: usize, with_lanes: bool) -> FrameRecord {
    let x = i as f32;
    FrameRecord {
        steering_deg: (x - 4.5) * 3.25,
        timestamp_s: 100.0 + i as f64 * 0.5,
        sequence_id: (i / 5) as u32,
        speed_mps: (i % 2 == 0).then_some(20.0 + x),
        lanes: (with_lanes && i % 3 != 0).then(|| FrameLanes {
            left: vec![[1.0 + x / 10.0, 6.0], [3.5, 0.5]],
            right: vec![[7.0, 6.0], [4.5, 0.5], [4.25, 0.0]],
            roi: vec![[0.0, 6.0], [3.0, 1.0], [5.0, 1.0], [8.0, 6.0]],
        }),
    }
}

fn write(path: &Path, has_lanes: bool, n: usize) {
    let mut w = SteerWriter::create(path, meta(has_lanes)).unwrap();
    for i in 0..n {
        w.push(&image(i), &record(i, has_lanes)).unwrap();
    }
    w.finish().unwrap();
}

/// A fresh dataset file in a temporary folder, and its bytes.
fn sample(has_lanes: bool) -> (tempfile::TempDir, PathBuf, Vec<u8>) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("data.steer");
    write(&path, has_lanes, N);
    let bytes = std::fs::read(&path).unwrap();
    (dir, path, bytes)
}

fn u64_at(b: &[u8], o: usize) -> u64 {
    u64::from_le_bytes(b[o..o + 8].try_into().unwrap())
}

/// (header offset, header length) from the prologue.
fn header_span(b: &[u8]) -> (usize, usize) {
    (u64_at(b, 16) as usize, u64_at(b, 24) as usize)
}

fn fix_prologue_crc(b: &mut [u8]) {
    let c = crc32fast::hash(&b[0..40]);
    b[40..44].copy_from_slice(&c.to_le_bytes());
}

/// The file with its JSON header edited by `f`, with correct header and prologue checksums.
fn patch_header(b: &[u8], f: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
    let (hoff, hlen) = header_span(b);
    let mut v: serde_json::Value = serde_json::from_slice(&b[hoff..hoff + hlen]).unwrap();
    f(&mut v);
    let json = serde_json::to_vec(&v).unwrap();
    with_header_bytes(b, &json)
}

/// The file with `json` as its header bytes, with correct header and prologue checksums.
fn with_header_bytes(b: &[u8], json: &[u8]) -> Vec<u8> {
    let (hoff, _) = header_span(b);
    let mut out = b[..hoff].to_vec();
    out.extend_from_slice(json);
    out[24..32].copy_from_slice(&(json.len() as u64).to_le_bytes());
    out[32..36].copy_from_slice(&crc32fast::hash(json).to_le_bytes());
    fix_prologue_crc(&mut out);
    out
}

/// Overwrites byte `off` of `file` with `value`.
fn put_byte(file: &mut std::fs::File, off: usize, value: u8) {
    use std::io::{Seek, SeekFrom, Write};
    file.seek(SeekFrom::Start(off as u64)).unwrap();
    file.write_all(&[value]).unwrap();
}

/// Writes `bytes` to `name` in `dir` and opens it, expecting an error that names the file and
/// contains `what`.
fn expect_err(dir: &Path, name: &str, bytes: &[u8], what: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    let msg = match SteerDataset::open(&p) {
        Ok(_) => panic!("{name}: opened, expected an error containing {what:?}"),
        Err(e) => e.to_string(),
    };
    assert!(
        msg.contains(name),
        "{name}: error does not name the file: {msg}"
    );
    assert!(msg.contains(what), "{name}: expected {what:?} in: {msg}");
    msg
}

#[test]
fn round_trip_with_and_without_lanes() {
    for has_lanes in [false, true] {
        let (_dir, path, _) = sample(has_lanes);
        let ds = SteerDataset::open(&path).unwrap();
        assert_eq!(ds.len(), N);
        assert_eq!(ds.meta(), &meta(has_lanes));
        let recs: Vec<FrameRecord> = (0..N).map(|i| record(i, has_lanes)).collect();
        let ts: Vec<f64> = recs.iter().map(|r| r.timestamp_s).collect();
        let seq: Vec<u32> = recs.iter().map(|r| r.sequence_id).collect();
        let splits = assign_splits(&ts, &seq, &meta(has_lanes).split);
        assert!(
            splits.windows(2).any(|w| w[0] != w[1]),
            "several splits used"
        );
        assert_eq!(ds.splits(), &splits[..]);
        assert_eq!(ds.timestamps_s(), &ts[..]);
        assert_eq!(ds.sequence_ids(), &seq[..]);
        for (i, r) in recs.iter().enumerate() {
            assert_eq!(ds.image(i), &image(i)[..]);
            let f = ds.frame(i, false);
            assert_eq!(&f.image[..], &image(i)[..]);
            assert_eq!(f.steering_deg, r.steering_deg);
            assert_eq!(f.timestamp_s, r.timestamp_s);
            assert_eq!(f.sequence_id, r.sequence_id);
            assert_eq!(f.speed_mps, r.speed_mps);
            assert_eq!(f.split, splits[i]);
            assert_eq!(f.lanes, r.lanes, "frame {i}");
            assert_eq!(ds.lanes(i), r.lanes);

            let m = ds.frame(i, true);
            assert_eq!(m.steering_deg, -r.steering_deg);
            assert_eq!(&m.image[..], &mirror_planar(&image(i), W as usize)[..]);
            assert_eq!(
                m.image[0],
                image(i)[W as usize - 1],
                "first pixel is the last of row 0"
            );
            assert_eq!(m.lanes, r.lanes.as_ref().map(|l| l.mirrored(W as f32)));
            assert_eq!(
                (m.timestamp_s, m.sequence_id, m.split, m.speed_mps),
                (f.timestamp_s, f.sequence_id, f.split, f.speed_mps)
            );
        }
        let unverified = SteerDataset::open_unverified(&path).unwrap();
        assert_eq!(unverified.steering_deg(), ds.steering_deg());
        assert!(ds.checksum().starts_with("crc32:"));
    }
}

#[test]
fn empty_dataset_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.steer");
    write(&path, true, 0);
    let ds = SteerDataset::open(&path).unwrap();
    assert!(ds.is_empty());
    assert!(ds.splits().is_empty());
}

#[test]
fn empty_and_foreign_files_are_rejected() {
    let (dir, _, bytes) = sample(false);
    let d = dir.path();
    expect_err(d, "empty.steer", b"", "shorter than the 64-byte prologue");
    expect_err(
        d,
        "short.txt",
        b"frame,steering_deg\n0.jpg,1.5\n",
        "shorter than",
    );
    let mut png = b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR".to_vec();
    png.resize(200, 0);
    expect_err(d, "image.png", &png, "not a .steer file");
    let text = "frame,timestamp_s,steering_deg\n".repeat(10);
    expect_err(d, "labels.csv", text.as_bytes(), "not a .steer file");
    // Right magic, nothing else.
    let mut only_magic = bytes[..8].to_vec();
    only_magic.resize(64, 0);
    expect_err(d, "magic.steer", &only_magic, "prologue checksum mismatch");
}

#[test]
fn truncations_are_rejected() {
    let (dir, _, bytes) = sample(true);
    let d = dir.path();
    let (hoff, hlen) = header_span(&bytes);
    assert_eq!(hoff + hlen, bytes.len());
    let images_end = 64 + N * 3 * (W * H) as usize;
    let cases = [
        (10, "shorter than the 64-byte prologue"),
        (63, "shorter than the 64-byte prologue"),
        (64, "lies outside"),
        (64 + 100, "lies outside"),        // inside the images
        (images_end + 20, "lies outside"), // inside the labels
        (hoff, "lies outside"),            // header missing
        (hoff + hlen / 2, "lies outside"), // inside the header
        (bytes.len() - 1, "lies outside"),
    ];
    for (len, what) in cases {
        expect_err(d, &format!("cut{len}.steer"), &bytes[..len], what);
    }
    // Every length, shortening one file: an error, never a panic.
    let p = d.join("cut.steer");
    std::fs::write(&p, &bytes).unwrap();
    let file = std::fs::OpenOptions::new().write(true).open(&p).unwrap();
    for len in (0..bytes.len()).rev() {
        file.set_len(len as u64).unwrap();
        let e = SteerDataset::open(&p)
            .err()
            .unwrap_or_else(|| panic!("length {len} opened"));
        assert!(e.to_string().contains("cut.steer"), "{e}");
    }
}

#[test]
fn bit_flips_are_detected_where_they_happen() {
    let (dir, _, bytes) = sample(true);
    let d = dir.path();
    let (hoff, _) = header_span(&bytes);
    let named = [
        (3, "not a .steer file"),               // magic
        (9, "prologue checksum mismatch"),      // version
        (20, "prologue checksum mismatch"),     // header offset
        (41, "prologue checksum mismatch"),     // the checksum itself
        (64, "data checksum mismatch"),         // first image byte
        (64 + 500, "data checksum mismatch"),   // inside the images
        (hoff - 3, "data checksum mismatch"),   // labels
        (hoff + 2, "header checksum mismatch"), // header
        (bytes.len() - 1, "header checksum mismatch"),
    ];
    for (off, what) in named {
        let mut b = bytes.clone();
        b[off] ^= 0x10;
        expect_err(d, &format!("flip{off}.steer"), &b, what);
    }
    // Every byte: the error of its region. Bytes 44..64 are the prologue's zero padding,
    // covered by no checksum and read by nobody, so a flip there is harmless.
    // One file patched in place (rewriting whole files is slow on some file systems).
    let p = d.join("flip.steer");
    std::fs::write(&p, &bytes).unwrap();
    let mut file = std::fs::OpenOptions::new().write(true).open(&p).unwrap();
    for (off, &byte) in bytes.iter().enumerate() {
        put_byte(&mut file, off, byte ^ (1 << (off % 8)));
        let r = SteerDataset::open(&p);
        put_byte(&mut file, off, byte);
        if (44..64).contains(&off) {
            assert!(r.is_ok(), "padding byte {off}");
            continue;
        }
        let msg = r
            .err()
            .unwrap_or_else(|| panic!("flip at {off} opened"))
            .to_string();
        let want = match off {
            0..8 => "not a .steer file",
            8..44 => "prologue checksum mismatch",
            o if o < hoff => "data checksum mismatch",
            _ => "header checksum mismatch",
        };
        assert!(
            msg.contains("flip.steer") && msg.contains(want),
            "byte {off}: {msg}"
        );
    }
}

#[test]
fn future_version_is_refused_by_the_version_check() {
    let (dir, _, mut bytes) = sample(false);
    bytes[8..12].copy_from_slice(&2u32.to_le_bytes());
    fix_prologue_crc(&mut bytes);
    let msg = expect_err(
        dir.path(),
        "v2.steer",
        &bytes,
        "format version 2 is not supported",
    );
    assert!(msg.contains("reads version 1"), "{msg}");
}

#[test]
fn absurd_frame_count_is_rejected_without_allocating() {
    let (dir, _, bytes) = sample(true);
    let d = dir.path();
    const HUGE: u64 = 1_000_000_000_000;
    // Only the count changed: the sections do not match it.
    let a = patch_header(&bytes, |h| h["count"] = HUGE.into());
    // The count and every section length consistent with it: the sections exceed the file.
    let b = patch_header(&bytes, |h| {
        h["count"] = HUGE.into();
        let per_frame = [
            ("images", 3 * (W * H) as u64),
            ("steering_deg", 4),
            ("timestamp_s", 8),
            ("sequence_id", 4),
            ("split", 1),
            ("speed_mps", 4),
            ("lanes", 4 * LANES_RECORD_F32 as u64),
        ];
        for (name, elem) in per_frame {
            h["sections"][name]["len"] = (HUGE * elem).into();
        }
    });
    // A count whose byte size overflows u64.
    let c = patch_header(&bytes, |h| h["count"] = u64::MAX.into());
    let files = [
        ("huge_a.steer", a),
        ("huge_b.steer", b),
        ("huge_c.steer", c),
    ];
    for (name, bytes) in &files {
        let p = d.join(name);
        std::fs::write(&p, bytes).unwrap();
    }
    for (name, _) in &files {
        let p = d.join(name);
        LARGEST_ALLOC.store(0, Ordering::Relaxed);
        let r = SteerDataset::open(&p);
        let largest = LARGEST_ALLOC.load(Ordering::Relaxed);
        let msg = r.err().expect("huge count opened").to_string();
        assert!(msg.contains(name) && msg.contains("does not fit"), "{msg}");
        assert!(largest < 64 << 20, "{name}: allocated {largest} bytes");
    }
}

#[test]
fn inconsistent_headers_are_rejected() {
    let (dir, _, bytes) = sample(true);
    let d = dir.path();
    let no_lanes = patch_header(&bytes, |h| h["meta"]["has_lanes"] = false.into());
    expect_err(d, "lanes.steer", &no_lanes, "`has_lanes` disagrees");
    let zero = patch_header(&bytes, |h| h["meta"]["width"] = 0.into());
    expect_err(d, "zero.steer", &zero, "is empty");
    let unknown = patch_header(&bytes, |h| h["extra"] = 1.into());
    expect_err(d, "unknown.steer", &unknown, "header is not valid");
    let not_json = with_header_bytes(&bytes, b"{\"count\": ");
    expect_err(d, "json.steer", &not_json, "header is not valid");
    let overlap = patch_header(&bytes, |h| {
        h["sections"]["split"]["offset"] = 10_000_000.into()
    });
    expect_err(d, "overlap.steer", &overlap, "section `split`");
    // The header length itself pointing past the end.
    let mut long = bytes.clone();
    long[24..32].copy_from_slice(&(u64::MAX - 10).to_le_bytes());
    fix_prologue_crc(&mut long);
    expect_err(d, "hlen.steer", &long, "lies outside");
}

/// `meta.labelled`: absent (every labelled file) or `true` reads as labelled; `false` on a file
/// whose angles are not all 0.0 is rejected, naming the frame and value.
#[test]
fn labelled_key_is_checked() {
    let (dir, _, bytes) = sample(false);
    let d = dir.path();
    let (hoff, hlen) = header_span(&bytes);
    let header: serde_json::Value = serde_json::from_slice(&bytes[hoff..hoff + hlen]).unwrap();
    assert!(header["meta"].get("labelled").is_none());
    let explicit = patch_header(&bytes, |h| h["meta"]["labelled"] = true.into());
    let p = d.join("explicit.steer");
    std::fs::write(&p, &explicit).unwrap();
    assert!(SteerDataset::open(&p).unwrap().is_labelled());
    let claims = patch_header(&bytes, |h| h["meta"]["labelled"] = false.into());
    let e = expect_err(d, "claims.steer", &claims, "in an unlabelled dataset");
    assert!(e.contains("frame 0") && e.contains("-14.625"), "{e}");
    let not_bool = patch_header(&bytes, |h| h["meta"]["labelled"] = "no".into());
    expect_err(d, "notbool.steer", &not_bool, "header is not valid");
}

/// A crafted header whose frame size overflows `usize` must be an error, not a panic
/// (regression: the product was once computed unchecked).
#[test]
fn overflowing_frame_size_is_an_error() {
    let (dir, _, bytes) = sample(false);
    let huge = patch_header(&bytes, |h| {
        h["count"] = 0.into();
        for k in ["channels", "height", "width"] {
            h["meta"][k] = 4_000_000_000u32.into();
        }
        for k in [
            "images",
            "steering_deg",
            "timestamp_s",
            "sequence_id",
            "split",
            "speed_mps",
        ] {
            h["sections"][k]["len"] = 0.into();
        }
    });
    expect_err(dir.path(), "size.steer", &huge, "empty or absurd");
}

/// The writer must not produce a file its own reader rejects (regression: a zero-width
/// dataset was once written and then refused on open).
#[test]
fn writer_rejects_empty_frame_size() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("zero.steer");
    let mut m = meta(false);
    m.width = 0;
    let written = SteerWriter::create(&path, m).and_then(|mut w| {
        w.push(&[], &record(0, false))?;
        w.finish()
    });
    if written.is_ok() {
        let r = SteerDataset::open(&path);
        assert!(
            r.is_ok(),
            "the writer wrote a file its reader rejects: {:?}",
            r.err()
        );
    }
}

#[test]
fn writer_is_atomic() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("data.steer");
    let entries = || -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    // Unfinished: nothing at the target; dropped: no file left at all.
    {
        let mut w = SteerWriter::create(&path, meta(true)).unwrap();
        for i in 0..N {
            w.push(&image(i), &record(i, true)).unwrap();
        }
        assert_eq!(w.len(), N as u64);
        assert!(!path.exists());
    }
    assert!(!path.exists());
    assert!(entries().is_empty(), "left behind: {:?}", entries());

    // Finished: only the target.
    write(&path, true, N);
    assert_eq!(entries(), vec!["data.steer".to_string()]);
    let old = std::fs::read(&path).unwrap();

    // Rewriting an existing file leaves the old content until `finish`.
    let mut w = SteerWriter::create(&path, meta(false)).unwrap();
    w.push(&image(0), &record(0, false)).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), old);
    drop(w);
    assert_eq!(std::fs::read(&path).unwrap(), old);
    assert_eq!(entries(), vec!["data.steer".to_string()]);
    write(&path, false, 3);
    assert_eq!(SteerDataset::open(&path).unwrap().len(), 3);

    // A bad frame is refused without spoiling the writer.
    let mut w = SteerWriter::create(&path, meta(false)).unwrap();
    assert!(w.push(&[0u8; 5], &record(0, false)).is_err());
    let mut nan = record(0, false);
    nan.steering_deg = f32::NAN;
    assert!(w.push(&image(0), &nan).is_err());
    assert!(w.is_empty());
}

#[test]
fn writer_output_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    for has_lanes in [false, true] {
        let (a, b) = (dir.path().join("a.steer"), dir.path().join("b.steer"));
        write(&a, has_lanes, N);
        write(&b, has_lanes, N);
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    }
}

#[test]
fn missing_file_names_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("absent.steer");
    let e = SteerDataset::open(&p).err().unwrap().to_string();
    assert!(e.contains("absent.steer"), "{e}");
    // A missing folder is created; a folder that cannot exist (below a file) is an error
    // naming the output.
    let made = dir.path().join("new/dir/x.steer");
    write(&made, false, N);
    assert!(made.is_file());
    let file = dir.path().join("plain.txt");
    std::fs::write(&file, "not a folder").unwrap();
    let e = SteerWriter::create(file.join("x.steer"), meta(false))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("x.steer"), "{e}");
}
