#!/usr/bin/env bash
# The GPU proof of steerlab's CUDA backend, in one short run on a machine with an NVIDIA GPU
# (docs/gpu.md). It builds the release binary, then on the GPU: trains PilotNet and
# ResNet-18 for one epoch (fp32 and bf16-mixed), evaluates them on the GPU and on the CPU and
# compares the predictions of the same weights, computes Integrated Gradients for 20 test
# images, runs `steerlab experiment --quick --device cuda`, and trains ResNet-18 twice with
# and twice without `--deterministic` (bit-identical or not, and the time it costs), then
# runs `bench/compare --device cuda` (steerlab against PyTorch on the same GPU; it needs the
# bench's peer environment, which it creates from PyPI on first use).
#
#   scripts/gpu-check.sh [OUT_DIR]      # default: $OUT, else /tmp/steerlab-gpu-check
#   GPU_CHECK_DEVICE=cpu GPU_CHECK_FRAMES=400 scripts/gpu-check.sh   # the same steps on the
#                                       # CPU, on less data (how the script itself is tested)
#
# Everything it measured is in OUT_DIR/summary.txt (and printed); the runs stay in OUT_DIR.
# Exit status 1 when a check fails (CUDA unavailable, predictions differ by more than
# 1e-3 deg, a command fails).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
out=${1:-${OUT:-/tmp/steerlab-gpu-check}}
mkdir -p "$out"
summary="$out/summary.txt"
: >"$summary"
say() { echo "$*" | tee -a "$summary"; }
trap 'say "FAILED: line $LINENO: $BASH_COMMAND"' ERR
# Wall seconds of a command, its output in OUT/logs/NAME.log.
mkdir -p "$out/logs"
dev=${GPU_CHECK_DEVICE:-cuda}
timed() {
    local name=$1
    shift
    local t0
    t0=$(date +%s%N)
    if ! "$@" >"$out/logs/$name.log" 2>&1; then
        say "FAILED: $name: $* (log: $out/logs/$name.log)"
        tail -20 "$out/logs/$name.log" | tee -a "$summary"
        exit 1
    fi
    local ms=$((($(date +%s%N) - t0) / 1000000))
    say "$name: $((ms / 1000)).$(printf %03d $((ms % 1000))) s"
}

# shellcheck source=env.sh
. scripts/env.sh
say "== machine"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>&1 |
    tee -a "$summary" || say "no nvidia-smi"
say "torch $(python -c 'import torch; print(torch.__version__, "cuda", torch.version.cuda)')"

timed build cargo build --release --locked -p steerlab
bin=${CARGO_TARGET_DIR:-$root/target}/release/steerlab
say "NEEDED: $(readelf -d "$bin" | grep -o 'libtorch[_a-z]*\.so' | sort -u | tr '\n' ' ')"

say "== data"
timed synth-us "$bin" -q synth --domain right-hand --frames "${GPU_CHECK_FRAMES:-1200}" --seed 7 \
    --out "$out/us.steer"

say "== training on the GPU (one epoch)"
for arch in pilotnet resnet18; do
    timed "train-$arch" "$bin" -q train --arch "$arch" --data "$out/us.steer" --epochs 1 \
        --device "$dev" --out "$out/$arch"
    timed "train-$arch-bf16" "$bin" -q train --arch "$arch" --data "$out/us.steer" --epochs 1 \
        --precision bf16-mixed --device "$dev" --out "$out/$arch-bf16"
    say "provenance: $(grep -h '"gpu"' "$out/$arch/provenance.json" || echo 'no gpu field')"
done

say "== CPU vs GPU predictions of the same weights"
for arch in pilotnet resnet18; do
    for d in $(printf '%s\n' "$dev" cpu | sort -u); do
        timed "eval-$arch-$d" "$bin" -q eval --model "$out/$arch" --data "$out/us.steer" \
            --split val --device "$d" --out "$out/eval-$arch-$d/eval.json"
    done
    python - "$out/eval-$arch-$dev/predictions.csv" "$out/eval-$arch-cpu/predictions.csv" \
        "$arch" <<'EOF' | tee -a "$summary"
import csv, sys
rows = [list(csv.DictReader(open(p))) for p in sys.argv[1:3]]
assert len(rows[0]) == len(rows[1]) > 0
d = max(abs(float(a["pred_deg"]) - float(b["pred_deg"])) for a, b in zip(*rows))
print(f"{sys.argv[3]}: {len(rows[0])} frames, max |GPU - CPU| = {d:.3g} deg",
      "(ok, < 1e-3)" if d < 1e-3 else "(FAIL, >= 1e-3)")
sys.exit(0 if d < 1e-3 else 1)
EOF
done

say "== Integrated Gradients, 20 images"
for arch in pilotnet resnet18; do
    timed "saliency-$arch" "$bin" -q saliency --model "$out/$arch" --data "$out/us.steer" \
        --split val --samples 20 --method ig --device "$dev" --out "$out/saliency-$arch"
done

say "== the quick study on the GPU"
timed experiment-quick "$bin" -q experiment --quick --device "$dev" --out "$out/quick"

say "== --deterministic: two runs each, bit-identical or not, and the time"
for mode in default deterministic; do
    flag=()
    [ "$mode" = deterministic ] && flag=(--deterministic)
    for k in 1 2; do
        timed "resnet18-$mode-$k" "$bin" -q "${flag[@]}" train --arch resnet18 \
            --data "$out/us.steer" --epochs 1 --device "$dev" --out "$out/det-$mode-$k"
    done
    if cmp -s "$out/det-$mode-1/best.safetensors" "$out/det-$mode-2/best.safetensors"; then
        say "$mode: the two runs' weights are bit-identical"
    else
        say "$mode: the two runs' weights differ"
    fi
done

if [ "$dev" != cpu ]; then
    say "== bench/compare on the GPU: training, inference and IG rows, steerlab and PyTorch"
    timed bench-compare bench/compare --device "$dev" --threads all --out "$out/bench-cuda"
    sed -n '/^## Speed/,/^## /p' "$out/bench-cuda.md" | tee -a "$summary"
fi

say "== all checks passed; runs in $out"
