"""The driver of bench/compare (run by it, in the peer environment; see `bench/compare --help`).

1. Correctness on tiny inputs: `steerlab-bench fixtures` + `steerlab-bench check` write the
   inputs and steerlab's outputs; the peer computes its own from the same files and weights
   (steerlab export -> safetensors -> load_state_dict(strict=True)) and compares them with the
   tolerances in CHECKS. Any failure: exit status 1, and no speed figure is reported.
2. Speed (unless --check-only): per thread count (default: all cores, then 1) and workload,
   one warm-up pair then --pairs pairs, steerlab (A) then peer (B), each measurement a fixed
   amount of work; steerlab runs in a `steerlab-bench serve` process, the peer in this one.
3. Scaling (steerlab only, once, outside the pairs): one training epoch at 5k/15k/30k frames
   with peak RssAnon sampled from /proc every 10 ms (bench/train_memory.py's approach).
4. bench/results.json and bench/results.md, and the table on stdout.
"""

import argparse
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

# /proc sampling shared with bench/train_memory.py (RssAnon, RssFile, VmHWM in KiB).
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from train_memory import status_kib  # noqa: E402

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import peer  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# Workload: (label, item unit, steerlab params, target ratio, stretch, peer description).
WORKLOADS = {
    "pilotnet_train": ("PilotNet training step, b128, fp32", "img", {"steps": 8, "batch": 128}, 0.95, None,
                       "nn.Module, Adam(weight_decay=2λ on conv/linear weights), channels-last"),
    "pilotnet_train_nchw": ("PilotNet training step, b128, fp32, peer in NCHW", "img",
                            {"steps": 8, "batch": 128}, None, None,
                            "as above in PyTorch's default NCHW format (steerlab unchanged)"),
    "pilotnet_train_bf16": ("PilotNet training step, b128, bf16-mixed", "img", {"steps": 8, "batch": 128},
                            0.95, None, "torch.autocast('cpu', bfloat16), channels-last"),
    "pilotnet_epoch": ("PilotNet epoch incl. data loading, 10,000-frame .steer, b128", "img",
                       {"steps": 8, "batch": 128}, 1.3, None,
                       "DataLoader(BatchSampler(RandomSampler)) over a uint8 tensor, channels-last"),
    "pilotnet_epoch_nchw": ("PilotNet epoch incl. data loading, peer in NCHW", "img",
                            {"steps": 8, "batch": 128}, None, None,
                            "as above in PyTorch's default NCHW format (steerlab unchanged)"),
    "resnet18_train": ("ResNet-18 training step, b32, fp32", "img", {"steps": 3, "batch": 32}, 0.95, None,
                       "torchvision resnet18(num_classes=1), channels-last"),
    "resnet18_train_bf16": ("ResNet-18 training step, b32, bf16-mixed", "img", {"steps": 3, "batch": 32},
                            0.95, None, "torch.autocast('cpu', bfloat16), channels-last"),
    "pilotnet_infer": ("PilotNet inference, b128", "img", {"batches": 16, "batch": 128}, 0.95, None,
                       "inference_mode, channels-last"),
    "resnet18_infer": ("ResNet-18 inference, b128", "img", {"batches": 1, "batch": 128}, 0.95, None,
                       "inference_mode, channels-last"),
    "pilotnet_ig": ("IG 50 steps, 20 images, PilotNet", "map", {"images": 20, "batch": 200}, 1.0, 1.5,
                    "Captum IG gausslegendre, internal_batch_size=200"),
    "resnet18_ig": ("IG 50 steps, 5 images, ResNet-18", "map", {"images": 5, "batch": 50}, 1.0, 1.5,
                    "Captum IG gausslegendre, internal_batch_size=50"),
    "prepare": ("prepare 1920×1200 JPEG → 200×66 YUV", "frame", {"frames": 64}, 1.0, None,
                "cv2.imdecode, slice, resize(INTER_AREA), cvtColor(BGR2YCrCb)"),
    "canny_small": ("Canny 200×66", "frame", {"frames": 4000}, 0.5, None,
                    "cv2.GaussianBlur(7×7, σ=1.4) + cv2.Canny(15, 40, L2gradient)"),
    "canny_full": ("Canny 1920×1200", "frame", {"frames": 16}, 0.5, None,
                   "cv2.GaussianBlur(7×7, σ=1.4) + cv2.Canny(15, 40, L2gradient)"),
    "lanes": ("lane regions + shares, 200×66 (no peer)", "frame", {"frames": 4000}, None, None, "—"),
}
LANES_TARGET_FPS = 2000.0
# The workloads `--device cuda` runs on the GPU (both sides).
GPU_WORKLOADS = {"pilotnet_train", "resnet18_train", "pilotnet_train_bf16", "resnet18_train_bf16",
                 "pilotnet_infer", "resnet18_infer", "pilotnet_ig", "resnet18_ig"}


def has_peer(name):
    return WORKLOADS[name][5] != "—"


# ---------------------------------------------------------------------------------------------
# machine


def lscpu():
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return {}
    return {k.strip(): v.strip() for k, v in (l.split(":", 1) for l in out.splitlines() if ":" in l)}


def machine():
    info = lscpu()
    flags = set(info.get("Flags", "").split())
    lanes = 16 if "avx512f" in flags else 8 if "avx2" in flags else 4
    fma = 2 if "fma" in flags else 1
    mhz = None
    for key in ("CPU max MHz", "CPU MHz"):
        if info.get(key):
            mhz = float(info[key])
            break
    if mhz is None:
        try:
            with open("/proc/cpuinfo") as f:
                m = re.search(r"cpu MHz\s*:\s*([\d.]+)", f.read())
            mhz = float(m.group(1)) if m else None
        except OSError:
            pass
    if mhz is None and info.get("BogoMIPS"):
        mhz = float(info["BogoMIPS"]) / 2  # BogoMIPS = 2 × TSC MHz on x86
    cores = os.cpu_count() or 1
    # fp32 FLOP/cycle/core = SIMD lanes × 2 (FMA) × 2 FMA units (assumed: not visible in flags).
    per_core = lanes * fma * 2 * (mhz or 0) * 1e6
    import cv2
    import captum
    import torchvision

    return {
        "model": info.get("Model name", platform.processor()),
        "cores": cores,
        "mhz": mhz,
        "simd_fp32_lanes": lanes,
        "fma": fma == 2,
        "peak_flops_per_core": per_core,
        "peak_rule": f"{lanes} fp32 lanes × 2 (FMA) × 2 FMA units (assumed) × {mhz:.0f} MHz per core"
        if mhz else "unknown clock",
        "loadavg_start": os.getloadavg(),
        "torch": torch.__version__,
        "torchvision": torchvision.__version__,
        "captum": captum.__version__,
        "opencv": cv2.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


# ---------------------------------------------------------------------------------------------
# steerlab side


def run_bin(binary, *args, capture=False):
    cmd = [binary, *map(str, args)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"bench/compare: {' '.join(cmd)} failed ({r.returncode}):\n{r.stderr}{r.stdout}")
    return r.stdout if capture else None


class Server:
    """A `steerlab-bench serve` process."""

    def __init__(self, binary, work):
        env = dict(os.environ)
        self.p = subprocess.Popen([binary, "serve", "--work", work], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True, env=env)

    def call(self, **cmd):
        self.p.stdin.write(json.dumps(cmd) + "\n")
        self.p.stdin.flush()
        line = self.p.stdout.readline()
        if not line:
            sys.exit("bench/compare: steerlab-bench serve exited")
        r = json.loads(line)
        if not r.get("ok"):
            sys.exit(f"bench/compare: steerlab-bench: {r.get('error')}")
        return r

    def close(self):
        try:
            self.p.stdin.write(json.dumps({"cmd": "quit"}) + "\n")
            self.p.stdin.close()
        except OSError:
            pass
        self.p.wait(timeout=30)


# ---------------------------------------------------------------------------------------------
# correctness


def read_npy(path):
    return np.load(path)


def pearson(a, b):
    a = a.ravel().astype(np.float64)
    b = b.ravel().astype(np.float64)
    a -= a.mean()
    b -= b.mean()
    d = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / d) if d > 0 else 1.0


def edge_f1(a, b, tol=1):
    """F1 of edge pixels: a pixel of one map matches if the other has an edge within `tol` px
    (Chebyshev distance, i.e. the 3×3 neighbourhood for tol 1)."""
    import cv2

    a = a > 0
    b = b > 0
    k = np.ones((2 * tol + 1, 2 * tol + 1), np.uint8)
    da = cv2.dilate(a.astype(np.uint8), k) > 0
    db = cv2.dilate(b.astype(np.uint8), k) > 0
    na, nb = a.sum(), b.sum()
    if na == 0 and nb == 0:
        return 1.0
    precision = (a & db).sum() / max(na, 1)  # steerlab edges near a peer edge
    recall = (b & da).sum() / max(nb, 1)
    return float(2 * precision * recall / max(precision + recall, 1e-12))


def checks(binary, work, steps, batch, ig_images):
    """Runs both sides on the tiny fixtures in `work`; returns the list of check results."""
    import cv2
    from safetensors.torch import load_file

    t0 = time.monotonic()
    run_bin(binary, "check", "--work", work, "--steps", steps, "--batch", batch,
            "--ig-images", ig_images, "--threads", 1)
    t_steerlab = time.monotonic() - t0
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    fx = peer.Fixtures(work)
    ck = os.path.join(work, "check")
    out = []

    def add(name, value, ok, tolerance, detail=""):
        out.append({"check": name, "value": value, "ok": bool(ok), "tolerance": tolerance,
                    "detail": detail})

    for arch in ("pilotnet", "resnet18"):
        model = fx.model(arch).eval()  # strict load of steerlab's export
        xs, _ = fx.batches(1, batch)[0]
        with torch.no_grad():
            y = model(xs).numpy()
        ys = read_npy(os.path.join(ck, f"{arch}.outputs.npy"))
        err = float(np.abs(y - ys).max() / max(np.abs(y).max(), 1e-6))
        add(f"{arch} outputs (same exported weights)", err, err <= 1e-4, "max |Δ| / max |y| ≤ 1e-4")

        # Losses after N Adam steps and the weights they lead to.
        model = fx.model(arch)
        model.train()
        opt = peer.adam(model)
        losses = [peer.train_step(model, opt, x, t) for x, t in fx.batches(steps, batch)]
        with open(os.path.join(ck, f"{arch}.train.json")) as f:
            ls = json.load(f)["losses"]
        rel = max(abs(a - b) / max(abs(a), 1e-9) for a, b in zip(losses, ls))
        add(f"{arch} loss of {steps} Adam+L2 steps", rel, rel <= 1e-3 and len(ls) == len(losses),
            "max relative |Δ| ≤ 1e-3", f"last: steerlab {ls[-1]:.6g}, PyTorch {losses[-1]:.6g}")
        # Weights: the two updates w - w0 compared in relative L2 norm (an absolute bound does
        # not work: Adam's first steps move each weight by about ±lr whatever the size of its
        # gradient, so a rounding difference in a near-zero gradient flips a ±1e-4 step).
        trained = load_file(os.path.join(ck, f"{arch}.trained.safetensors"))
        init = load_file(os.path.join(work, f"{arch}.init.safetensors"))
        sd = model.state_dict()
        num = den = 0.0
        for k, v in trained.items():
            if k.endswith("num_batches_tracked"):
                continue
            du_s = v.double() - init[k].double()
            du_p = sd[k].double() - init[k].double()
            num += float(((du_s - du_p) ** 2).sum())
            den += float((du_s ** 2).sum())
        werr = (num / max(den, 1e-30)) ** 0.5
        add(f"{arch} weight updates after {steps} steps", werr, werr <= 1e-2,
            "‖Δw_steerlab − Δw_torch‖ / ‖Δw_steerlab‖ ≤ 1e-2")

        # The same steps at bf16-mixed against CPU autocast: bfloat16 rounds to 3 significant
        # digits, and the two sides need not round the same operations the same way.
        m_b = fx.model(arch)
        m_b.train()
        opt_b = peer.adam(m_b)
        lb = [peer.train_step(m_b, opt_b, x, t, bf16=True) for x, t in fx.batches(steps, batch)]
        with open(os.path.join(ck, f"{arch}.train_bf16.json")) as f:
            ls_b = json.load(f)["losses"]
        rel_b = max(abs(a - b) / max(abs(a), 1e-9) for a, b in zip(lb, ls_b))
        add(f"{arch} loss of {steps} steps at bf16-mixed vs autocast", rel_b,
            rel_b <= 5e-2 and len(ls_b) == len(lb), "max relative |Δ| ≤ 5e-2",
            f"last: steerlab {ls_b[-1]:.6g}, PyTorch {lb[-1]:.6g}, fp32 {losses[-1]:.6g}")

        # Integrated Gradients.
        with open(os.path.join(ck, f"{arch}.ig.json")) as f:
            igs = json.load(f)
        a_s = read_npy(os.path.join(ck, f"{arch}.ig.npy"))
        k = a_s.shape[0]
        model = fx.model(arch).eval()
        attr, delta, f, _ = peer.captum_ig(model, peer.normalize(fx.frames[:k].clone()), 50)
        attr = attr.detach().numpy()
        r = [pearson(attr[i], a_s[i]) for i in range(k)]
        dp = [float(d) for d in delta.detach().reshape(-1)]
        add(f"{arch} IG attributions, Pearson per image", min(r), min(r) >= 0.999,
            "≥ 0.999 per image",
            f"completeness δ (deg) steerlab max |δ| {max(abs(d) for d in igs['delta']):.2e}, "
            f"Captum max |δ| {max(abs(d) for d in dp):.2e}")

    # Canny.
    small_s = np.fromfile(os.path.join(ck, "canny_small.u8"), np.uint8).reshape(-1, 66, 200)
    f1 = [edge_f1(small_s[i], peer.canny_cv2(np.ascontiguousarray(fx.frames[i, 0].numpy()), cv2))
          for i in range(small_s.shape[0])]
    add("Canny 200×66 edge F1 (within 1 px)", min(f1), min(f1) >= 0.95, "≥ 0.95 per image",
        f"mean {statistics.mean(f1):.4f} over {len(f1)} frames")
    lumas = fx.luma_full()
    full_s = np.fromfile(os.path.join(ck, "canny_full.u8"), np.uint8).reshape(-1, *lumas[0].shape)
    f1 = [edge_f1(full_s[i], peer.canny_cv2(lumas[i], cv2)) for i in range(len(lumas))]
    add("Canny 1920×1200 edge F1 (within 1 px)", min(f1), min(f1) >= 0.95, "≥ 0.95 per image",
        f"mean {statistics.mean(f1):.4f} over {len(f1)} frames")

    # prepare: whole path, then resize+colour on steerlab's decoded RGB, then colour alone.
    jpegs = fx.jpegs()
    prep_s = np.fromfile(os.path.join(ck, "prepared.u8"), np.uint8).reshape(-1, 3, 66, 200)
    prep_p = np.stack([peer.prepare_cv2(j, cv2) for j in jpegs])
    d = np.abs(prep_s.astype(int) - prep_p.astype(int))
    add("prepare YUV vs cv2 (JPEG → YUV), mean |Δ|", float(d.mean()), d.mean() <= 1.5,
        "mean |Δ| ≤ 1.5 levels",
        f"max {d.max()}, {100 * (d <= 2).mean():.1f} % within ±2; decoders differ (image/zune-jpeg vs libjpeg-turbo)")
    w, h = fx.meta["jpeg_size"]
    rgb = np.fromfile(os.path.join(ck, "decoded0.rgb"), np.uint8).reshape(h, w, 3)
    small = cv2.resize(rgb[round(400 * h / 1200):], (200, 66), interpolation=cv2.INTER_AREA)
    resized_s = np.fromfile(os.path.join(ck, "resized0.rgb"), np.uint8).reshape(66, 200, 3)
    d = np.abs(small.astype(int) - resized_s.astype(int))
    add("crop + resize vs cv2 INTER_AREA (same RGB), mean |Δ|", float(d.mean()), d.mean() <= 1.0,
        "mean |Δ| ≤ 1.0 levels", f"max {d.max()}, {100 * (d <= 1).mean():.1f} % within ±1")
    ycrcb = cv2.cvtColor(resized_s, cv2.COLOR_RGB2YCrCb)
    yuv_p = ycrcb.transpose(2, 0, 1)[[0, 2, 1]]
    d = np.abs(prep_s[0].astype(int) - yuv_p.astype(int))
    add("YUV = cv2 COLOR_RGB2YCrCb with Cr/Cb swapped (same RGB), max |Δ|", int(d.max()), d.max() <= 1,
        "max |Δ| ≤ 1 level", f"{100 * (d == 0).mean():.2f} % identical")
    return out, t_steerlab, time.monotonic() - t0


# ---------------------------------------------------------------------------------------------
# speed


def measure(server, work, name, threads, pairs, warmup, params):
    r = server.call(cmd="setup", workload=name, threads=threads, params=params)
    items = r["items"]
    pw = None
    if has_peer(name):
        pw = peer.setup(work, name, threads, params)
        if pw.items() != items:
            sys.exit(f"bench/compare: {name}: steerlab does {items} items per run, peer {pw.items()}")
    s_times, p_times = [], []
    for k in range(warmup + pairs):
        ts = server.call(cmd="run")["seconds"]
        tp = None
        if pw is not None:
            t = time.perf_counter()
            pw.run()
            tp = time.perf_counter() - t
        if k >= warmup:
            s_times.append(ts)
            if tp is not None:
                p_times.append(tp)
    res = {"workload": name, "threads": threads, "items": items, "params": params,
           "steerlab_s": s_times, "peer_s": p_times,
           "flops_per_run": getattr(pw, "flops", None)}
    res["steerlab_per_s"] = items / statistics.median(s_times)
    if p_times:
        res["peer_per_s"] = items / statistics.median(p_times)
        ratios = [tp / ts for ts, tp in zip(s_times, p_times)]  # throughput ratio steerlab/peer
        res["ratio_median"] = statistics.median(ratios)
        res["ratio_min"] = min(ratios)
        res["ratio_max"] = max(ratios)
    del pw
    return res


def peak_pct(res, mach):
    fl = res.get("flops_per_run")
    if not fl or not mach["peak_flops_per_core"] or mach.get("gpu"):  # a CPU peak only
        return None, None
    peak = mach["peak_flops_per_core"] * res["threads"]
    s = 100 * fl / statistics.median(res["steerlab_s"]) / peak
    p = 100 * fl / statistics.median(res["peer_s"]) / peak if res["peer_s"] else None
    return s, p


# ---------------------------------------------------------------------------------------------
# scaling and end to end


def scaling(binary, work, sizes):
    rows = []
    for n in sizes:
        data = os.path.join(work, f"us-{n}.steer")
        t = time.monotonic()
        if not os.path.exists(data):
            run_bin(binary, "synth", "--frames", n, "--out", data)
        synth_s = time.monotonic() - t
        run = os.path.join(work, f"run-{n}")
        shutil.rmtree(run, ignore_errors=True)
        t = time.monotonic()
        p = subprocess.Popen([binary, "train-epoch", "--data", data, "--out", run],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        peak = 0
        while p.poll() is None:
            v = status_kib(p.pid)
            if v:
                peak = max(peak, v[0])
            time.sleep(0.01)
        out, err = p.communicate()
        if p.returncode != 0:
            sys.exit(f"bench/compare: train-epoch on {n} frames failed:\n{err}")
        wall = time.monotonic() - t
        rows.append({"frames": n, "train_frames": int(n * 0.7), "synth_s": synth_s, "epoch_s": wall,
                     "peak_rss_anon_mib": peak / 1024, "detail": json.loads(out.splitlines()[-1])})
        print(f"  scaling {n:>6} frames: epoch {wall:6.1f} s, peak RssAnon {peak / 1024:7.1f} MiB "
              f"(synth {synth_s:.0f} s)", flush=True)
        shutil.rmtree(run, ignore_errors=True)
    return rows


def end_to_end(exp_dir):
    if not exp_dir:
        return None
    p = os.path.join(exp_dir, "timings.json")
    with open(p) as f:
        t = json.load(f)
    # Since the job graph: {"jobs": [...], "job_seconds_total", "critical_path_seconds"};
    # before it: a list of stages.
    stages = t["jobs"] if isinstance(t, dict) else t
    total = sum(s["seconds"] for s in stages)
    return {"source": p, "stages": stages, "total_s": total}


# ---------------------------------------------------------------------------------------------
# report


def fmt(v, d=1):
    return "—" if v is None else f"{v:,.{d}f}"


def markdown(results, mach, check_rows, scale_rows, e2e, args, wall):
    L = []
    L.append("# steerlab vs PyTorch / Captum / OpenCV (bench/compare)\n")
    L.append(f"Machine: {mach['model']}, {mach['cores']} cores, {fmt(mach['mhz'], 0)} MHz; "
             f"peak fp32 per core = {mach['peak_rule']} = {mach['peak_flops_per_core'] / 1e9:.1f} GFLOP/s. "
             f"torch {mach['torch']}, torchvision {mach['torchvision']}, captum {mach['captum']}, "
             f"OpenCV {mach['opencv']}. Load average at start {', '.join(f'{x:.2f}' for x in mach['loadavg_start'])}.\n")
    if mach.get("gpu"):
        L.append(f"Device: {mach['device']} ({mach['gpu']}) for the model workloads on both sides "
                 "(each run ends with a device synchronisation); no % of peak (the peak is the CPU's).\n")
    L.append(f"Method: per thread count, one warm-up pair then {args.pairs} pairs alternating steerlab (A) "
             "and peer (B) in one invocation; each measurement is a fixed amount of work (column 'work'); "
             "ratio = steerlab throughput / peer throughput, pair by pair. % of peak counts conv/matmul "
             "FLOPs (torch.utils.flop_counter on the peer's identical computation) over the peak of the "
             f"threads used. Total wall time {wall / 60:.1f} min.\n")
    L.append("Both sides run channels-last convolutions (the `_nchw` rows: the peer in PyTorch's default "
             "NCHW). steerlab sets glibc malloc to keep freed memory (`steerlab_nn::keep_freed_memory`); "
             "the peer runs with glibc's defaults, as a PyTorch user does unless they set "
             "`GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=…` or preload another "
             "allocator, which gives PyTorch the same gain.\n")
    L.append("## Correctness (tiny inputs, same weights via steerlab export → safetensors → load_state_dict)\n")
    L.append("| check | value | tolerance | ok | detail |")
    L.append("|---|---|---|---|---|")
    for c in check_rows:
        v = c["value"]
        vs = f"{v:.3g}" if isinstance(v, float) else str(v)
        L.append(f"| {c['check']} | {vs} | {c['tolerance']} | {'yes' if c['ok'] else '**NO**'} | {c['detail']} |")
    L.append("")
    L.append("## Speed\n")
    L.append("| workload | threads | work per run | steerlab /s | peer /s | ratio median (min–max) | target | met | % peak steerlab / peer | peer |")
    L.append("|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        label, unit, _, target, stretch, peer_desc = WORKLOADS[r["workload"]]
        sp, pp = peak_pct(r, mach)
        if not has_peer(r["workload"]):
            tgt = f"≥ {LANES_TARGET_FPS:,.0f} frames/s"
            met = r["steerlab_per_s"] >= LANES_TARGET_FPS
            ratio = "—"
        elif target is None:  # informational: no target
            tgt, met = "—", None
            ratio = f"{r['ratio_median']:.2f}× ({r['ratio_min']:.2f}–{r['ratio_max']:.2f})"
        else:
            tgt = f"≥ {target}×" + (f" (stretch {stretch}×)" if stretch else "")
            met = r["ratio_median"] >= target
            ratio = f"{r['ratio_median']:.2f}× ({r['ratio_min']:.2f}–{r['ratio_max']:.2f})"
        pct = "—" if sp is None else f"{sp:.1f} % / {pp:.1f} %"
        if sp is not None and r["workload"].endswith("_bf16"):
            pct += " of the fp32 peak (AMX bf16 peaks higher)"
        L.append(f"| {label} | {r['threads']} | {r['items']} {unit} | {fmt(r['steerlab_per_s'])} {unit} | "
                 f"{fmt(r.get('peer_per_s'))} | {ratio} | {tgt} | {'—' if met is None else 'yes' if met else '**no**'} | {pct} | {peer_desc} |")
    L.append("")
    if scale_rows:
        L.append("## Scaling (steerlab only, measured once: `steerlab_nn::train::train`, 1 epoch, PilotNet b128, "
                 f"{os.cpu_count()} threads; train split 70 %, validation included)\n")
        L.append("| frames | epoch s | s per 1k train frames | peak RssAnon MiB |")
        L.append("|---|---|---|---|")
        for s in scale_rows:
            L.append(f"| {s['frames']:,} | {s['epoch_s']:.1f} | {1000 * s['epoch_s'] / s['train_frames']:.2f} | "
                     f"{s['peak_rss_anon_mib']:.0f} |")
        prep = [r for r in results if r["workload"] == "prepare"]
        if prep:
            L.append("\nprepare throughput: " + ", ".join(
                f"{r['threads']} thread(s) {r['steerlab_per_s']:.1f} frames/s (OpenCV {r['peer_per_s']:.1f})"
                for r in sorted(prep, key=lambda r: r["threads"])))
        L.append("")
    L.append("## Default experiment end to end (target ≤ 20 min)\n")
    if e2e:
        L.append(f"Read from `{e2e['source']}` (not rerun inside the benchmark): total "
                 f"{e2e['total_s'] / 60:.1f} min — {'met' if e2e['total_s'] <= 1200 else '**missed**'}.\n")
        L.append("| stage | seconds |")
        L.append("|---|---|")
        for s in e2e["stages"]:
            L.append(f"| {s['stage']} | {s['seconds']:.1f} |")
    else:
        L.append("Not measured: pass `--experiment DIR` (a `steerlab experiment` folder with timings.json).")
    L.append("")
    return "\n".join(L)


# ---------------------------------------------------------------------------------------------


def main():
    ap = argparse.ArgumentParser(prog="bench/compare", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bench-bin", required=True, help=argparse.SUPPRESS)
    ap.add_argument("--check-only", action="store_true", help="correctness checks on tiny inputs only")
    ap.add_argument("--threads", default="all,1", help="thread counts, comma-separated ('all' = every core)")
    ap.add_argument("--pairs", type=int, default=5, help="measured A/B pairs per workload (≥ 5)")
    ap.add_argument("--warmup", type=int, default=1, help="warm-up pairs, not counted")
    ap.add_argument("--workloads", default=",".join(WORKLOADS), help="subset, comma-separated")
    ap.add_argument("--epoch-frames", type=int, default=10000, help="frames of the timed .steer")
    ap.add_argument("--scaling", default="5000,15000,30000", help="epoch sizes for the scaling figures ('' = none)")
    ap.add_argument("--experiment", help="a steerlab experiment folder: its timings.json gives the end-to-end row")
    ap.add_argument("--work", help="work folder (default: a temporary one, removed at the end)")
    ap.add_argument("--out", help="writes OUT.json and OUT.md (default bench/results, or bench/results-cuda)")
    ap.add_argument("--device", default="cpu",
                    help="where the model workloads run, both sides: cpu, cuda or cuda:N (on a GPU: the "
                         "training, inference and IG rows only, no scaling; the checks stay on the CPU)")
    a = ap.parse_args()
    if a.device != "cpu":
        if not torch.cuda.is_available():
            sys.exit(f"bench/compare: --device {a.device}: PyTorch sees no CUDA device")
        names = [n for n in (a.workloads or "").split(",") if n]
        if a.workloads == ",".join(WORKLOADS):
            names = [n for n in WORKLOADS if n in GPU_WORKLOADS]
        bad = [n for n in names if n not in GPU_WORKLOADS]
        if bad:
            sys.exit(f"bench/compare: --device {a.device}: {', '.join(bad)} run on the CPU only")
        a.workloads = ",".join(names)
        a.scaling = ""
    if a.out is None:
        a.out = os.path.join(ROOT, "bench", "results" if a.device == "cpu" else "results-cuda")
    t_start = time.monotonic()
    work = a.work or tempfile.mkdtemp(prefix="steerlab-bench-")
    os.makedirs(work, exist_ok=True)
    try:
        return run(a, work, t_start)
    finally:
        if not a.work:
            shutil.rmtree(work, ignore_errors=True)


def run(a, work, t_start):
    mach = machine()
    mach["device"] = a.device
    if a.device != "cpu":
        mach["gpu"] = torch.cuda.get_device_name(torch.device(a.device))
        print(f"device: {a.device} ({mach['gpu']})", flush=True)
    print(f"machine: {mach['model']}, {mach['cores']} cores, {fmt(mach['mhz'], 0)} MHz, "
          f"load {mach['loadavg_start'][0]:.2f}; torch {mach['torch']}, captum {mach['captum']}, "
          f"OpenCV {mach['opencv']}", flush=True)
    tiny = os.path.join(work, "tiny")
    run_bin(a.bench_bin, "fixtures", "--work", tiny, "--frames", 32, "--jpegs", 2)
    check_rows, t_s, t_all = checks(a.bench_bin, tiny, steps=5, batch=8, ig_images=3)
    bad = [c for c in check_rows if not c["ok"]]
    for c in check_rows:
        v = c["value"]
        vs = f"{v:.3g}" if isinstance(v, float) else str(v)
        print(f"  {'ok ' if c['ok'] else 'BAD'} {c['check']}: {vs} ({c['tolerance']}) {c['detail']}", flush=True)
    print(f"checks: {len(check_rows) - len(bad)}/{len(check_rows)} passed in {t_all:.1f} s "
          f"(steerlab side {t_s:.1f} s)", flush=True)
    if bad:
        print("bench/compare: correctness checks failed; no speed figures", file=sys.stderr)
        return 1
    if a.check_only:
        return 0
    if a.pairs < 5:
        sys.exit("bench/compare: --pairs must be at least 5")
    full = os.path.join(work, "full")
    t = time.monotonic()
    run_bin(a.bench_bin, "fixtures", "--work", full, "--frames", a.epoch_frames, "--jpegs", 8)
    print(f"fixtures: {a.epoch_frames} frames + 8 JPEGs in {time.monotonic() - t:.0f} s", flush=True)
    threads = [mach["cores"] if x.strip() == "all" else int(x) for x in a.threads.split(",") if x.strip()]
    names = [n for n in a.workloads.split(",") if n]
    for n in names:
        if n not in WORKLOADS:
            sys.exit(f"bench/compare: unknown workload {n!r} (known: {', '.join(WORKLOADS)})")
    server = peer_server = None
    results = []
    try:
        server = Server(a.bench_bin, full)
        for th in threads:
            for n in names:
                t = time.monotonic()
                params = dict(WORKLOADS[n][2])
                if a.device != "cpu":
                    params["device"] = a.device
                r = measure(server, full, n, th, a.pairs, a.warmup, params)
                results.append(r)
                ratio = f", ratio {r['ratio_median']:.2f}× ({r['ratio_min']:.2f}–{r['ratio_max']:.2f})" \
                    if "ratio_median" in r else ""
                print(f"  {n:15s} {th} thr: steerlab {r['steerlab_per_s']:9.1f}/s"
                      + (f", peer {r['peer_per_s']:9.1f}/s" if "peer_per_s" in r else "")
                      + f"{ratio}  [{time.monotonic() - t:.0f} s]", flush=True)
    finally:
        if server:
            server.close()
        del peer_server
    sizes = [int(x) for x in a.scaling.split(",") if x.strip()]
    scale_rows = scaling(a.bench_bin, work, sizes) if sizes else []
    e2e = end_to_end(a.experiment)
    wall = time.monotonic() - t_start
    md = markdown(results, mach, check_rows, scale_rows, e2e, a, wall)
    with open(a.out + ".md", "w") as f:
        f.write(md)
    with open(a.out + ".json", "w") as f:
        json.dump({"machine": mach, "checks": check_rows, "results": results, "scaling": scale_rows,
                   "end_to_end": e2e, "wall_s": wall, "pairs": a.pairs, "warmup": a.warmup}, f, indent=2)
    print()
    print(md)
    print(f"wrote {a.out}.md and {a.out}.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
