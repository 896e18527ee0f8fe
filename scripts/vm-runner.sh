#!/usr/bin/env bash
# Cargo target runner: runs one test binary inside the vcan VM (one VM per
# binary) and exits with its status; its output comes back on stdout.
#
#   CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER=$PWD/scripts/vm-runner.sh \
#   cargo test -p shoulder-tests --features vcan_tests --test 'vcan*'
#
# Ordinary (dynamically linked) binaries work: the guest has this host's
# libc, libm, libgcc_s and loader. Static ones too:
#   RUSTFLAGS="-C target-feature=+crt-static" ... --target x86_64-unknown-linux-gnu
# scripts/vcan-tests.sh does all of this. See docs/vcan-vm.md.
set -euo pipefail
[ $# -gt 0 ] || { echo "usage: $0 BINARY [ARGS...]" >&2; exit 2; }
exec "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/vcan-vm.sh" run -- "$@"
