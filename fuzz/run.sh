#!/usr/bin/env bash
# Builds the fuzz targets with cargo-fuzz (stable rustc: RUSTC_BOOTSTRAP=1 unlocks the
# nightly-only flags cargo-fuzz passes) and runs each one for SECS seconds (default 600),
# one after the other, at the lowest CPU priority. Usage (from the repository root):
#
#   bash fuzz/run.sh [TARGET...]          # default: all six targets
#   SECS=60 bash fuzz/run.sh csv_reader   # one target, one minute
#
# Needs `cargo install cargo-fuzz`. The corpus grows in fuzz/corpus/TARGET (seeded from
# fuzz/seeds/TARGET), crashes land in fuzz/artifacts/TARGET, each run's log (with libFuzzer's
# final execution count) in fuzz/logs/TARGET.log. A crash input belongs in
# crates/*/tests/corpus/ so an ordinary test replays it (CI does not build this crate).
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/env.sh
SECS=${SECS:-600}
TARGET_DIR=${FUZZ_TARGET_DIR:-${CARGO_TARGET_DIR:-fuzz/target}/fuzz}
DATA_TARGETS="csv_reader sullychen_reader udacity_reader steer_reader experiment_toml"
NN_TARGETS="safetensors_import"
TARGETS=${*:-$DATA_TARGETS $NN_TARGETS}
export RUSTC_BOOTSTRAP=1
build() { nice -n 19 cargo fuzz build --fuzz-dir fuzz -s none -a --target-dir "$TARGET_DIR" "$@"; }
nn=0
for t in $TARGETS; do case " $NN_TARGETS " in *" $t "*) nn=1 ;; esac; done
# One build per feature set (cargo-fuzz builds every target of it).
if [ $nn = 1 ]; then build --features nn; else build; fi
torch_lib=$(python -c 'import torch, os; print(os.path.join(os.path.dirname(torch.__file__), "lib"))')
mkdir -p fuzz/logs
for t in $TARGETS; do
    bin="$TARGET_DIR/x86_64-unknown-linux-gnu/release/$t"
    mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t"
    # Checkpoints are ~1 MB (PilotNet) to 45 MB: the import target may take a whole one as
    # seed (copy a best.safetensors into fuzz/corpus/safetensors_import).
    case $t in safetensors_import) max_len=4194304 ;; *) max_len=65536 ;; esac
    echo "::: fuzzing $t for $SECS s"
    LD_LIBRARY_PATH="$torch_lib" nice -n 19 "$bin" "fuzz/corpus/$t" "fuzz/seeds/$t" \
        -max_total_time="$SECS" -print_final_stats=1 -max_len=$max_len -timeout=20 -rss_limit_mb=4096 \
        -artifact_prefix="fuzz/artifacts/$t/" >"fuzz/logs/$t.log" 2>&1 || echo "::: $t stopped (crash? see fuzz/logs/$t.log)"
    grep -E "stat::number_of_executed_units|stat::peak_rss_mb|^==[0-9]+== ERROR|panicked" "fuzz/logs/$t.log" || true
    ls "fuzz/artifacts/$t"
done
