#!/usr/bin/env bash
# The controller node on an emulated Cortex-M4F (QEMU netduinoplus2,
# STM32F405; docs/firmware.md): builds firmware/ for thumbv7em-none-eabihf,
# runs it under QEMU with -icount shift=0 (one virtual ns per instruction,
# read through TIM2: instruction counts per part of the cycle), checks its
# output bit for bit against the host build of the same code (the test
# firmware/tests/qemu_log.rs), and prints the counts, the stack high-water
# marks and the image's flash and RAM.
# FW_CYCLES (default 1000): cycles per FK method.
set -euo pipefail
cd "$(dirname "$0")/../firmware"
export FW_CYCLES=${FW_CYCLES:-1000}
# Debian packages: qemu-system-arm (the emulator), llvm (llvm-size, llvm-nm).
need=()
command -v qemu-system-arm >/dev/null || need+=(qemu-system-arm)
{ command -v llvm-size >/dev/null && command -v llvm-nm >/dev/null; } || need+=(llvm)
if [ ${#need[@]} -gt 0 ]; then
    [ "$(id -u)" = 0 ] || { echo "firmware-qemu: ${need[*]} missing (run as root to install)" >&2; exit 2; }
    out=$(apt-get update -qq 2>&1 && DEBIAN_FRONTEND=noninteractive \
        apt-get install -y -qq --no-install-recommends "${need[@]}" 2>&1) || { printf '%s\n' "$out" >&2; exit 2; }
fi
rustup target add thumbv7em-none-eabihf >/dev/null 2>&1 || true
cargo build -q --release --target thumbv7em-none-eabihf
elf=target/thumbv7em-none-eabihf/release/shoulder-firmware
log=$PWD/target/qemu.log
# -icount shift=0: exactly 1 ns of virtual time per guest instruction
# (deterministic: the same counts every run).
timeout 900 qemu-system-arm -machine netduinoplus2 -cpu cortex-m4 -nographic \
    -semihosting-config enable=on,target=native -icount shift=0 -kernel "$elf" >"$log"
grep -E '^(cal|t|stack) ' "$log"
FIRMWARE_QEMU_LOG=$log cargo test -q --release
echo "image (llvm-size; flash = text + data, RAM = data + bss):"
llvm-size "$elf"

# Only the configured FK solver is linked: node-image and the application
# are built around the closed form (Controller::update_with), so neither may
# hold the least-squares solver's symbol; node-image built around the least
# squares must (so the check can fail).
ls_symbol='shoulder_core::fk::least_squares::least_squares'
# grep reads all of llvm-nm's output (not -q): under pipefail an early exit of
# grep -q can fail the pipeline with SIGPIPE on llvm-nm, a false "not linked".
has_ls() { llvm-nm -C "$1" | grep "$ls_symbol" >/dev/null; }
ni=target/thumbv7em-none-eabihf/release/node-image
if has_ls "$ni"; then
    echo "FAIL: the closed-form node-image links the least-squares FK" >&2
    exit 1
fi
cargo build -q --release --target thumbv7em-none-eabihf --bin node-image --features fk-least-squares
has_ls "$ni" || { echo "FAIL: no least-squares symbol even in its own image: the check cannot fail" >&2; exit 1; }
echo "node-image (closed form): no least-squares FK linked; control: its least-squares build links it"
echo "node-image (llvm-size, least squares):"
llvm-size "$ni"
cargo build -q --release --target thumbv7em-none-eabihf --bin node-image
echo "node-image (llvm-size, closed form):"
llvm-size "$ni"

# The STM32F405 application (stm32f4xx-hal, bxCAN, TIM2 at 1 kHz): it must
# build; its size is reported, and it must hold no core::fmt (its panic
# handler does not format).
cargo build -q --release --target thumbv7em-none-eabihf --features stm32 --bin stm32f405
app=target/thumbv7em-none-eabihf/release/stm32f405
echo "STM32F405 application (llvm-size):"
llvm-size "$app"
if llvm-nm -C "$app" | grep 'core::fmt' >/dev/null; then
    echo "FAIL: the application links core::fmt:" >&2
    llvm-nm -C "$app" | grep 'core::fmt' | head >&2
    exit 1
fi
echo "STM32F405 application: no core::fmt symbol"
if has_ls "$app"; then
    echo "FAIL: the closed-form application links the least-squares FK" >&2
    exit 1
fi
echo "STM32F405 application: no least-squares FK linked"
# Its clocks are set with integer constants and its start-up (geometry,
# dynamics, trajectory check) computes in f32: the release image links no
# software double routine (the profile-app image still does, in the
# parameter checks that opt-level z does not fold; docs/firmware.md).
# (The pattern of scripts/check-soft-float.sh.)
dpattern='(__aeabi_d[a-z0-9]*|__aeabi_[a-z0-9]+2d|__[a-z]+df[0-9a-z]*)$'
if llvm-nm "$app" | awk '{print $NF}' | grep -E "$dpattern" >/dev/null; then
    echo "FAIL: the application links software double routines:" >&2
    llvm-nm "$app" | awk '{print $NF}' | grep -E "$dpattern" | head >&2
    exit 1
fi
echo "STM32F405 application: no software double routine"
# The application built for size (profile app: opt-level z, the node's
# counts above are from the release profile).
cargo build -q --profile app --target thumbv7em-none-eabihf --features stm32 --bin stm32f405
echo "STM32F405 application, profile app (llvm-size):"
llvm-size target/thumbv7em-none-eabihf/app/stm32f405
