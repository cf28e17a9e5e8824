#!/usr/bin/env bash
# tests/vcan/vm.sh: run one host command inside a small VM whose kernel has
# SocketCAN, with vcan0 and vcan1 up.
#
# Usage: tests/vcan/vm.sh [--timeout SECS] [--] CMD [ARGS...]
#
# For machines whose kernel has no CAN (socket(AF_CAN) fails). Boots the
# Debian kernel unpacked by setup.sh under `qemu-system-x86_64 -accel tcg
# -cpu max` (KVM is unusable on these machines) with a busybox initramfs that
# this script builds and caches. The guest:
#   - loads the virtio/9p modules and mounts the host's root read-only over 9p
#     (mount_tag host), then makes a chroot of it with proc, sys, dev, dev/pts,
#     dev/shm and a tmpfs /tmp;
#   - mounts $LFD_VCAN_OUT (and each dir of $LFD_VCAN_RW) writable over 9p at
#     the same path, so the command's outputs land on the host;
#   - loads can, can-raw, can-dev, vcan (and $LFD_VCAN_MODULES), creates vcan0
#     and vcan1 (txqueuelen $LFD_VCAN_TXQUEUELEN) and brings them and lo up;
#   - runs CMD in the chroot, in the caller's working directory, with stdin
#     /dev/null, a clean environment holding only the variables listed below,
#     and its stdout/stderr streamed to this script's stdout/stderr (two serial
#     ports; the kernel console goes to a third, kept out of both).
# The host's files are seen as they are, so CMD is a host binary (a test
# binary built beforehand with `cargo test --no-run`, cangen, ...). Programs
# run several times slower than natively under TCG.
#
# Exit code: CMD's exit code; 124 when the timeout fired (qemu killed); 125
# when the VM failed before or around CMD (the message says what, and the tail
# of the kernel log is printed); 2 on a usage error.
#
# Environment (all optional):
#   LFD_VCAN_TIMEOUT   hard timeout in seconds, boot included (default 900;
#                      --timeout overrides)
#   LFD_VCAN_OUT       host dir shared writable (default <repo>/target/vcan-out;
#                      created if missing)
#   LFD_VCAN_RW        more host dirs shared writable, colon-separated
#   LFD_VCAN_ENV       more variable names to pass into the guest, space-separated
#   LFD_VCAN_MEM_MB    guest memory (default 2048)
#   LFD_VCAN_SMP       guest vCPUs (default 2)
#   LFD_VCAN_TXQUEUELEN  txqueuelen of vcan0/vcan1 (default 1000)
#   LFD_VCAN_MODULES   extra kernel modules to load, space-separated (e.g. can-bcm)
#   LFD_VCAN_CACHE     cache dir of setup.sh (default tests/vcan/.cache)
#   LFD_VCAN_VERBOSE   1 = kernel log level 7, timings and the kernel log on stderr
#   LFD_VCAN_TIMING_FILE  if set, written with boot_s= (guest uptime when CMD
#                      starts) cmd_s= (CMD's run time) prep_s= (host work before
#                      qemu starts) wall_s= (qemu start to exit) lines
#   LFD_VCAN_KEEP      1 = keep the per-run dir (/tmp/lfd-vcan.*) for debugging
# Passed into the guest: PATH HOME USER LOGNAME LANG LC_* TZ CI and every
# RUST_*, CARGO_* and LFD_* variable, plus LFD_VCAN_MODE=vm.
set -euo pipefail

t_start="$(date +%s.%N)"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
cache="${LFD_VCAN_CACHE:-$here/.cache}"
timeout_s="${LFD_VCAN_TIMEOUT:-900}"
verbose="${LFD_VCAN_VERBOSE:-0}"

err() { printf 'vm.sh: %s\n' "$*" >&2; }
usage() {
    err "usage: vm.sh [--timeout SECS] [--] CMD [ARGS...]"
    exit 2
}

while [ $# -gt 0 ]; do
    case "$1" in
        --timeout) [ $# -ge 2 ] || usage; timeout_s="$2"; shift 2 ;;
        --timeout=*) timeout_s="${1#--timeout=}"; shift ;;
        --) shift; break ;;
        -*) err "unknown option $1"; usage ;;
        *) break ;;
    esac
done
[ $# -ge 1 ] || usage
case "$timeout_s" in '' | *[!0-9]*) err "--timeout wants whole seconds, got '$timeout_s'"; exit 2 ;; esac

# --- prerequisites ------------------------------------------------------------
command -v qemu-system-x86_64 >/dev/null \
    || { err "qemu-system-x86_64 not found: run tests/vcan/setup.sh as root"; exit 125; }
[ -x /bin/busybox ] && /bin/busybox --list 2>/dev/null | grep -x insmod >/dev/null \
    || { err "/bin/busybox (busybox-static) not found: run tests/vcan/setup.sh"; exit 125; }
[ -f "$cache/kernel/current" ] \
    || { err "no guest kernel in $cache/kernel: run tests/vcan/setup.sh"; exit 125; }
kver="$(cat "$cache/kernel/current")"
kroot="$cache/kernel/$kver"
vmlinuz="$kroot/boot/vmlinuz-$kver"
moddir="$kroot/lib/modules/$kver/kernel"
[ -f "$vmlinuz" ] && [ -d "$moddir" ] \
    || { err "guest kernel $kver incomplete in $kroot: run tests/vcan/setup.sh"; exit 125; }

# --- kernel image -----------------------------------------------------------------
# The bzImage is xz-compressed, and decompressing it under TCG costs about 3 s
# of every boot. When the kernel has PVH, boot its uncompressed ELF image
# instead (qemu enters it directly), unpacked once into the cache.
kernel="$vmlinuz"
if grep -qx 'CONFIG_PVH=y' "$kroot/boot/config-$kver" 2>/dev/null; then
    elf="$cache/vmlinux-$kver"
    if [ ! -f "$elf" ]; then
        off="$(LC_ALL=C grep -obUaP '\xfd7zXZ\x00' "$vmlinuz" | sed -n 1p | cut -d: -f1 || true)"
        if [ -n "$off" ]; then
            tail -c +"$((off + 1))" "$vmlinuz" | xz -dc >"$elf.tmp.$$" 2>/dev/null || true
            if [ "$(head -c 4 "$elf.tmp.$$" | od -An -c | tr -d ' ')" = '177ELF' ]; then
                mv "$elf.tmp.$$" "$elf"
            fi
        fi
        rm -f "$elf.tmp.$$"
    fi
    [ -f "$elf" ] && kernel="$elf"
fi
# qboot starts faster than SeaBIOS; LFD_VCAN_BIOS=default keeps qemu's own.
bios="${LFD_VCAN_BIOS:-/usr/share/qemu/qboot.rom}"
bios_args=()
if [ "$bios" != default ] && [ -f "$bios" ]; then bios_args=(-bios "$bios"); fi

# --- module load order from the modules' own depends= fields -----------------
declare -A mod_path=()
while IFS= read -r f; do
    b="${f##*/}"
    b="${b%.ko}"
    mod_path["${b//-/_}"]="$f"
done < <(find "$moddir" -name '*.ko')
declare -A mod_seen=()
mod_order=()
add_mod() {
    local n="${1//-/_}" f dep deps
    [ -n "${mod_seen[$n]:-}" ] && return 0
    mod_seen[$n]=1
    f="${mod_path[$n]:-}"
    [ -n "$f" ] || { err "kernel $kver has no module $1"; exit 125; }
    deps="$(tr '\0' '\n' <"$f" | sed -n 's/^depends=//p' | sed -n 1p)"
    for dep in ${deps//,/ }; do add_mod "$dep"; done
    mod_order+=("$n")
}
# 9p over virtio first (needed to reach the host), then CAN.
for m in virtio_pci 9pnet_virtio 9p can can-raw can-dev vcan ${LFD_VCAN_MODULES:-}; do
    add_mod "$m"
done

# --- guest init -----------------------------------------------------------------
# Runs as PID 1 in the initramfs (busybox ash). Reads its job from the per-run
# share "lfdrun": `shares` (tag and path of each writable share), `cmd.sh`
# (the command), and writes `rc` and `timing` there.
read -r -d '' guest_init <<'INIT' || true
#!/bin/busybox sh
/bin/busybox mkdir -p /proc /sys /dev /tmp /host /lfdrun
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev
exec 3>/dev/ttyS2
exec </dev/null
log() { echo "init: [$(cut -d' ' -f1 /proc/uptime)] $*" >&3; }
halt_now() {
    sync
    poweroff -f
    sleep 1000
}
fail() {
    log "FAIL: $*"
    echo "vm.sh (guest): $*" >/dev/ttyS1
    [ -w /lfdrun ] && echo "$*" >/lfdrun/harness-error
    stty -F /dev/ttyS1 raw -echo
    halt_now
}
# Raw ttys: no \n -> \r\n, no echo.
stty -F /dev/ttyS0 raw -echo
stty -F /dev/ttyS1 raw -echo
while read -r m; do
    insmod "/lib/modules/$m.ko" || fail "insmod $m failed"
done </modules.list
log "modules loaded"
opts=trans=virtio,version=9p2000.L,msize=512000
mount -t 9p -o "$opts" lfdrun /lfdrun || fail "cannot mount the run share"
mount -t 9p -o "$opts,ro,cache=loose" host /host || fail "cannot mount the host root"
mount -t proc proc /host/proc || fail "mount /proc"
mount -t sysfs sysfs /host/sys || fail "mount /sys"
mount -t devtmpfs devtmpfs /host/dev || fail "mount /dev"
mkdir -p /host/dev/pts /host/dev/shm
# What udev would add: bash's process substitution needs /dev/fd.
ln -sf /proc/self/fd /host/dev/fd
ln -sf /proc/self/fd/0 /host/dev/stdin
ln -sf /proc/self/fd/1 /host/dev/stdout
ln -sf /proc/self/fd/2 /host/dev/stderr
mount -t devpts devpts /host/dev/pts || fail "mount /dev/pts"
mount -t tmpfs tmpfs /host/dev/shm || fail "mount /dev/shm"
mount -t tmpfs -o mode=1777 tmpfs /host/tmp || fail "mount /tmp"
while read -r tag path; do
    mkdir -p "/host$path" 2>/dev/null
    mount -t 9p -o "$opts,cache=mmap" "$tag" "/host$path" \
        || fail "cannot mount the writable share $path"
done </lfdrun/shares
log "mounted"
txq="$(cat /lfdrun/txqueuelen)"
ip link set up dev lo || fail "cannot bring lo up"
for i in vcan0 vcan1; do
    ip link add dev $i type vcan || fail "cannot create $i"
    echo "$txq" >/sys/class/net/$i/tx_queue_len || fail "cannot set the txqueuelen of $i"
    ip link set up dev $i || fail "cannot bring $i up"
done
log "vcan0 and vcan1 up"
t_cmd="$(cut -d' ' -f1 /proc/uptime)"
log "running the command"
( . /lfdrun/cmd.sh ) >/dev/ttyS0 2>/dev/ttyS1
rc=$?
t_end="$(cut -d' ' -f1 /proc/uptime)"
log "command exited $rc"
# Leftover background processes of the command: stop them, then wait until
# both ttys have sent everything (stty sets attributes with TCSADRAIN).
kill -TERM -1 2>/dev/null
sleep 0.1
kill -KILL -1 2>/dev/null
stty -F /dev/ttyS0 raw -echo
stty -F /dev/ttyS1 raw -echo
printf 'boot_s=%s\ncmd_s=%s\n' "$t_cmd" "$(echo "$t_end $t_cmd" | awk '{printf "%.3f", $1 - $2}')" >/lfdrun/timing
sync
echo "$rc" >/lfdrun/rc.tmp && mv /lfdrun/rc.tmp /lfdrun/rc
halt_now
INIT

# --- initramfs (cached by content) -------------------------------------------
busybox_id="$(sha256sum /bin/busybox)"
key="$( { printf '%s\n' "$kver" "$busybox_id" "${mod_order[@]}"; printf '%s' "$guest_init"; } \
    | sha256sum | cut -c1-16)"
initrd="$cache/initramfs-$kver-$key.cpio"
if [ ! -f "$initrd" ]; then
    stage="$cache/.initramfs.$$"
    rm -rf "$stage"
    mkdir -p "$stage/bin" "$stage/lib/modules"
    cp /bin/busybox "$stage/bin/busybox"
    printf '%s\n' "$guest_init" >"$stage/init"
    chmod 755 "$stage/init"
    for n in "${mod_order[@]}"; do cp "${mod_path[$n]}" "$stage/lib/modules/$n.ko"; done
    printf '%s\n' "${mod_order[@]}" >"$stage/modules.list"
    (cd "$stage" && find . | /bin/busybox cpio -o -H newc 2>/dev/null) >"$initrd.tmp.$$"
    rm -rf "$stage"
    mv "$initrd.tmp.$$" "$initrd"
    for f in "$cache"/initramfs-*.cpio; do
        [ "$f" = "$initrd" ] || rm -f "$f"
    done
    [ "$verbose" = 1 ] && err "built $initrd (modules: ${mod_order[*]})"
fi

# --- the run ----------------------------------------------------------------------
out="${LFD_VCAN_OUT:-$repo/target/vcan-out}"
mkdir -p "$out"
out="$(cd "$out" && pwd -P)"
rw_dirs=("$out")
IFS=: read -r -a extra_rw <<<"${LFD_VCAN_RW:-}"
for d in "${extra_rw[@]}"; do
    [ -n "$d" ] || continue
    [ -d "$d" ] || { err "LFD_VCAN_RW: $d is not a directory"; exit 2; }
    rw_dirs+=("$(cd "$d" && pwd -P)")
done
for d in "${rw_dirs[@]}"; do
    case "$d" in
        *[[:space:]]*) err "writable share path has white space: '$d'"; exit 2 ;;
        /) err "the host root cannot be a writable share"; exit 2 ;;
    esac
done

# The guest's /tmp is a fresh tmpfs: a working directory there must be shared.
cwd="$(pwd -P)"
case "$cwd/" in
    /tmp/* | /dev/* | /proc/* | /sys/*)
        shared=0
        for d in "${rw_dirs[@]}"; do
            case "$cwd/" in "$d"/*) shared=1 ;; esac
        done
        if [ "$shared" = 0 ]; then
            err "the working directory $cwd is hidden in the guest (its /tmp, /dev, /proc, /sys are its own);"
            err "run from elsewhere, or share it writable with LFD_VCAN_RW=$cwd"
            exit 2
        fi
        ;;
esac

run="$(mktemp -d /tmp/lfd-vcan.XXXXXX)"
qemu_pid=""
watchdog_pid=""
cat_pids=()
cleanup() {
    [ -n "$watchdog_pid" ] && kill "$watchdog_pid" 2>/dev/null
    if [ -n "$qemu_pid" ] && kill -0 "$qemu_pid" 2>/dev/null; then
        kill -TERM "$qemu_pid" 2>/dev/null || true
        sleep 0.5
        kill -KILL "$qemu_pid" 2>/dev/null || true
    fi
    release_fifos
    for p in "${cat_pids[@]}"; do kill "$p" 2>/dev/null || true; done
    if [ "${LFD_VCAN_KEEP:-0}" = 1 ]; then err "kept $run"; else rm -rf "$run"; fi
}
# A reader still blocked opening its fifo (qemu never opened it) gets EOF.
release_fifos() {
    local f
    for f in "$run/stdout.fifo" "$run/stderr.fifo"; do
        [ -p "$f" ] && dd of="$f" oflag=nonblock count=0 </dev/null 2>/dev/null || true
    done
}
trap cleanup EXIT
trap 'err "interrupted"; exit 130' INT
trap 'err "terminated"; exit 143' TERM

# Writable shares, parents before children.
: >"$run/shares"
i=0
virtfs_rw=()
while IFS= read -r d; do
    printf 'rw%d %s\n' "$i" "$d" >>"$run/shares"
    virtfs_rw+=(-virtfs "local,path=$d,mount_tag=rw$i,security_model=none")
    i=$((i + 1))
done < <(printf '%s\n' "${rw_dirs[@]}" | sort -u | awk '{ print length($0) " " $0 }' | sort -n | cut -d' ' -f2-)
printf '%s\n' "${LFD_VCAN_TXQUEUELEN:-1000}" >"$run/txqueuelen"

# The command, as a script for the guest's busybox ash: exec into the chroot
# with a clean environment, cd to our working directory, exec CMD.
pass_var() {
    [ "$1" = LFD_VCAN_MODE ] && return 1
    case "$1" in PATH | HOME | USER | LOGNAME | LANG | TZ | CI | LC_* | RUST_* | CARGO_* | LFD_*) return 0 ;; esac
    case " ${LFD_VCAN_ENV:-} " in *" $1 "*) return 0 ;; esac
    return 1
}
q() { printf "'%s'" "${1//\'/\'\\\'\'}"; }
{
    printf 'set --'
    for a in "$@"; do printf ' %s' "$(q "$a")"; done
    printf '\nexec chroot /host /usr/bin/env -i'
    for name in $(compgen -e | sort); do
        pass_var "$name" || continue
        printf ' %s' "$(q "$name=${!name}")"
    done
    printf ' LFD_VCAN_MODE=vm /bin/sh -c %s lfd-vcan %s "$@"\n' \
        "$(q 'cd "$1" || exit 125; shift; exec "$@"')" "$(q "$cwd")"
} >"$run/cmd.sh"

if [ "$verbose" = 1 ]; then
    append="console=ttyS2 loglevel=7"
else
    append="console=ttyS2 quiet loglevel=0"
fi
append="$append panic=-1 mitigations=off random.trust_cpu=on i8042.noaux i8042.nokbd"

mkfifo "$run/stdout.fifo" "$run/stderr.fifo"
cat "$run/stdout.fifo" &
cat_pids+=($!)
cat "$run/stderr.fifo" >&2 &
cat_pids+=($!)

t0="$(date +%s.%N)"
qemu-system-x86_64 \
    -accel tcg -cpu max -smp "${LFD_VCAN_SMP:-2}" -m "${LFD_VCAN_MEM_MB:-2048}" \
    -nodefaults -no-user-config -display none -vga none -nic none -no-reboot \
    "${bios_args[@]}" -kernel "$kernel" -initrd "$initrd" -append "$append" \
    -chardev "file,id=s0,path=$run/stdout.fifo" -serial chardev:s0 \
    -chardev "file,id=s1,path=$run/stderr.fifo" -serial chardev:s1 \
    -chardev "file,id=s2,path=$run/kernel.log" -serial chardev:s2 \
    -virtfs "local,path=$run,mount_tag=lfdrun,security_model=none" \
    -virtfs "local,path=/,mount_tag=host,security_model=none,readonly=on,multidevs=remap" \
    "${virtfs_rw[@]}" \
    </dev/null >"$run/qemu.log" 2>&1 &
qemu_pid=$!

# Hard timeout: a watchdog that kills qemu.
(
    trap 'kill "$sleep_pid" 2>/dev/null; exit 0' TERM
    sleep "$timeout_s" &
    sleep_pid=$!
    wait "$sleep_pid"
    kill -TERM "$qemu_pid" 2>/dev/null && touch "$run/timed-out"
    sleep 2
    kill -KILL "$qemu_pid" 2>/dev/null
) </dev/null >/dev/null 2>&1 &
watchdog_pid=$!

qemu_rc=0
wait "$qemu_pid" || qemu_rc=$?
qemu_pid=""
kill "$watchdog_pid" 2>/dev/null || true
wait "$watchdog_pid" 2>/dev/null || true
watchdog_pid=""
release_fifos
for p in "${cat_pids[@]}"; do wait "$p" 2>/dev/null || true; done
cat_pids=()
t1="$(date +%s.%N)"
wall_s="$(echo "$t1 $t0" | awk '{printf "%.3f", $1 - $2}')"

show_kernel_log() {
    if [ -s "$run/qemu.log" ]; then
        err "qemu said:"
        sed 's/^/  qemu: /' "$run/qemu.log" >&2
    fi
    if [ -s "$run/kernel.log" ]; then
        err "last lines of the guest console:"
        tail -n 30 "$run/kernel.log" | sed 's/^/  guest: /' >&2
    fi
}

if [ -f "$run/timed-out" ]; then
    err "timeout: '$*' did not finish within ${timeout_s} s (boot included); qemu killed"
    show_kernel_log
    exit 124
fi
rc="$(cat "$run/rc" 2>/dev/null || true)"
case "$rc" in
    '' | *[!0-9]*)
        if [ -f "$run/harness-error" ]; then
            err "VM setup failed: $(cat "$run/harness-error")"
        else
            err "the VM stopped without reporting an exit code (qemu exit $qemu_rc)"
        fi
        show_kernel_log
        exit 125
        ;;
esac
if [ -n "${LFD_VCAN_TIMING_FILE:-}" ] || [ "$verbose" = 1 ]; then
    timing="$(cat "$run/timing" 2>/dev/null || true)
prep_s=$(echo "$t0 $t_start" | awk '{printf "%.3f", $1 - $2}')
wall_s=$wall_s"
    [ -n "${LFD_VCAN_TIMING_FILE:-}" ] && printf '%s\n' "$timing" >"$LFD_VCAN_TIMING_FILE"
    if [ "$verbose" = 1 ]; then
        err "timing: $(echo $timing)"
        [ -s "$run/kernel.log" ] && sed 's/^/  guest: /' "$run/kernel.log" >&2
    fi
fi
exit "$rc"
