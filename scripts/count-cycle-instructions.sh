#!/usr/bin/env bash
# Instructions per control cycle (and per plant step), counted by callgrind:
# runs each routine 1 and 10001 times and divides the difference by 10000,
# so start-up costs cancel (plant_held: one call = 10 plant steps). Usage: scripts/count-cycle-instructions.sh [ROUTINE...]
set -euo pipefail
cd "$(dirname "$0")/.."
command -v valgrind >/dev/null || { apt-get update -qq && apt-get install -y -qq valgrind >/dev/null; }
cargo build -q --release -p shoulder-plant --example cycle_count
bin=target/release/examples/cycle_count
routines=("$@")
[ ${#routines[@]} -gt 0 ] || routines=(ct_closed_form_f32 ct_least_squares_f32 pd_closed_form_f32 ct_closed_form plant_step plant_held)
count() {
  local out; out=$(mktemp)
  valgrind --tool=callgrind --callgrind-out-file="$out" "$bin" "$1" "$2" >/dev/null 2>&1
  awk '/^summary:/ {print $2}' "$out"
  rm -f "$out"
}
printf '%-22s %12s\n' routine instructions/call
for r in "${routines[@]}"; do
  a=$(count "$r" 1); b=$(count "$r" 10001)
  printf '%-22s %12d\n' "$r" $(( (b - a) / 10000 ))
done
