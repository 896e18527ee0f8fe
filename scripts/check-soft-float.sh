#!/usr/bin/env bash
# Proves the integer-only learned FK needs no FPU: links firmware-fixed for a
# Cortex-M3 (thumbv7m-none-eabi, no FPU) and checks that the image holds no
# soft-float routine. Then links it again with the f32 path enabled and checks
# that the same test does find them (so the check can fail).
set -euo pipefail
cd "$(dirname "$0")/../firmware-fixed"
rustup target add thumbv7m-none-eabi >/dev/null 2>&1 || true
elf=target/thumbv7m-none-eabi/release/firmware-fixed
pattern='__aeabi_[fd]|__(add|sub|mul|div)[sd]f3|__(fix|float)[a-z]*[sd]f|__(eq|ne|lt|le|gt|ge|un)[sd]f2'
cargo build -q --release --target thumbv7m-none-eabi
size=$(stat -c %s "$elf")
if readelf -s "$elf" | grep -Eq "$pattern"; then
  echo "FAIL: the integer-only image links soft-float routines:"
  readelf -s "$elf" | grep -E "$pattern"
  exit 1
fi
echo "integer-only learned FK for thumbv7m-none-eabi: no soft-float routine linked ($size bytes ELF)"
cargo build -q --release --target thumbv7m-none-eabi --features float
n=$(readelf -s "$elf" | grep -Ec "$pattern" || true)
if [ "$n" -eq 0 ]; then
  echo "FAIL: the check found no soft-float routine even in the f32 build: it cannot fail"
  exit 1
fi
echo "control: the f32 build links $n soft-float routines, as it must"
cargo build -q --release --target thumbv7m-none-eabi
