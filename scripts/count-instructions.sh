#!/usr/bin/env bash
# Instructions per call of the kinematics routines, counted by callgrind
# (repeatable on a noisy machine): runs each routine 1 and 10001 times and
# divides the difference by 10000, so start-up costs cancel.
# Usage: scripts/count-instructions.sh [ROUTINE...]
set -euo pipefail
cd "$(dirname "$0")/.."
command -v valgrind >/dev/null || { apt-get update -qq && apt-get install -y -qq valgrind >/dev/null; }
cargo build -q --release -p shoulder-core --example fk_count
bin=target/release/examples/fk_count
routines=("$@")
[ ${#routines[@]} -gt 0 ] || routines=(ik jacobian_theta closed_form closed_form_cond least_squares ik_f32 jacobian_theta_f32 closed_form_f32 closed_form_cond_f32 least_squares_f32)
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
