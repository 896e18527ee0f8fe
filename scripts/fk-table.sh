#!/usr/bin/env bash
# The one table with every FK engine (docs/learned-fk-ii.md): trains the
# models it needs with fixed seeds if they are not in DIR yet, counts
# instructions per call with callgrind (1 and 10001 calls, difference / 10000,
# so loading and start-up cancel), then prints `host fk table`.
# Then, per model, the workspace-wide figures (`host fk eval --workspace`:
# a 101^3 grid, 1,030,301 poses, in every precision the model has) and the
# trajectory figures on the sample trajectory and four random ones
# (scripts/random-trajectory.py, seeds 16 to 19). ANFIS and MLP are trained
# on corner-dense (arcsine) samples, the improved PNN on 45,000 uniform ones
# with a ridge of 1e-8 in every partial description (docs/learned-fk-iii.md,
# "The whole workspace" and "Ridge in the PNN"; a ridge per layer, fewer layers,
# rempd 8 or 90,000 samples do not do better over the workspace and the
# trajectories together: "Ridge per layer, depth, survivors, data").
# Usage: scripts/fk-table.sh [DIR] (default target/fk-models); NO_CALLGRIND=1
# skips the counts, NO_WORKSPACE=1 the workspace grid.
set -euo pipefail
cd "$(dirname "$0")/.."
dir=${1:-target/fk-models}
mkdir -p "$dir"
cargo build -q --release -p shoulder-host
host=target/release/host
train() { # FILE ARGS...
  local f=$1; shift
  [ -f "$dir/$f" ] || nice -n 10 "$host" fk train "$@" --seed 1 --out "$dir/$f" >&2
}
train mlp2.fkm --model mlp --hidden 12,15 --epochs 300 --sampling arcsine
train rbf.fkm --model rbf --centres 400 --samples 4000 --candidates 2000 --spread 0.3,0.5,0.8
train pnn.fkm --model pnn --samples 15000 --pd biquadratic-to-bicubic --layers 10 --keep 14
train pnn_improved.fkm --model pnn --samples 45000 --pd tricubic --pnn-inputs rotation --pnn-screen 2000 --layers 15 --keep 14 --pnn-ridge 1e-8
train anfis.fkm --model anfis --samples 4000 --sampling arcsine
counts="$dir/instructions.txt"
if [ -z "${NO_CALLGRIND:-}" ]; then
  command -v valgrind >/dev/null || { apt-get update -qq && apt-get install -y -qq valgrind >/dev/null; }
  count() {
    local out; out=$(mktemp)
    valgrind --tool=callgrind --callgrind-out-file="$out" "$host" fk table --models "$dir" --count "$1" --calls "$2" >/dev/null 2>&1
    awk '/^summary:/ {print $2}' "$out"
    rm -f "$out"
  }
  : > "$counts"
  for e in closed_form least_squares mlp rbf pnn pnn_improved anfis mlp_fixed anfis_fixed refined_1 refined_2; do
    a=$(count "$e" 1); b=$(count "$e" 10001)
    echo "$e $(( (b - a) / 10000 ))" >> "$counts"
  done
  "$host" fk table --models "$dir" --instructions "$counts"
else
  "$host" fk table --models "$dir"
fi
if [ -z "${NO_WORKSPACE:-}" ]; then
  for s in 16 17 18 19; do python3 scripts/random-trajectory.py "$s" > "$dir/random-$s.csv"; done
  for m in mlp2 rbf pnn pnn_improved anfis; do
    [ -f "$dir/$m.fkm" ] || continue
    echo "== $m"
    "$host" fk eval --model "$dir/$m.fkm" --workspace | sed -n '/^workspace grid/,$p'
    for t in "$dir"/random-1[6-9].csv; do
      "$host" fk eval --model "$dir/$m.fkm" --trajectory "$t" | grep -E '^trajectory|worst-angle'
    done
  done
fi
