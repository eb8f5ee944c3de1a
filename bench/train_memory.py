#!/usr/bin/env python3
"""Peak anonymous memory of `steerlab train` as the dataset grows.

A `.steer` file is memory-mapped: its pages are file-backed (RssFile) and the kernel can drop
them at will, so they do not count against a job's memory. What must not grow with the
dataset is the anonymous memory (RssAnon: heap, libtorch tensors): only batches become
tensors. This script simulates right-hand datasets of each size (default 3,000 and 30,000
frames), trains PilotNet on each for one epoch (train + validation split, batch 128), samples
/proc/PID/status every 10 ms, and prints the peaks side by side with their ratio.

    make build && python3 bench/train_memory.py            # or: make bench-memory
    python3 bench/train_memory.py --frames 3000,30000 --arch pilotnet --keep DIR

Exit status 1 if the largest dataset's peak RssAnon exceeds the smallest's by more than
--tolerance (default 15 %): that would mean the data path holds the dataset in memory.
Only the Python standard library is used.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time


def status_kib(pid):
    """RssAnon, RssFile and VmHWM of `pid` in KiB, or None once it has exited."""
    try:
        with open(f"/proc/{pid}/status") as f:
            fields = dict(line.split(":", 1) for line in f if ":" in line)
    except (FileNotFoundError, ProcessLookupError):
        return None
    get = lambda k: int(fields.get(k, "0 kB").split()[0])
    return get("RssAnon"), get("RssFile"), get("VmHWM")


def run_sampled(cmd, interval_s=0.01):
    """Runs `cmd`, sampling its memory; returns (peaks in KiB, wall seconds)."""
    start = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    peak_anon = peak_file = hwm = 0
    while proc.poll() is None:
        s = status_kib(proc.pid)
        if s is not None:
            peak_anon = max(peak_anon, s[0])
            peak_file = max(peak_file, s[1])
            hwm = max(hwm, s[2])
        time.sleep(interval_s)
    err = proc.stderr.read()
    if proc.returncode != 0:
        sys.exit(f"command failed ({proc.returncode}): {' '.join(cmd)}\n{err}")
    return {"rss_anon_kib": peak_anon, "rss_file_kib": peak_file, "vm_hwm_kib": hwm}, (
        time.monotonic() - start
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steerlab", default="target/release/steerlab", help="the steerlab binary")
    ap.add_argument("--frames", default="3000,30000", help="dataset sizes, comma-separated")
    ap.add_argument("--arch", default="pilotnet", choices=["pilotnet", "resnet18"])
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--tolerance", type=float, default=0.15)
    ap.add_argument("--keep", help="keep datasets and runs in this folder (reused next time)")
    ap.add_argument("--json", help="also write the results here")
    a = ap.parse_args()
    if not os.access(a.steerlab, os.X_OK):
        sys.exit(f"{a.steerlab}: not an executable; build it first (make build)")
    sizes = [int(s) for s in a.frames.split(",")]
    work = a.keep or tempfile.mkdtemp(prefix="steerlab-memory-")
    os.makedirs(work, exist_ok=True)
    rows = []
    try:
        for n in sizes:
            data = os.path.join(work, f"us-{n}.steer")
            if not os.path.exists(data):
                t = time.monotonic()
                subprocess.run(
                    [a.steerlab, "-q", "synth", "--domain", "right-hand", "--frames", str(n),
                     "--fps", "10", "--seed", "1", "--out", data],
                    check=True,
                )
                print(f"simulated {n} frames in {time.monotonic() - t:.0f} s", flush=True)
            run = os.path.join(work, f"run-{a.arch}-{n}")
            shutil.rmtree(run, ignore_errors=True)
            peaks, secs = run_sampled(
                [a.steerlab, "-q", "train", "--arch", a.arch, "--data", data, "--epochs", "1",
                 "--batch", str(a.batch), "--device", "cpu", "--out", run]
            )
            row = {"frames": n, "dataset_mib": os.path.getsize(data) / 2**20, "seconds": secs, **peaks}
            rows.append(row)
            print(
                f"{n:>7} frames ({row['dataset_mib']:7.0f} MiB): peak RssAnon "
                f"{peaks['rss_anon_kib'] / 1024:7.1f} MiB, peak RssFile "
                f"{peaks['rss_file_kib'] / 1024:7.1f} MiB, VmHWM {peaks['vm_hwm_kib'] / 1024:7.1f} MiB, "
                f"{secs:5.1f} s",
                flush=True,
            )
    finally:
        if not a.keep:
            shutil.rmtree(work, ignore_errors=True)
    small, large = rows[0], rows[-1]
    ratio = large["rss_anon_kib"] / max(small["rss_anon_kib"], 1)
    print(
        f"peak RssAnon {large['frames']} / {small['frames']} frames: {ratio:.3f}× "
        f"(dataset {large['dataset_mib'] / small['dataset_mib']:.1f}× larger)"
    )
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"arch": a.arch, "batch": a.batch, "runs": rows, "anon_ratio": ratio}, f, indent=2)
    if ratio > 1 + a.tolerance:
        print(f"FAIL: anonymous memory grew by more than {a.tolerance:.0%} with the dataset")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
