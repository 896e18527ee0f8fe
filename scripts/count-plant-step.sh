#!/usr/bin/env bash
# Instructions per 10 kHz plant step (force source: RK4; hydraulic: the
# legs' sub-step and semi-implicit Euler), counted by callgrind: 1 and 10001
# steps, difference / 10000. Usage: scripts/count-plant-step.sh
set -euo pipefail
cd "$(dirname "$0")/.."
command -v valgrind >/dev/null || { apt-get update -qq && apt-get install -y -qq valgrind >/dev/null; }
cargo build -q --release -p shoulder-plant --example plant_step_count
bin=target/release/examples/plant_step_count
count() {
  local out; out=$(mktemp)
  valgrind --tool=callgrind --callgrind-out-file="$out" "$bin" "$@" >/dev/null 2>&1
  awk '/^summary:/ {print $2}' "$out"
  rm -f "$out"
}
printf '%-12s %12s\n' model instructions/step
a=$(count force 1); b=$(count force 10001)
printf '%-16s %12d\n' force $(( (b - a) / 10000 ))
for k in 1 2 4; do
  a=$(count hydraulic 1 "$k"); b=$(count hydraulic 10001 "$k")
  printf '%-16s %12d\n' "hydraulic x$k" $(( (b - a) / 10000 ))
done
