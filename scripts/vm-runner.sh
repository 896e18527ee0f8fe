#!/usr/bin/env bash
# Cargo target runner: runs one (static) test binary inside the vcan VM and
# exits with its status. Use with an explicit --target so RUSTFLAGS reach only
# the target artifacts:
#
#   RUSTFLAGS="-C target-feature=+crt-static" \
#   CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER=$PWD/scripts/vm-runner.sh \
#   cargo test -p shoulder-tests --features vcan_tests \
#       --target x86_64-unknown-linux-gnu --test 'vcan*'
#
# scripts/vcan-tests.sh does all of this. See docs/vcan-vm.md.
set -euo pipefail
[ $# -gt 0 ] || { echo "usage: $0 BINARY [ARGS...]" >&2; exit 2; }
if ldd "$1" 2>&1 | grep -q '=>'; then
    echo "vm-runner: $1 is dynamically linked; build with" \
        'RUSTFLAGS="-C target-feature=+crt-static" and --target x86_64-unknown-linux-gnu' >&2
    exit 2
fi
exec "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/vcan-vm.sh" run -- "$@"
