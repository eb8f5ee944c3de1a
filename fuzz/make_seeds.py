#!/usr/bin/env python3
"""Writes the small seed inputs of the fuzz targets into fuzz/seeds/<target>/ (run once; the
seeds are committed). Input layouts are those documented at the top of each target."""
import json, os, struct, zlib

here = os.path.dirname(os.path.abspath(__file__))

def put(target, name, data):
    d = os.path.join(here, "seeds", target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())

# First byte: reader option flags (see fuzz/src/lib.rs `options`).
put("csv_reader", "deg", b"\x00frame,timestamp_s,steering_deg,speed_mps\nframes/000000.jpg,0.0,1.5,10\nframes/000001.jpg,0.1,-2.0,10\n")
put("csv_reader", "norm_seq", b"\x07frame,steering_norm,sequence_id\n0.jpg,0.5,0\n1.jpg,-0.25,1\n2.jpg,1e3,1\n")
put("csv_reader", "rad_lanes", b"\x80frame,timestamp_s,steering_rad\n0.jpg,0,0.1\n1.jpg,0.5,0.2\n\xffframe,left,right,roi\n0.jpg,1 2;3 4,5 6;7 8,0 0;10 0;10 10\n")
put("sullychen_reader", "dated", b"\x00" b"0.jpg 3.24,2018-07-01 17:09:44:912\n1.jpg -1.5,2018-07-01 17:09:44:950\n3.jpg 0,2018-07-02 00:00:00:000\n")
put("sullychen_reader", "plain", b"\x03" b"0.jpg 3.24\n1.jpg 1e9\n2.jpg nan\n")
put("udacity_reader", "log", b"\x00center,left,right,steering,throttle,brake,speed\n"
    b"C:\\sim\\IMG\\center_2016_12_01_13_30_48_287.jpg, IMG/left_2016_12_01_13_30_48_287.jpg, IMG/right_2016_12_01_13_30_48_287.jpg, -0.05, 0.9, 0, 30.1\n")
put("udacity_reader", "all_cams", b"\x19center_2016_12_01_13_30_48_287.jpg,left_2016_12_01_13_30_48_287.jpg,right_2016_12_01_13_30_48_287.jpg,1.0,0,0,0\n")

def steer(count, w=4, h=2, c=3, lanes=False, steering=None):
    frame = c * h * w
    body = bytearray(b"\x07" * frame * count)
    secs = {"images": {"offset": 64, "len": frame * count}}
    pos = 64 + len(body)
    def section(name, data):
        nonlocal pos
        pad = (8 - pos % 8) % 8
        body.extend(b"\0" * pad); pos += pad
        secs[name] = {"offset": pos, "len": len(data)}
        body.extend(data); pos += len(data)
    st = steering or [float(i) - 1 for i in range(count)]
    section("steering_deg", struct.pack(f"<{count}f", *st))
    section("timestamp_s", struct.pack(f"<{count}d", *[i * 0.1 for i in range(count)]))
    section("sequence_id", struct.pack(f"<{count}I", *[0] * count))
    section("split", bytes([i % 3 for i in range(count)]))
    section("speed_mps", struct.pack(f"<{count}f", *[float("nan")] * count))
    if lanes:
        section("lanes", struct.pack(f"<{count * 80}f", *[1.0] * (count * 80)))
    else:
        secs["lanes"] = None
    pad = (8 - pos % 8) % 8
    body.extend(b"\0" * pad)
    pre = {"crop_top_px": 0, "reference_height_px": 1200, "width": w, "height": h}
    header = {"count": count, "meta": {"height": h, "width": w, "channels": c,
              "color_space": "yuv-bt601-full", "preprocessing": pre, "source": "seed",
              "source_frame_size": None, "split": {"fractions": [0.7, 0.15, 0.15], "block_s": 1.0},
              "has_lanes": lanes}, "sections": secs, "writer": "steerlab 0.1.0"}
    return json.dumps(header, indent=1).encode(), bytes(body)

def steer_raw(js, body):
    pro = bytearray(64)
    pro[0:8] = b"STEERLAB"
    pro[8:12] = struct.pack("<I", 1)
    pro[16:24] = struct.pack("<Q", 64 + len(body))
    pro[24:32] = struct.pack("<Q", len(js))
    pro[32:36] = struct.pack("<I", zlib.crc32(js))
    pro[36:40] = struct.pack("<I", zlib.crc32(body))
    pro[40:44] = struct.pack("<I", zlib.crc32(bytes(pro[0:40])))
    return bytes(pro) + body + js

for name, args in [("three", dict(count=3)), ("lanes", dict(count=2, lanes=True)), ("empty", dict(count=0))]:
    js, body = steer(**args)
    put("steer_reader", name + "_structured", b"\x00" + js + b"\xff" + body)
    put("steer_reader", name + "_raw", b"\x01" + steer_raw(js, body))

def safetensors(tensors, meta):
    header, data = {}, b""
    if meta:
        header["__metadata__"] = meta
    for name, (dtype, shape, raw) in sorted(tensors.items()):
        header[name] = {"dtype": dtype, "shape": shape, "data_offsets": [len(data), len(data) + len(raw)]}
        data += raw
    js = json.dumps(header).encode()
    js += b" " * ((8 - len(js) % 8) % 8)
    return struct.pack("<Q", len(js)) + js + data

put("safetensors_import", "small", safetensors(
    {"conv1.weight": ("F32", [2, 1], struct.pack("<2f", 1, 2)), "fc.bias": ("F16", [1], b"\0\x3c")},
    {"steerlab.arch": "pilotnet", "steerlab.target_scale_deg": "10"}))
put("safetensors_import", "ckpt_meta", safetensors(
    {"adam.step": ("I64", [], struct.pack("<q", 3))},
    {"steerlab.checkpoint": json.dumps({"format": 1, "model": {"arch": "pilotnet"}, "adam": None,
     "state": {"epoch": 1, "step": 3, "position": 0, "seed": 1, "rng_state": None}, "steerlab_version": "0.1.0"})}))

put("experiment_toml", "quick", "seed = 7\narchs = [\"pilotnet\"]\n[source]\nframes = 240\nblock_s = 4.0\n[target]\nframes = 520\nselect = 150\n[pretrain.pilotnet]\nlr = 1e-4\nl2 = 1e-3\nbatch = 32\nepochs = 1\n[attention]\nsamples = 6\n")
put("experiment_toml", "dotted", "target.split = [0.5, 0.25, 0.25]\nfinetune.resnet18 = { lr = 0.1, l2 = 0.0, batch = 2, epochs = 3 }\neval_batch = 8\n[attention.saliency]\nsteps = 8\n")
