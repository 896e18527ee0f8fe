#!/usr/bin/env bash
# Short fuzz run of every cargo-fuzz target on its checked-in seed corpus
# (docs/fuzzing.md). Installs nightly and cargo-fuzz when missing. Fails on
# the first crash; the crashing input is left in fuzz/artifacts/<target>/.
#
#   FUZZ_SECONDS=15 scripts/fuzz-smoke.sh     # per target (default 15)
#   FUZZ_TARGET_DIR=DIR                        # cargo target dir (default fuzz/target)
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${FUZZ_SECONDS:-15}

if ! rustup run nightly rustc --version >/dev/null 2>&1; then
    rustup toolchain install nightly --profile minimal
fi
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
    cargo install cargo-fuzz --locked
fi

cd fuzz
# The dev profile (debug assertions and overflow checks on) builds in about
# half the CPU time of --release, which matters more than speed for a 15 s
# smoke; the long runs use `-s none -a` (release). No sanitizer (-s none): the
# code under test is safe Rust (core forbids unsafe_code), so ASan would
# only halve the speed.
flags=(-s none --dev)
if [ -n "${FUZZ_TARGET_DIR:-}" ]; then
    flags+=(--target-dir "$FUZZ_TARGET_DIR")
fi
cargo +nightly fuzz build "${flags[@]}"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for t in $(cargo +nightly fuzz list); do
    mkdir -p "$work/$t"
    echo "--- fuzz $t (${secs} s)"
    # New inputs go to the scratch corpus; the seeds are only read.
    if cargo +nightly fuzz run "${flags[@]}" "$t" "$work/$t" "corpus/$t" -- \
        -max_total_time="$secs" -timeout=5 -print_final_stats=1 >"$work/$t.log" 2>&1; then
        grep -E '^(#[0-9]+ +DONE|stat::average_exec)' "$work/$t.log" || true
    else
        tail -n 40 "$work/$t.log"
        echo "fuzz $t: crash (the input is in fuzz/artifacts/$t/)"
        exit 1
    fi
done
