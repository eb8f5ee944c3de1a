//! A systematic table of bad inputs, each run through the built `steerlab` binary: the command
//! must fail with exit code 1, print no panic, and name the file, the line or field, and the
//! problem. The inputs are generated here (a tiny dataset, a tiny trained run, hand-made
//! safetensors); the only files are the fuzz-found crash inputs under `tests/corpus/`, which
//! are replayed the same way.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use steerlab_data::test_util::TinySteer;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_steerlab")
}

/// One bad input: what to run and what stderr must say.
struct Case {
    name: &'static str,
    args: Vec<OsString>,
    /// Run through `sh -c` with this prefix (e.g. a file-size limit), the arguments appended.
    shell_prefix: Option<&'static str>,
    /// Every one of these must appear in stderr (file, line/field, problem).
    expect: Vec<String>,
}

fn case(name: &'static str, args: &[&dyn AsRef<std::ffi::OsStr>], expect: &[&str]) -> Case {
    Case {
        name,
        args: args.iter().map(|a| a.as_ref().to_os_string()).collect(),
        shell_prefix: None,
        expect: expect.iter().map(|s| s.to_string()).collect(),
    }
}

fn write_jpeg(path: &Path, w: u32, h: u32) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    image::RgbImage::from_fn(w, h, |x, y| image::Rgb([x as u8, y as u8, 90]))
        .save(path)
        .unwrap();
}

/// A folder with `n` 64×40 JPEG frames `frames/NNNNNN.jpg` (and `IMG/` copies named the
/// Udacity way) and the label file `name` holding `text`.
fn folder(root: &Path, case: &str, n: usize, name: &str, text: &str) -> PathBuf {
    let d = root.join(case);
    std::fs::create_dir_all(&d).unwrap();
    for i in 0..n {
        write_jpeg(&d.join(format!("frames/{i:06}.jpg")), 64, 40);
    }
    std::fs::write(d.join(name), text).unwrap();
    d
}

/// `n` generic-CSV rows `frames/i.jpg,t,steer` at 10 FPS.
fn csv_rows(n: usize) -> String {
    let mut s = String::from("frame,timestamp_s,steering_deg\n");
    for i in 0..n {
        s += &format!(
            "frames/{i:06}.jpg,{:.1},{}\n",
            i as f64 * 0.1,
            i as f64 - 2.0
        );
    }
    s
}

/// `rows` (a header and data lines) with a `sequence_id` column, every row in sequence 0.
fn with_sequence_ids(rows: &str) -> String {
    rows.lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                format!("{l},sequence_id\n")
            } else {
                format!("{l},0\n")
            }
        })
        .collect()
}

/// A valid 3×66×200 `.steer` file of `n` frames at 10 FPS, splits in 0.5 s blocks.
fn steer_file(path: &Path, n: usize) {
    TinySteer::new(n)
        .source("bad-input test")
        .split([0.6, 0.2, 0.2], 0.5)
        .image(|i, img| {
            for (k, b) in img.iter_mut().enumerate() {
                *b = ((k + i * 7) % 251) as u8;
            }
        })
        .steering(|i, _| (i % 5) as f32 - 2.0)
        .write(path);
}

/// A safetensors file from `(name, dtype, shape, data)` and metadata.
fn safetensors(path: &Path, tensors: &[(&str, &str, &[u64], Vec<u8>)], meta: &[(&str, &str)]) {
    let mut header = serde_json::Map::new();
    if !meta.is_empty() {
        let m: serde_json::Map<String, serde_json::Value> = meta
            .iter()
            .map(|(k, v)| (k.to_string(), serde_json::Value::from(*v)))
            .collect();
        header.insert("__metadata__".into(), m.into());
    }
    let mut data = Vec::new();
    for (name, dtype, shape, bytes) in tensors {
        header.insert(
            name.to_string(),
            serde_json::json!({"dtype": dtype, "shape": shape, "data_offsets": [data.len(), data.len() + bytes.len()]}),
        );
        data.extend_from_slice(bytes);
    }
    let mut json = serde_json::to_vec(&header).unwrap();
    while json.len() % 8 != 0 {
        json.push(b' ');
    }
    let mut out = (json.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&json);
    out.extend_from_slice(&data);
    std::fs::write(path, out).unwrap();
}

/// A trained one-epoch PilotNet run on a 40-frame dataset, made once: (data, run).
fn trained() -> &'static (PathBuf, PathBuf) {
    static RUN: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = steerlab_data::test_util::fixture_dir(
            Path::new(env!("CARGO_TARGET_TMPDIR")),
            "bad-inputs",
        );
        std::fs::create_dir_all(&dir).unwrap();
        let data = dir.join("d.steer");
        steer_file(&data, 40);
        let run = dir.join("run");
        let out = Command::new(bin())
            .args([
                "-q",
                "--threads",
                "1",
                "train",
                "--arch",
                "pilotnet",
                "--epochs",
                "1",
            ])
            .args(["--batch", "8", "--device", "cpu", "--data"])
            .arg(&data)
            .arg("--out")
            .arg(&run)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        (data, run)
    })
}

/// A copy of the trained run in `root/name`, with `edit` applied to it.
fn run_copy(root: &Path, name: &str, edit: impl FnOnce(&Path)) -> PathBuf {
    let (_, run) = trained();
    let d = root.join(name);
    std::fs::create_dir_all(&d).unwrap();
    for e in std::fs::read_dir(run).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), d.join(e.file_name())).unwrap();
    }
    edit(&d);
    d
}

/// Rewrites the prologue checksum of a `.steer` file after `edit` changed it (so the reader
/// gets past the CRC to the field under test).
fn steer_patch(path: &Path, edit: impl FnOnce(&mut Vec<u8>)) {
    let mut b = std::fs::read(path).unwrap();
    edit(&mut b);
    let crc = crc32fast::hash(&b[0..40]);
    b[40..44].copy_from_slice(&crc.to_le_bytes());
    std::fs::write(path, b).unwrap();
}

/// Rewrites the JSON header of a `.steer` file through `edit` (same length required: the
/// header is padded with spaces) and fixes both checksums.
fn steer_header_patch(path: &Path, edit: impl FnOnce(&str) -> String) {
    let mut b = std::fs::read(path).unwrap();
    let hoff = u64::from_le_bytes(b[16..24].try_into().unwrap()) as usize;
    let hlen = u64::from_le_bytes(b[24..32].try_into().unwrap()) as usize;
    let old = String::from_utf8(b[hoff..hoff + hlen].to_vec()).unwrap();
    let new = edit(&old);
    // Compact JSON leaves room for longer values.
    let new = serde_json::from_str::<serde_json::Value>(&new).map_or(new, |v| v.to_string());
    let mut new = new.into_bytes();
    assert!(new.len() <= hlen, "patched header must not grow");
    new.resize(hlen, b' ');
    b[hoff..hoff + hlen].copy_from_slice(&new);
    let hcrc = crc32fast::hash(&new);
    b[32..36].copy_from_slice(&hcrc.to_le_bytes());
    let crc = crc32fast::hash(&b[0..40]);
    b[40..44].copy_from_slice(&crc.to_le_bytes());
    std::fs::write(path, b).unwrap();
}

fn f32s(n: usize) -> Vec<u8> {
    (0..n)
        .flat_map(|i| (i as f32 * 1e-3).to_le_bytes())
        .collect()
}

/// Every case of the table (see the module docs).
fn cases(root: &Path) -> Vec<Case> {
    let mut v = Vec::new();
    let p = |d: &Path, f: &str| d.join(f);
    let prep = |input: &Path, extra: &[&str], expect: &[&str], name: &'static str| {
        let mut args: Vec<OsString> = vec!["prepare".into(), "--input".into(), input.into()];
        args.extend(extra.iter().map(OsString::from));
        args.push("--out".into());
        args.push(input.join("out.steer").into());
        Case {
            name,
            args,
            shell_prefix: None,
            expect: expect.iter().map(|s| s.to_string()).collect(),
        }
    };

    // ---- generic CSV ----
    let d = folder(
        root,
        "csv_no_frame",
        2,
        "labels.csv",
        "image,steering_deg\na.jpg,1\n",
    );
    v.push(prep(
        &d,
        &[],
        &["labels.csv:1", "no `frame` column"],
        "csv: no frame column",
    ));
    let d = folder(
        root,
        "csv_no_steer",
        2,
        "labels.csv",
        "frame,angle\nframes/000000.jpg,1\n",
    );
    v.push(prep(
        &d,
        &[],
        &["labels.csv:1", "no steering column", "steering_deg"],
        "csv: no steering column",
    ));
    let d = folder(
        root,
        "csv_two_steer",
        2,
        "labels.csv",
        "frame,timestamp_s,steering_deg,steering_rad\nframes/000000.jpg,0,1,0.1\n",
    );
    v.push(prep(
        &d,
        &[],
        &["labels.csv:1", "more than one steering column"],
        "csv: two steering columns",
    ));
    let text = csv_rows(4).replace("frames/000001.jpg,0.1,-1", "frames/000001.jpg,0.1,left");
    let d = folder(root, "csv_text_angle", 4, "labels.csv", &text);
    v.push(prep(
        &d,
        &[],
        &["labels.csv:3", "steering_deg", "\"left\" is not a number"],
        "csv: angle is text",
    ));
    let text = csv_rows(4).replace("frames/000002.jpg,0.2,0", "frames/000002.jpg,0.2,NaN");
    let d = folder(root, "csv_nan", 4, "labels.csv", &text);
    v.push(prep(
        &d,
        &[],
        &["labels.csv:4", "\"NaN\" is not a finite number"],
        "csv: NaN angle",
    ));
    let text = csv_rows(4).replace("frames/000002.jpg,0.2,0", "frames/000002.jpg,0.2,-inf");
    let d = folder(root, "csv_inf", 4, "labels.csv", &text);
    v.push(prep(
        &d,
        &[],
        &["labels.csv:4", "\"-inf\" is not a finite number"],
        "csv: infinite angle",
    ));
    let text = csv_rows(4).replace("frames/000003.jpg,0.3,1", "frames/000003.jpg,0.3,1e300");
    let d = folder(root, "csv_huge", 4, "labels.csv", &text);
    v.push(prep(
        &d,
        &[],
        &["labels.csv:5", "1e300", "wrong unit?"],
        "csv: huge angle",
    ));
    let text = csv_rows(4)
        .replace("steering_deg", "steering_rad")
        .replace(",0.3,1\n", ",0.3,45\n");
    let d = folder(root, "csv_rad_as_deg", 4, "labels.csv", &text);
    v.push(prep(
        &d,
        &[],
        &["labels.csv:5", "steering_rad", "\"45\"", "wrong unit?"],
        "csv: degrees in a radian column",
    ));
    let text = csv_rows(3).replace("steering_deg", "steering_norm");
    let d = folder(root, "csv_norm_no_range", 3, "labels.csv", &text);
    v.push(prep(
        &d,
        &[],
        &["labels.csv", "steering_norm", "--norm-range-deg"],
        "csv: normalised without range",
    ));
    let text = csv_rows(4).replace("frames/000002.jpg,0.2", "frames/000002.jpg,0.1");
    let d = folder(root, "csv_dup_ts", 4, "labels.csv", &text);
    v.push(prep(
        &d,
        &[],
        &["labels.csv:4", "timestamp_s 0.1", "not after", "line 3"],
        "csv: duplicate timestamp",
    ));
    // Out of order inside a sequence the file names (without `sequence_id`, going back in
    // time starts a new sequence: a session appended to the log).
    let text =
        with_sequence_ids(&csv_rows(4)).replace("frames/000003.jpg,0.3", "frames/000003.jpg,0.05");
    let d = folder(root, "csv_order_ts", 4, "labels.csv", &text);
    v.push(prep(
        &d,
        &[],
        &[
            "labels.csv:5",
            "timestamp_s 0.05",
            "timestamps must increase",
        ],
        "csv: out-of-order timestamp",
    ));
    // Option values: the library names the option, the CLI adds the flag it came from.
    let d = folder(root, "csv_options", 4, "labels.csv", &csv_rows(4));
    v.push(prep(
        &d,
        &["--session-gap-s", "0"],
        &["--session-gap-s 0", "reader.session_gap_s", "positive"],
        "prepare: zero session gap",
    ));
    v.push(prep(
        &d,
        &["--block-s", "0"],
        &["--block-s 0", "split.block_s", "positive"],
        "prepare: zero split block",
    ));
    v.push(prep(
        &d,
        &["--select", "3", "--min-gap-s=-1"],
        &["--min-gap-s -1", "select.min_gap_s", "non-negative"],
        "prepare: negative selection gap",
    ));
    let text = csv_rows(3).replace("frames/000001.jpg,0.1", "frames/000001.jpg,-0.1");
    let d = folder(root, "csv_neg_ts", 3, "labels.csv", &text);
    v.push(prep(
        &d,
        &[],
        &["labels.csv:3", "timestamp_s", "negative"],
        "csv: negative timestamp",
    ));
    let text = csv_rows(3).replace("frames/000001.jpg,0.1,-1", "frames/000001.jpg,0.1");
    let d = folder(root, "csv_ragged", 3, "labels.csv", &text);
    v.push(prep(
        &d,
        &[],
        &["labels.csv:3", "malformed row"],
        "csv: ragged row",
    ));
    let text = csv_rows(3).replace("frames/000002.jpg", "frames/missing.jpg");
    let d = folder(root, "csv_missing_img", 3, "labels.csv", &text);
    v.push(prep(
        &d,
        &[],
        &["labels.csv:4", "missing.jpg", "listed but not found"],
        "csv: missing image",
    ));
    let d = folder(root, "csv_corrupt_img", 3, "labels.csv", &csv_rows(3));
    std::fs::write(
        d.join("frames/000001.jpg"),
        b"\xff\xd8\xff\xe0 not really a jpeg",
    )
    .unwrap();
    v.push(prep(
        &d,
        &[],
        &["000001.jpg", "cannot decode", "labels.csv:3"],
        "csv: corrupt image",
    ));
    let d = folder(root, "csv_mixed_sizes", 3, "labels.csv", &csv_rows(3));
    write_jpeg(&d.join("frames/000002.jpg"), 80, 40);
    v.push(prep(
        &d,
        &[],
        &["000002.jpg", "80×40", "64×40"],
        "csv: images of mixed sizes",
    ));
    let d = folder(
        root,
        "csv_empty",
        0,
        "labels.csv",
        "frame,timestamp_s,steering_deg\n",
    );
    v.push(prep(
        &d,
        &[],
        &["labels.csv:1", "no frames: only a header"],
        "csv: empty dataset",
    ));
    let text = csv_rows(3)
        .replace(",timestamp_s", "")
        .replace(",0.0,", ",")
        .replace(",0.1,", ",")
        .replace(",0.2,", ",");
    let d = folder(root, "csv_no_ts", 3, "labels.csv", &text);
    v.push(prep(
        &d,
        &[],
        &["labels.csv", "timestamp_s", "--source-fps"],
        "csv: no timestamps, no FPS",
    ));
    let d = folder(
        root,
        "csv_bad_seq",
        2,
        "labels.csv",
        "frame,timestamp_s,steering_deg,sequence_id\nframes/000000.jpg,0,1,0\nframes/000001.jpg,0.1,1,-3\n",
    );
    v.push(prep(
        &d,
        &[],
        &["labels.csv:3", "sequence_id", "\"-3\""],
        "csv: negative sequence id",
    ));

    // ---- SullyChen ----
    let d = folder(root, "sully_one_word", 1, "data.txt", "frames/000000.jpg\n");
    v.push(prep(
        &d,
        &["--source-fps", "30"],
        &["data.txt:1", "expected `IMAGE ANGLE"],
        "sullychen: no angle",
    ));
    let d = folder(
        root,
        "sully_bad_date",
        2,
        "data.txt",
        "frames/000000.jpg 1.5,2018-07-01 17:09:44:912\nframes/000001.jpg 2.0,2018-13-45 99:00:00:000\n",
    );
    v.push(prep(
        &d,
        &[],
        &["data.txt:2", "bad date", "2018-13-45"],
        "sullychen: bad date",
    ));
    let d = folder(
        root,
        "sully_nan",
        2,
        "data.txt",
        "frames/000000.jpg 1.5\nframes/000001.jpg nan\n",
    );
    v.push(prep(
        &d,
        &["--source-fps", "30"],
        &["data.txt:2", "\"nan\" is not a finite number"],
        "sullychen: NaN angle",
    ));

    // ---- Udacity ----
    let d = folder(
        root,
        "udacity_cols",
        0,
        "driving_log.csv",
        "center.jpg,left.jpg,right.jpg,0.1\n",
    );
    v.push(prep(
        &d,
        &["--source-fps", "10"],
        &["driving_log.csv:1", "expected 7 columns", "found 4"],
        "udacity: too few columns",
    ));
    let d = folder(
        root,
        "udacity_range",
        0,
        "driving_log.csv",
        "IMG/c.jpg,IMG/l.jpg,IMG/r.jpg,2.5,0,0,10\n",
    );
    write_jpeg(&d.join("IMG/c.jpg"), 64, 40);
    v.push(prep(
        &d,
        &["--source-fps", "10"],
        &[
            "driving_log.csv:1",
            "\"2.5\"",
            "outside the normalised range",
        ],
        "udacity: steering beyond ±1",
    ));
    let d = folder(
        root,
        "udacity_missing",
        0,
        "driving_log.csv",
        "C:\\sim\\IMG\\center_1.jpg,l.jpg,r.jpg,0.1,0,0,10\n",
    );
    v.push(prep(
        &d,
        &["--source-fps", "10"],
        &["driving_log.csv:1", "center_1.jpg", "not found"],
        "udacity: missing image",
    ));

    // ---- .steer files ----
    let good = root.join("good.steer");
    steer_file(&good, 30);
    let bytes = std::fs::read(&good).unwrap();
    let insp =
        |f: &Path, expect: &[&str], name: &'static str| case(name, &[&"inspect", &f], expect);
    let f = root.join("truncated.steer");
    std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    v.push(insp(
        &f,
        &["truncated.steer", "outside the", "truncated?"],
        ".steer: truncated",
    ));
    let f = root.join("short.steer");
    std::fs::write(&f, &bytes[..40]).unwrap();
    v.push(insp(
        &f,
        &[
            "short.steer",
            "40 bytes",
            "shorter than the 64-byte prologue",
        ],
        ".steer: shorter than its prologue",
    ));
    let f = root.join("flipped.steer");
    let mut b = bytes.clone();
    b[64 + 1000] ^= 0x10;
    std::fs::write(&f, b).unwrap();
    v.push(insp(
        &f,
        &["flipped.steer", "data checksum mismatch"],
        ".steer: bit flip in the frames",
    ));
    let f = root.join("flipped_header.steer");
    let mut b = bytes.clone();
    let hoff = u64::from_le_bytes(b[16..24].try_into().unwrap()) as usize;
    b[hoff + 3] ^= 0x01;
    std::fs::write(&f, b).unwrap();
    v.push(insp(
        &f,
        &["flipped_header.steer", "header checksum mismatch"],
        ".steer: bit flip in the header",
    ));
    let f = root.join("foreign.steer");
    std::fs::copy(
        folder(root, "foreign", 1, "x", "").join("frames/000000.jpg"),
        &f,
    )
    .unwrap();
    v.push(insp(
        &f,
        &["foreign.steer", "not a .steer file", "magic"],
        ".steer: a JPEG renamed",
    ));
    let f = root.join("future.steer");
    std::fs::write(&f, &bytes).unwrap();
    steer_patch(&f, |b| b[8..12].copy_from_slice(&2u32.to_le_bytes()));
    v.push(insp(
        &f,
        &["future.steer", "format version 2 is not supported"],
        ".steer: future version",
    ));
    let f = root.join("huge_count.steer");
    std::fs::write(&f, &bytes).unwrap();
    steer_header_patch(&f, |h| {
        let mut v: serde_json::Value = serde_json::from_str(h).unwrap();
        v["count"] = 1_000_000_000_000u64.into();
        serde_json::to_string(&v).unwrap()
    });
    v.push(insp(
        &f,
        &[
            "huge_count.steer",
            "section `images`",
            "1000000000000 frames",
        ],
        ".steer: claims 10^12 frames",
    ));
    let f = root.join("huge_header.steer");
    std::fs::write(&f, &bytes).unwrap();
    steer_patch(&f, |b| {
        b[24..32].copy_from_slice(&(1u64 << 40).to_le_bytes())
    });
    v.push(insp(
        &f,
        &["huge_header.steer", "header at", "outside the"],
        ".steer: header length 2^40",
    ));
    let f = root.join("bad_split.steer");
    std::fs::write(&f, &bytes).unwrap();
    steer_header_patch(&f, |h| h.replacen("\"color_space\"", "\"colour_space\"", 1));
    v.push(insp(
        &f,
        &["bad_split.steer", "header is not valid", "colour_space"],
        ".steer: header with an unknown field",
    ));

    // ---- training data, checkpoints, safetensors ----
    let (data, _) = trained();
    let train_with = |w: &Path, out: &Path, name: &'static str, expect: &[&str]| {
        case(
            name,
            &[
                &"train",
                &"--arch",
                &"pilotnet",
                &"--epochs",
                &"1",
                &"--device",
                &"cpu",
                &"--data",
                data,
                &"--init-weights",
                &w,
                &"--out",
                &out,
            ],
            expect,
        )
    };
    let w = root.join("foreign_names.safetensors");
    safetensors(
        &w,
        &[("encoder.layer0.weight", "F32", &[2, 2], f32s(4))],
        &[],
    );
    v.push(train_with(
        &w,
        &root.join("o1"),
        "safetensors: foreign tensor names",
        &[
            "foreign_names.safetensors",
            "missing tensor `conv1.bias`",
            "[24]",
        ],
    ));
    let w = root.join("wrong_shape.safetensors");
    safetensors(&w, &[("conv1.weight", "F32", &[2, 2], f32s(4))], &[]);
    v.push(train_with(
        &w,
        &root.join("o2"),
        "safetensors: wrong shape",
        &["wrong_shape.safetensors", "conv1.weight", "[2, 2]"],
    ));
    let w = root.join("wrong_dtype.safetensors");
    safetensors(
        &w,
        &[("conv1.weight", "I64", &[24, 3, 5, 5], vec![0; 8 * 24 * 75])],
        &[],
    );
    v.push(train_with(
        &w,
        &root.join("o3"),
        "safetensors: integer weights",
        &["wrong_dtype.safetensors", "conv1.weight", "I64"],
    ));
    let w = root.join("bad_scale.safetensors");
    safetensors(
        &w,
        &[("conv1.weight", "F32", &[24, 3, 5, 5], f32s(24 * 75))],
        &[("steerlab.target_scale_deg", "-inf")],
    );
    v.push(train_with(
        &w,
        &root.join("o4"),
        "safetensors: non-positive target scale",
        &["bad_scale.safetensors", "steerlab.target_scale_deg", "-inf"],
    ));
    let w = root.join("huge_len.safetensors");
    std::fs::write(&w, [0xff; 16]).unwrap();
    v.push(train_with(
        &w,
        &root.join("o5"),
        "safetensors: header length 2^64-1",
        &["huge_len.safetensors", "header length"],
    ));
    let r = run_copy(root, "run_truncated", |d| {
        let b = std::fs::read(d.join("best.safetensors")).unwrap();
        std::fs::write(d.join("best.safetensors"), &b[..b.len() - 100]).unwrap();
    });
    v.push(case(
        "checkpoint: truncated best",
        &[
            &"eval",
            &"--model",
            &r,
            &"--data",
            data,
            &"--out",
            &r.join("e.json"),
        ],
        &["best.safetensors", "truncated"],
    ));
    let r = run_copy(root, "run_unknown_key", |d| {
        let t = std::fs::read_to_string(d.join("config.toml")).unwrap();
        std::fs::write(d.join("config.toml"), t.replace("batch_size", "batch_sise")).unwrap();
    });
    v.push(case(
        "run config: unknown key",
        &[&"train", &"--resume", &r],
        &["config.toml", "line", "batch_sise"],
    ));
    let r = run_copy(root, "run_wrong_type", |d| {
        let t = std::fs::read_to_string(d.join("config.toml")).unwrap();
        let t = t
            .lines()
            .map(|l| {
                if l.starts_with("epochs") {
                    "epochs = \"ten\"".to_string()
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        std::fs::write(d.join("config.toml"), t).unwrap();
    });
    v.push(case(
        "run config: wrong type",
        &[&"train", &"--resume", &r],
        &["config.toml", "line", "epochs", "\"ten\""],
    ));
    let r = run_copy(root, "run_metrics_lost", |d| {
        std::fs::write(
            d.join("metrics.csv"),
            "epoch,train_loss_deg2,val_mse_deg2,lr\n",
        )
        .unwrap()
    });
    // The run's one epoch is done: resuming a finished run succeeds; a run folder whose
    // checkpoint is ahead of its metrics is caught when more epochs remain.
    let _ = r;
    // Without validation frames training runs (best = last); without train frames it cannot.
    let tiny = root.join("no_train.steer");
    TinySteer::new(4)
        .source("no train split")
        .fps(1.0)
        .split([0.0, 1.0, 0.0], 1.0)
        .image(|_, img| img.fill(9))
        .steering(|_, _| 1.0)
        .write(&tiny);
    v.push(case(
        "train: empty train split",
        &[
            &"train",
            &"--arch",
            &"pilotnet",
            &"--device",
            &"cpu",
            &"--data",
            &tiny,
            &"--out",
            &root.join("o6"),
        ],
        &["no_train.steer", "the train split has no frames"],
    ));
    v.push(case(
        "train: zero batch",
        &[
            &"train",
            &"--arch",
            &"pilotnet",
            &"--device",
            &"cpu",
            &"--batch",
            &"0",
            &"--data",
            data,
            &"--out",
            &root.join("o7"),
        ],
        &["--batch 0", "batch_size", "at least 1"],
    ));

    // ---- experiment configs ----
    let cfg = |name: &str, text: &str| {
        let p = root.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let c = cfg("unknown_key.toml", "seed = 1\n[source]\nframez = 10\n");
    v.push(case(
        "experiment: unknown key",
        &[&"experiment", &c, &"--print-config"],
        &["unknown_key.toml", "line 3", "framez"],
    ));
    let c = cfg(
        "wrong_type.toml",
        "seed = 1\n[pretrain.pilotnet]\nlr = \"fast\"\nl2 = 0.0\nbatch = 8\nepochs = 1\n",
    );
    v.push(case(
        "experiment: wrong type",
        &[&"experiment", &c, &"--print-config"],
        &["wrong_type.toml", "line 3", "lr"],
    ));
    let c = cfg(
        "bad_value.toml",
        "[finetune.pilotnet]\nlr = 1e-4\nl2 = 0.0\nbatch = 8\nepochs = 1\n[finetune.resnet18]\nlr = 1e-4\nl2 = -1.0\nbatch = 8\nepochs = 1\n",
    );
    v.push(case(
        "experiment: negative L2",
        &[&"experiment", &c, &"--print-config"],
        &["bad_value.toml:8", "finetune.resnet18.l2", "-1"],
    ));
    // A stage table may leave keys out (the default study's values), but not misname one.
    let c = cfg(
        "partial.toml",
        "[finetune.resnet18]\nlearning_rate = 1e-4\n",
    );
    v.push(case(
        "experiment: a misnamed key in a stage table",
        &[&"experiment", &c, &"--print-config"],
        &[
            "partial.toml",
            "line 2",
            "unknown field `learning_rate`",
            "`lr`",
        ],
    ));
    let c = cfg("bad_select.toml", "[target]\nframes = 100\nselect = 500\n");
    v.push(case(
        "experiment: select > frames",
        &[&"experiment", &c, &"--print-config"],
        &["bad_select.toml:3", "target.select", "500"],
    ));

    // ---- output folders and a full disk ----
    let blocker = root.join("a_file");
    std::fs::write(&blocker, "x").unwrap();
    let d = folder(root, "csv_ok", 3, "labels.csv", &csv_rows(3));
    v.push(case(
        "prepare: output folder is a file",
        &[
            &"prepare",
            &"--input",
            &d,
            &"--out",
            &blocker.join("out.steer"),
        ],
        &["a_file", "out.steer"],
    ));
    v.push(case(
        "synth: output folder is a file",
        &[
            &"synth",
            &"--domain",
            &"left-hand",
            &"--frames",
            &"5",
            &"--out",
            &blocker.join("sim"),
        ],
        &["a_file"],
    ));
    v.push(case(
        "eval: output folder is a file",
        &[
            &"eval",
            &"--model",
            &trained().1,
            &"--data",
            data,
            &"--out",
            &blocker.join("eval.json"),
        ],
        &["a_file", "eval.json"],
    ));
    let mut full = case(
        "prepare: disk full (64 KB file-size limit)",
        &[
            &"prepare",
            &"--input",
            &d,
            &"--out",
            &root.join("full/out.steer"),
        ],
        &["out.steer", "File too large"],
    );
    // A write past RLIMIT_FSIZE fails with EFBIG once SIGXFSZ is ignored, as on a full disk.
    full.shell_prefix = Some("trap '' XFSZ; ulimit -f 128;");
    v.push(full);
    let mut full = case(
        "train: disk full (64 KB file-size limit)",
        &[
            &"train",
            &"--arch",
            &"pilotnet",
            &"--epochs",
            &"1",
            &"--device",
            &"cpu",
            &"--data",
            data,
            &"--out",
            &root.join("full_run"),
        ],
        &["full_run", "safetensors", "File too large"],
    );
    full.shell_prefix = Some("trap '' XFSZ; ulimit -f 128;");
    v.push(full);
    // A batch that does not fit: ResNet-18 at batch 1024 needs over 10 GB, the process may
    // map 6 GB (libtorch and its CUDA libraries take about 4 of them; batch 8 fits). The CPU
    // allocator's real failure, as CUDA's would be on a GPU.
    let big = root.join("big.steer");
    steer_file(&big, 1800);
    let mut oom = case(
        "train: out of memory at a batch size (6 GB address-space limit)",
        &[
            &"--threads",
            &"1",
            &"train",
            &"--arch",
            &"resnet18",
            &"--batch",
            &"1024",
            &"--epochs",
            &"1",
            &"--device",
            &"cpu",
            &"--data",
            &big,
            &"--out",
            &root.join("oom_run"),
        ],
        &[
            "oom_run",
            "out of memory on cpu in a training step at batch size 1024",
            "GiB free",
            "try a smaller batch size",
        ],
    );
    oom.shell_prefix = Some("ulimit -v 6000000;");
    v.push(oom);
    let _ = p;
    v
}

fn sh_quote(s: &std::ffi::OsStr) -> String {
    format!("'{}'", s.to_string_lossy().replace('\'', "'\\''"))
}

/// Runs one case; returns what went wrong, if anything.
fn check(c: &Case) -> Option<String> {
    let mut cmd = match c.shell_prefix {
        None => {
            let mut cmd = Command::new(bin());
            cmd.arg("-q").args(&c.args);
            cmd
        }
        Some(prefix) => {
            let mut line = format!("{prefix} exec {} -q", sh_quote(bin().as_ref()));
            for a in &c.args {
                line.push(' ');
                line.push_str(&sh_quote(a));
            }
            let mut cmd = Command::new("sh");
            cmd.arg("-c").arg(line);
            cmd
        }
    };
    let out = cmd
        .env("STEERLAB_THREADS", "1")
        .env("RUST_BACKTRACE", "0")
        .env_remove("RUST_LOG")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let mut problems = Vec::new();
    if out.status.code() != Some(1) {
        problems.push(format!("exit status {:?}, expected 1", out.status));
    }
    if err.contains("panicked at") || err.contains("RUST_BACKTRACE") {
        problems.push("panicked".into());
    }
    for e in &c.expect {
        if !err.contains(e.as_str()) {
            problems.push(format!("stderr lacks {e:?}"));
        }
    }
    (!problems.is_empty()).then(|| {
        format!(
            "{}: {}\n  stderr: {}",
            c.name,
            problems.join("; "),
            err.trim()
        )
    })
}

#[test]
fn every_bad_input_fails_with_a_precise_error_and_no_panic() {
    let root = tempfile::tempdir().unwrap();
    let cases = cases(root.path());
    assert!(cases.len() >= 30, "{} cases", cases.len());
    let failures: Vec<String> = cases.iter().filter_map(check).collect();
    eprintln!(
        "{} bad inputs tried, {} failed",
        cases.len(),
        failures.len()
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Inputs the fuzzers found crashing (fixed since), replayed through the command that reads
/// them: `tests/corpus/<kind>/<name>` holds the file as the command reads it (`csv`,
/// `sullychen`, `udacity`: the label file, beside the images the fuzz scratch folder has,
/// read with `--skip-bad --source-fps 10`; `steer`: a `.steer` file; `safetensors`: weights
/// for `--init-weights`; `toml`: an experiment file). Each must fail cleanly, naming the file.
#[test]
fn fuzz_crash_inputs_fail_cleanly() {
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus");
    let Ok(readers) = std::fs::read_dir(&corpus) else {
        return;
    };
    let root = tempfile::tempdir().unwrap();
    let mut n = 0;
    for r in readers {
        let r = r.unwrap();
        for f in std::fs::read_dir(r.path()).unwrap() {
            let f = f.unwrap().path();
            let kind = r.file_name().to_string_lossy().into_owned();
            let d = root.path().join(format!("{kind}-{n}"));
            std::fs::create_dir_all(&d).unwrap();
            let (args, expect): (Vec<OsString>, Vec<String>) = match kind.as_str() {
                "csv" | "sullychen" | "udacity" => {
                    let name = match kind.as_str() {
                        "csv" => "labels.csv",
                        "sullychen" => "data.txt",
                        _ => "driving_log.csv",
                    };
                    std::fs::copy(&f, d.join(name)).unwrap();
                    for img in [
                        "0.jpg",
                        "1.jpg",
                        "2.jpg",
                        "data/3.jpg",
                        "frames/000000.jpg",
                        "frames/000001.jpg",
                        "IMG/center_2016_12_01_13_30_48_287.jpg",
                        "IMG/left_2016_12_01_13_30_48_287.jpg",
                        "IMG/right_2016_12_01_13_30_48_287.jpg",
                    ] {
                        write_jpeg(&d.join(img), 64, 40);
                    }
                    let args = [
                        "prepare",
                        "--skip-bad",
                        "--source-fps",
                        "10",
                        "--format",
                        &kind,
                        "--input",
                    ];
                    let mut a: Vec<OsString> = args.iter().map(OsString::from).collect();
                    a.push(d.clone().into());
                    a.push("--out".into());
                    a.push(d.join("o.steer").into());
                    (a, vec![d.display().to_string()])
                }
                "steer" => {
                    std::fs::copy(&f, d.join("x.steer")).unwrap();
                    (
                        vec!["inspect".into(), d.join("x.steer").into()],
                        vec!["x.steer".into()],
                    )
                }
                "safetensors" => {
                    std::fs::copy(&f, d.join("w.safetensors")).unwrap();
                    let (data, _) = trained();
                    let mut a: Vec<OsString> = [
                        "train", "--arch", "pilotnet", "--epochs", "1", "--device", "cpu", "--data",
                    ]
                    .iter()
                    .map(OsString::from)
                    .collect();
                    a.extend([
                        data.clone().into(),
                        "--init-weights".into(),
                        d.join("w.safetensors").into(),
                        "--out".into(),
                        d.join("run").into(),
                    ]);
                    (a, vec!["w.safetensors".into()])
                }
                "toml" => {
                    std::fs::copy(&f, d.join("x.toml")).unwrap();
                    (
                        vec![
                            "experiment".into(),
                            d.join("x.toml").into(),
                            "--print-config".into(),
                        ],
                        vec!["x.toml".into()],
                    )
                }
                other => panic!("unknown corpus folder {other}"),
            };
            let c = Case {
                name: "corpus",
                args,
                shell_prefix: None,
                expect,
            };
            if let Some(e) = check(&c) {
                panic!("{}: {e}", f.display());
            }
            n += 1;
        }
    }
    eprintln!("{n} fuzz crash inputs replayed");
}

/// Counts the bytes each thread allocates, so a test can bound what opening a file costs.
mod counting {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    thread_local! {
        static BYTES: Cell<usize> = const { Cell::new(0) };
    }

    /// The system allocator, counting.
    pub struct Counting;

    // JUSTIFICATION: a GlobalAlloc impl is unsafe by definition; this one forwards to the
    // system allocator unchanged and only adds to a thread-local counter.
    #[allow(unsafe_code)]
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, l: Layout) -> *mut u8 {
            let _ = BYTES.try_with(|b| b.set(b.get().saturating_add(l.size())));
            // SAFETY: same contract as the caller's.
            unsafe { System.alloc(l) }
        }
        unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
            // SAFETY: `p` came from `alloc` above, i.e. from System.
            unsafe { System.dealloc(p, l) }
        }
    }

    /// Bytes allocated by this thread while `f` runs.
    pub fn allocated_by<T>(f: impl FnOnce() -> T) -> (T, usize) {
        let before = BYTES.with(|b| b.get());
        let r = f();
        (r, BYTES.with(|b| b.get()) - before)
    }
}

#[global_allocator]
static ALLOC: counting::Counting = counting::Counting;

/// Headers that claim more than the file holds are refused before anything of that size is
/// allocated: the whole open allocates less than 1 MB.
#[test]
fn headers_claiming_huge_sizes_are_refused_before_allocating() {
    let root = tempfile::tempdir().unwrap();
    let good = root.path().join("good.steer");
    steer_file(&good, 30);
    let bytes = std::fs::read(&good).unwrap();
    let f = root.path().join("huge.steer");
    std::fs::write(&f, &bytes).unwrap();
    // 10^12 frames, every section length consistent with that count.
    steer_header_patch(&f, |h| {
        let v: serde_json::Value = serde_json::from_str(h).unwrap();
        let mut v = v.clone();
        let n: u64 = 1_000_000_000_000;
        v["count"] = n.into();
        for (name, elem) in [
            ("images", 3 * 66 * 200u64),
            ("steering_deg", 4),
            ("timestamp_s", 8),
            ("sequence_id", 4),
            ("split", 1),
            ("speed_mps", 4),
        ] {
            v["sections"][name]["len"] = (n * elem).into();
        }
        serde_json::to_string(&v).unwrap()
    });
    let (r, bytes_allocated) = counting::allocated_by(|| {
        steerlab_data::SteerDataset::open(&f)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
    let e = r.expect_err("a 10^12-frame header must be refused");
    assert!(
        e.contains("huge.steer") && e.contains("1000000000000 frames"),
        "{e}"
    );
    assert!(
        bytes_allocated < 1 << 20,
        "{bytes_allocated} bytes allocated"
    );

    // A safetensors header claiming 10^12 elements of a tensor in a 100-byte file.
    let w = root.path().join("huge.safetensors");
    safetensors(
        &w,
        &[("conv1.weight", "F32", &[1_000_000, 1_000_000], Vec::new())],
        &[],
    );
    let mut b = std::fs::read(&w).unwrap();
    let json_len = u64::from_le_bytes(b[..8].try_into().unwrap()) as usize;
    let text = String::from_utf8(b[8..8 + json_len].to_vec()).unwrap();
    let patched = text.replacen("[0,0]", &format!("[0,{}]", 4_000_000_000_000u64), 1);
    assert_ne!(patched, text);
    let mut json = patched.into_bytes();
    while json.len() % 8 != 0 {
        json.push(b' ');
    }
    b = (json.len() as u64).to_le_bytes().to_vec();
    b.extend_from_slice(&json);
    std::fs::write(&w, &b).unwrap();
    let (r, bytes_allocated) = counting::allocated_by(|| {
        steerlab_nn::safetensors::SafeTensorsFile::read(&w)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
    let e = r.expect_err("must be refused");
    assert!(
        e.contains("huge.safetensors") && e.contains("conv1.weight"),
        "{e}"
    );
    assert!(
        bytes_allocated < 1 << 20,
        "{bytes_allocated} bytes allocated"
    );
}
