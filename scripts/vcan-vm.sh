#!/usr/bin/env bash
# Build (once, cached) and boot a tiny QEMU VM that has a vcan0 interface,
# and run one command inside it. Used because this machine's kernel (and
# CI's) has no CAN support: AF_CAN is missing, `ip link add type vcan` fails.
#
#   scripts/vcan-vm.sh prepare             install tools, fetch the kernel,
#                                          build the initramfs (idempotent)
#   scripts/vcan-vm.sh run [--] CMD ARGS   boot the VM, run CMD in it with
#                                          vcan0 up, exit with CMD's status
#   scripts/vcan-vm.sh shell               interactive busybox shell in the VM
#
# Inside the guest the workspace (and the cargo target directory, if it lives
# elsewhere) is mounted over 9p at the SAME absolute path as on the host, and
# CMD runs in the host's current directory, so absolute paths (test binaries,
# fixtures, output files) work unchanged. Output of CMD (stdout and stderr,
# merged) is streamed to this script's stdout.
#
# Environment:
#   VCAN_VM_DIR      cache directory (default: <workspace>/target/vcan-vm)
#   VCAN_VM_TIMEOUT  seconds before the VM is killed (default: 600)
#   VCAN_VM_MEM      guest memory in MiB (default: 512)
#   VCAN_VM_SMP      guest CPUs (default: 2)
#   VCAN_VM_ACCEL    qemu accelerator (default: tcg; "kvm" where it works)
#   VCAN_VM_ENV      extra space-separated variable names to pass into the
#                    guest (CARGO_*, RUST_*, SHOULDER_*, VCAN_* always pass)
#   VCAN_VM_VERBOSE  1: show the whole serial console (kernel messages too)
#   VCAN_VM_PYTHON   a Python interpreter to run in the guest: the binary
#                    and the shared libraries of it and of its extension
#                    modules go into the initramfs (at their host paths),
#                    its standard library is shared over 9p at the same
#                    path (docs/vcan-vm.md, "Python in the VM")
#
# Run as root on Debian 12 (apt-get is used to install what is missing).
set -euo pipefail

SCRIPT_DIR=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
WORKSPACE=$(cd "$SCRIPT_DIR/.." && pwd)
CACHE=${VCAN_VM_DIR:-$WORKSPACE/target/vcan-vm}
TIMEOUT=${VCAN_VM_TIMEOUT:-600}
MEM=${VCAN_VM_MEM:-512}
SMP=${VCAN_VM_SMP:-2}
ACCEL=${VCAN_VM_ACCEL:-tcg}

# Bump when the initramfs layout or /init changes, to force a rebuild.
LAYOUT_VERSION=7

# Guest kernel modules (dependencies are resolved with modprobe).
MODULES=(can can_raw can_bcm can_gw can_dev vcan
         virtio virtio_ring virtio_pci 9pnet 9pnet_virtio 9p)
# can-utils binaries copied into the guest (with their libraries).
CAN_UTILS=(candump cansend cangen canplayer canbusload cansequence cangw)
# Libraries of dynamically linked Rust binaries (besides libc and the
# loader, which can-utils bring): with them, ordinary `cargo test` binaries
# run in the guest unchanged. Copied from this host, so they match it.
RUST_LIBS=(libgcc_s.so.1 libm.so.6)
START_MARK='@@VCAN-VM-START@@'
END_MARK='@@VCAN-VM-END@@'

log() { printf 'vcan-vm: %s\n' "$*" >&2; }
die() { printf 'vcan-vm: error: %s\n' "$*" >&2; exit 2; }

# Quote a string for a POSIX shell (busybox ash in the guest).
shq() { printf "'%s'" "$(printf '%s' "$1" | sed "s/'/'\\\\''/g")"; }

# Run an apt command; show its output only if it fails.
apt_quiet() {
    local out
    if ! out=$("$@" 2>&1); then
        printf '%s\n' "$out" >&2
        die "$* failed"
    fi
}

APT_UPDATED=0
apt_update_once() {
    if [ "$APT_UPDATED" = 0 ]; then
        log "apt-get update"
        apt_quiet apt-get update -qq
        APT_UPDATED=1
    fi
}

ensure_tools() {
    local missing=()
    command -v qemu-system-x86_64 >/dev/null || missing+=(qemu-system-x86)
    if ! [ -x /bin/busybox ] || ! grep -qx ip <(/bin/busybox --list 2>/dev/null); then
        missing+=(busybox-static)
    fi
    command -v cpio >/dev/null || missing+=(cpio)
    command -v depmod >/dev/null || missing+=(kmod)
    command -v candump >/dev/null || missing+=(can-utils)
    # busybox must be the static one: it runs in the guest without libraries.
    if [ -x /bin/busybox ] && ldd /bin/busybox 2>&1 | grep -q '=>'; then
        missing+=(busybox-static)
    fi
    if [ ${#missing[@]} -gt 0 ]; then
        [ "$(id -u)" = 0 ] || die "missing packages ${missing[*]} (run as root to install them)"
        apt_update_once
        log "apt-get install ${missing[*]}"
        DEBIAN_FRONTEND=noninteractive \
            apt_quiet apt-get install -y -qq \
            --no-install-recommends "${missing[@]}"
    fi
}

# The versioned kernel package that linux-image-amd64 depends on
# (e.g. linux-image-6.1.0-48-amd64). Not the -cloud flavour: it lacks CAN and 9p.
kernel_package() {
    local pkg
    pkg=$(apt-cache depends linux-image-amd64 2>/dev/null \
        | awk '!found && /Depends: linux-image-[0-9]/ {print $2; found = 1}') || true
    if [ -z "$pkg" ]; then
        apt_update_once
        pkg=$(apt-cache depends linux-image-amd64 \
            | awk '!found && /Depends: linux-image-[0-9]/ {print $2; found = 1}')
    fi
    [ -n "$pkg" ] || die "cannot resolve the kernel package of linux-image-amd64"
    printf '%s\n' "$pkg"
}

fetch_kernel() {
    # Reuse a kernel fetched earlier: no network needed once cached.
    if [ -f "$CACHE/kernel/version" ] && [ -f "$CACHE/kernel/vmlinuz" ]; then
        return
    fi
    local pkg kver deb
    rm -rf "$CACHE/kernel" "$CACHE/download"
    mkdir -p "$CACHE/download"
    pkg=$(kernel_package)
    log "fetching $pkg"
    # apt-get download writes to the current directory (as root: _apt cannot
    # write there, which apt reports as a harmless warning). Stale package
    # lists can name a kernel the mirror no longer has: update and retry.
    if ! (cd "$CACHE/download" && apt-get download -qq "$pkg" 2>/dev/null); then
        apt_update_once
        pkg=$(kernel_package)
        log "fetching $pkg (after apt-get update)"
        (cd "$CACHE/download" && apt-get download -qq "$pkg" 2>/dev/null) \
            || die "apt-get download $pkg failed"
    fi
    kver=${pkg#linux-image-}
    deb=$(ls "$CACHE/download"/"$pkg"_*.deb)
    mkdir -p "$CACHE/kernel/root"
    dpkg -x "$deb" "$CACHE/kernel/root"
    [ -d "$CACHE/kernel/root/lib/modules/$kver" ] || die "no modules for $kver in $deb"
    # The package ships no modules.dep: generate it.
    depmod -b "$CACHE/kernel/root" "$kver"
    cp "$CACHE/kernel/root/boot/vmlinuz-$kver" "$CACHE/kernel/vmlinuz"
    printf '%s\n' "$kver" > "$CACHE/kernel/version"
    rm -rf "$CACHE/download"
}

# Unpack the ELF vmlinux from the bzImage. QEMU boots it directly through
# its PVH entry point, which skips the in-guest xz decompression: that alone
# takes 10-15 s under TCG. Falls back to the bzImage if anything is off.
extract_vmlinux() {
    local bz=$1 out=$2 off
    rm -f "$out"
    off=$(LC_ALL=C grep -abo $'\xfd7zXZ\x00' "$bz" | head -n 1 | cut -d: -f1) || true
    if [ -z "$off" ]; then
        log "no xz payload in $bz: booting the bzImage (slower)"
        touch "$out.none"
        return 0
    fi
    tail -c +"$((off + 1))" "$bz" | xz -dc > "$out.tmp" 2>/dev/null || true
    # Keep it only if it is an ELF with the PVH entry note (Xen note type 18).
    if [ "$(head -c 4 "$out.tmp" | od -An -c | tr -d ' ')" = '177ELF' ] \
        && readelf -n "$out.tmp" 2>/dev/null | grep -q 'Unknown note type: (0x00000012)'; then
        mv "$out.tmp" "$out"
    else
        log "cannot unpack a PVH vmlinux from $bz: booting the bzImage (slower)"
        rm -f "$out.tmp"
        touch "$out.none"
    fi
}

# Path of a shared library as the host's loader finds it.
lib_path() {
    # awk reads all of its input: an early `exit` would leave ldconfig to
    # die of SIGPIPE, which pipefail turns into a failure of the script.
    ldconfig -p | awk -v n="$1" '!found && $1 == n && /x86-64/ {print $NF; found = 1}'
}

# Check that a dynamically linked binary finds all its libraries in the
# guest (static binaries always do).
check_libs() {
    local bin=$1 lib missing=()
    [ -f "$bin" ] || return 0
    for lib in $(ldd "$bin" 2>/dev/null | awk '/=> \// {print $3} /^\t\// {print $1}'); do
        grep -qxF "$lib" "$CACHE/initramfs.libs" || missing+=("$lib")
    done
    if [ ${#missing[@]} -gt 0 ]; then
        die "$bin needs ${missing[*]}, which the VM lacks: link it statically" \
            '(RUSTFLAGS="-C target-feature=+crt-static" with --target x86_64-unknown-linux-gnu)'
    fi
}

# Copy an executable and the shared libraries it needs (by ldd) into $1.
copy_with_libs() {
    local dest=$1 bin=$2 lib
    install -D -m 0755 "$bin" "$dest$bin"
    for lib in $(ldd "$bin" 2>/dev/null | awk '/=> \// {print $3} /^\t\// {print $1}'); do
        [ -e "$dest$lib" ] || install -D -m 0755 "$(readlink -f "$lib")" "$dest$lib"
    done
}

# The interpreter named by VCAN_VM_PYTHON (symlinks and pyenv shims
# resolved through the interpreter itself), or nothing.
python_bin() {
    [ -n "${VCAN_VM_PYTHON:-}" ] || return 0
    local exe
    exe=$("$VCAN_VM_PYTHON" -c 'import sys; print(sys.executable)') \
        || die "VCAN_VM_PYTHON=$VCAN_VM_PYTHON does not run"
    readlink -f "$exe"
}

# Its standard library directory (shared with the guest at the same path).
python_stdlib() {
    local py
    py=$(python_bin)
    [ -n "$py" ] || return 0
    "$py" -c 'import sysconfig; print(sysconfig.get_paths()["stdlib"])'
}

# Copy the interpreter and the libraries of its extension modules (all
# of lib-dynload but tkinter, which would bring X11 and Tcl/Tk).
copy_python() {
    local root=$1 py stdlib so lib
    py=$(python_bin)
    stdlib=$(python_stdlib)
    copy_with_libs "$root" "$py"
    for so in "$stdlib"/lib-dynload/*.so; do
        case "$(basename "$so")" in _tkinter*) continue ;; esac
        for lib in $(ldd "$so" 2>/dev/null | awk '/=> \// {print $3} /^\t\// {print $1}'); do
            [ -e "$root$lib" ] || install -D -m 0755 "$(readlink -f "$lib")" "$root$lib"
        done
    done
    # Debug sections only make the initramfs large (libpython: 23 MB).
    if command -v strip >/dev/null; then
        strip --strip-debug "$root$py" 2>/dev/null || true
        for lib in $(ldd "$py" 2>/dev/null | awk '/=> \// {print $3}'); do
            case "$lib" in /lib/*|/usr/lib/*) ;; *) strip --strip-debug "$root$lib" 2>/dev/null || true ;; esac
        done
    fi
}

write_init() {
    cat > "$1" <<'EOF'
#!/bin/sh
# /init of the vcan test VM (generated by scripts/vcan-vm.sh).
export PATH=/usr/bin:/bin:/usr/sbin:/sbin
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev 2>/dev/null
mkdir -p /dev/pts /dev/shm /tmp /run
mount -t devpts devpts /dev/pts
mount -t tmpfs tmpfs /dev/shm
mount -t tmpfs tmpfs /tmp
mount -t tmpfs tmpfs /run
ip link set lo up

fail() { echo "vcan-vm guest: $*"; echo "@@VCAN-VM-END@@ 125"; poweroff -f; }

while read -r m; do
    insmod "/lib/modules/$m" || fail "insmod $m failed"
done < /etc/vcan-vm/modules

ip link add dev vcan0 type vcan || fail "cannot create vcan0"
ip link set up vcan0 || fail "cannot bring vcan0 up"

# 9p shares: tag N is mounted at the path given on the kernel command line
# (vcanvm.mountN=PATH), the same absolute path as on the host.
for arg in $(cat /proc/cmdline); do
    case "$arg" in
        vcanvm.mount*=*)
            tag=${arg%%=*}; tag=${tag#vcanvm.}; path=${arg#*=}
            mkdir -p "$path"
            mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144,cache=mmap \
                "$tag" "$path" || fail "cannot mount 9p share $tag at $path"
            ;;
        vcanvm.job=*) job=${arg#vcanvm.job=} ;;
    esac
done

stty -onlcr 2>/dev/null
if [ -n "$job" ] && ! [ -f "$job/run.sh" ]; then
    fail "job $job/run.sh not found (not under a 9p share?)"
elif [ -n "$job" ]; then
    echo "@@VCAN-VM-START@@"
    sh "$job/run.sh" < /dev/null
    status=$?
    echo "$status" > "$job/status"
    sync
    echo "@@VCAN-VM-END@@ $status"
else
    echo "@@VCAN-VM-START@@"
    echo "vcan-vm: interactive shell; vcan0 is up. 'poweroff -f' to leave."
    setsid cttyhack sh
    echo "@@VCAN-VM-END@@ 0"
fi
poweroff -f
EOF
    chmod 0755 "$1"
}

build_initramfs() {
    local kver stamp libsum
    kver=$(cat "$CACHE/kernel/version")
    # Rebuild when the host's libraries change (they must match the host's
    # binaries that run in the guest).
    libsum=$(for l in "${RUST_LIBS[@]}" libc.so.6; do lib_path "$l"; done \
        | xargs -r readlink -f | xargs -r md5sum | md5sum | cut -c1-12)
    local pybin pysum=""
    pybin=$(python_bin)
    [ -n "$pybin" ] && pysum="$pybin:$(md5sum < "$pybin" | cut -c1-12)"
    stamp="layout=$LAYOUT_VERSION kernel=$kver modules=${MODULES[*]} utils=${CAN_UTILS[*]} libs=$libsum python=$pysum"
    if [ -f "$CACHE/initramfs.img" ] && [ "$(cat "$CACHE/initramfs.stamp" 2>/dev/null)" = "$stamp" ]; then
        return
    fi
    log "building initramfs for $kver"
    local root=$CACHE/initramfs
    rm -rf "$root"
    mkdir -p "$root"/{bin,sbin,usr/bin,usr/sbin,proc,sys,dev,tmp,run,etc/vcan-vm,lib/modules}
    install -m 0755 /bin/busybox "$root/bin/busybox"
    local applet
    for applet in $(/bin/busybox --list); do
        [ -e "$root/bin/$applet" ] || ln -s busybox "$root/bin/$applet"
    done

    # Modules in load order (dependencies first), each once.
    local kroot=$CACHE/kernel/root m path seen=" "
    : > "$root/etc/vcan-vm/modules"
    for m in "${MODULES[@]}"; do
        while read -r _ path _; do
            [ -n "$path" ] || continue
            case "$seen" in *" $path "*) continue ;; esac
            seen="$seen$path "
            local name
            name=$(basename "$path")
            case "$name" in
                *.ko.xz) xz -dc "$path" > "$root/lib/modules/${name%.xz}"; name=${name%.xz} ;;
                *.ko.zst) zstd -qdc "$path" > "$root/lib/modules/${name%.zst}"; name=${name%.zst} ;;
                *.ko.gz) gzip -dc "$path" > "$root/lib/modules/${name%.gz}"; name=${name%.gz} ;;
                *) cp "$path" "$root/lib/modules/$name" ;;
            esac
            echo "$name" >> "$root/etc/vcan-vm/modules"
        done < <(modprobe -d "$kroot" -S "$kver" --show-depends "$m" | grep '^insmod ')
    done

    local u
    for u in "${CAN_UTILS[@]}"; do
        copy_with_libs "$root" "$(command -v "$u")"
    done
    local l p
    for l in "${RUST_LIBS[@]}"; do
        p=$(lib_path "$l")
        [ -n "$p" ] || die "library $l not found on this host"
        install -D -m 0755 "$(readlink -f "$p")" "$root$p"
    done
    [ -n "$pybin" ] && copy_python "$root"
    # What the guest can resolve, for the runner's check of dynamic binaries.
    (cd "$root" && find . \( -name '*.so*' -o -name 'ld-linux*' \) | sed 's|^\.||') \
        > "$CACHE/initramfs.libs.tmp"
    echo "root:x:0:0:root:/root:/bin/sh" > "$root/etc/passwd"
    echo "root:x:0:" > "$root/etc/group"
    write_init "$root/init"

    # Uncompressed: decompressing in the guest costs seconds under TCG.
    (cd "$root" && find . -print0 | cpio --null -o -H newc --quiet) > "$CACHE/initramfs.img.tmp"
    mv "$CACHE/initramfs.img.tmp" "$CACHE/initramfs.img"
    mv "$CACHE/initramfs.libs.tmp" "$CACHE/initramfs.libs"
    printf '%s\n' "$stamp" > "$CACHE/initramfs.stamp"
}

prepare() {
    mkdir -p "$CACHE"
    # One preparer at a time (parallel test runners share the cache).
    exec 9> "$CACHE/.lock"
    flock 9
    local t0=$SECONDS
    ensure_tools
    fetch_kernel
    if ! [ -f "$CACHE/kernel/vmlinux" ] && ! [ -f "$CACHE/kernel/vmlinux.none" ]; then
        extract_vmlinux "$CACHE/kernel/vmlinuz" "$CACHE/kernel/vmlinux"
    fi
    build_initramfs
    [ $((SECONDS - t0)) -gt 1 ] && log "VM ready in $((SECONDS - t0)) s ($CACHE)"
    flock -u 9
    exec 9>&-
}

# Directories shared with the guest: the workspace, plus the cargo target
# directory and the current directory when they are outside it.
share_dirs() {
    local dirs=("$WORKSPACE") d extra
    for extra in "${CARGO_TARGET_DIR:-}" "$PWD" "$@"; do
        [ -n "$extra" ] || continue
        d=$(cd "$extra" 2>/dev/null && pwd) || continue
        local covered=0 s
        for s in "${dirs[@]}"; do
            case "$d/" in "$s"/*) covered=1 ;; esac
        done
        [ "$covered" = 1 ] || dirs+=("$d")
    done
    printf '%s\n' "${dirs[@]}"
}

boot() {
    # $1: job directory or "" for an interactive shell; rest: dirs to share.
    local job=$1; shift
    local kver append qemu_args=() i=0 d
    local kernel=$CACHE/kernel/vmlinux
    [ -f "$kernel" ] || kernel=$CACHE/kernel/vmlinuz
    append="console=ttyS0 quiet loglevel=0 panic=-1 rdinit=/init mitigations=off"
    append+=" tsc=reliable no_timer_check i8042.noaux i8042.nokbd i8042.nomux"
    [ "${VCAN_VM_VERBOSE:-0}" = 1 ] && append=${append/quiet loglevel=0/loglevel=7}
    while read -r d; do
        case "$d" in *[[:space:]]*) die "cannot share a path with spaces: $d" ;; esac
        qemu_args+=(-virtfs "local,path=$d,mount_tag=mount$i,security_model=none,id=fs$i")
        append+=" vcanvm.mount$i=$d"
        i=$((i + 1))
    done < <(share_dirs "$@")
    [ -n "$job" ] && append+=" vcanvm.job=$job"
    qemu_args+=(-accel "$ACCEL" -machine q35 -cpu max -smp "$SMP" -m "$MEM"
        -kernel "$kernel" -initrd "$CACHE/initramfs.img"
        -append "$append" -nographic -no-reboot -nodefaults
        -chardev stdio,id=con,signal=on -serial chardev:con)
    if [ -n "$job" ]; then
        timeout --foreground -k 5 "$TIMEOUT" qemu-system-x86_64 "${qemu_args[@]}" < /dev/null
    else
        qemu-system-x86_64 "${qemu_args[@]}"
    fi
}

# Print the guest console between the start and end markers, and nothing
# else (firmware and kernel noise), unless VCAN_VM_VERBOSE=1.
filter_console() {
    if [ "${VCAN_VM_VERBOSE:-0}" = 1 ]; then
        cat
    else
        # The end marker may follow output that lacked a final newline.
        sed -u -n "/$START_MARK\$/,/$END_MARK/{/$START_MARK\$/d;/$END_MARK/{s/$END_MARK.*\$//;/^\$/d;};p;}"
    fi
}

run() {
    [ "${1:-}" = "--" ] && shift
    [ $# -gt 0 ] || die "usage: $0 run [--] COMMAND [ARGS...]"
    prepare
    check_libs "$(command -v "$1" || echo "$1")"
    local job runs=$CACHE/jobs
    mkdir -p "$runs"
    job=$(mktemp -d "$runs/job.XXXXXX")
    # Pass the command's directory (and the binary's) to the guest too.
    local bin_dir
    bin_dir=$(dirname "$(readlink -f "$(command -v "$1" || echo "$1")")")
    # Never a system directory: the host's /usr/bin mounted over the
    # guest's would hide busybox (`run -- sh ...` then found the host's
    # `ip`, which needs libraries the guest lacks).
    case "$bin_dir" in /usr|/usr/*|/bin|/sbin|/lib*) bin_dir="" ;; esac
    {
        echo "cd $(shq "$PWD") || exit 126"
        local name
        for name in $(compgen -e); do
            case "$name" in
                CARGO_*|RUST_*|SHOULDER_*|VCAN_*) ;;
                *) case " ${VCAN_VM_ENV:-} " in *" $name "*) ;; *) continue ;; esac ;;
            esac
            echo "export $name=$(shq "${!name}")"
        done
        echo "export HOME=/tmp"
        local arg line=""
        for arg in "$@"; do line+="$(shq "$arg") "; done
        echo "exec $line"
    } > "$job/run.sh"
    local start rc qrc=0
    start=${EPOCHREALTIME/./}
    set +e
    boot "$job" "$bin_dir" "$runs" $(python_stdlib) | filter_console
    qrc=${PIPESTATUS[0]}
    set -e
    if [ -f "$job/status" ]; then
        rc=$(cat "$job/status")
    elif [ "$qrc" = 124 ] || [ "$qrc" = 137 ]; then
        log "VM timed out after ${TIMEOUT}s running: $*"
        rc=124
    else
        log "VM ended without an exit status (qemu status $qrc): $*"
        rc=125
    fi
    local ms=$(( (${EPOCHREALTIME/./} - start) / 1000 ))
    log "$(basename "$1"): exit $rc, VM $((ms / 1000)).$(printf '%03d' $((ms % 1000)))s"
    rm -rf "$job"
    return "$rc"
}

main() {
    local cmd=${1:-}
    [ $# -gt 0 ] && shift
    case "$cmd" in
        prepare) prepare ;;
        run) run "$@" ;;
        shell) prepare; boot "" ;;
        *) die "usage: $0 {prepare|run [--] CMD [ARGS...]|shell}" ;;
    esac
}

main "$@"
