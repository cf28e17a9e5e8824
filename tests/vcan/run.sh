#!/usr/bin/env bash
# tests/vcan/run.sh: run a command where vcan0 and vcan1 exist.
#
# Usage: tests/vcan/run.sh [--timeout SECS] [--] CMD [ARGS...]
#
# Where the host kernel has vcan (a robot, a developer laptop: /sys/module/vcan
# exists, or `ip link add ... type vcan` works), creates vcan0 and vcan1 if
# they are missing (txqueuelen $LFD_VCAN_TXQUEUELEN, up; this needs root or
# CAP_NET_ADMIN, unless they exist already) and runs CMD directly with
# LFD_VCAN_MODE=native. Otherwise runs CMD through vm.sh (LFD_VCAN_MODE=vm in
# the guest), first calling setup.sh when the VM's pieces are missing. Tests
# can read LFD_VCAN_MODE to choose honest timing tolerances: the VM is several
# times slower.
#
# Exit code: CMD's; 124 on timeout; 125 when no vcan could be had; 2 on a usage
# error.
#
# Environment:
#   LFD_VCAN_RUN       auto (default), native (fail if the host has no vcan) or
#                      vm (use the VM even where vcan is native)
#   LFD_VCAN_TIMEOUT   hard timeout in seconds (default 900; --timeout overrides)
#   LFD_VCAN_TXQUEUELEN  txqueuelen for interfaces this script creates (default 1000)
#   and every variable of vm.sh (LFD_VCAN_OUT, LFD_VCAN_RW, ...) for the VM.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
mode="${LFD_VCAN_RUN:-auto}"
timeout_s="${LFD_VCAN_TIMEOUT:-900}"
txq="${LFD_VCAN_TXQUEUELEN:-1000}"

err() { printf 'run.sh: %s\n' "$*" >&2; }
usage() {
    err "usage: run.sh [--timeout SECS] [--] CMD [ARGS...]"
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

# Is vcan native here? An existing vcan0, the loaded module, or a probe
# interface that can be created (which also loads the module, as root).
host_has_vcan() {
    ip -d link show dev vcan0 2>/dev/null | grep vcan >/dev/null && return 0
    [ -d /sys/module/vcan ] && return 0
    if ip link add dev lfdvcanprobe type vcan 2>/dev/null; then
        ip link del dev lfdvcanprobe 2>/dev/null || true
        return 0
    fi
    return 1
}

run_native() {
    local i
    for i in vcan0 vcan1; do
        if ! ip link show dev "$i" >/dev/null 2>&1; then
            ip link add dev "$i" type vcan \
                || { err "cannot create $i (needs root or CAP_NET_ADMIN)"; exit 125; }
            ip link set dev "$i" txqueuelen "$txq" || true
        fi
        if ! ip link show dev "$i" | grep '[<,]UP[,>]' >/dev/null; then
            ip link set up dev "$i" || { err "cannot bring $i up"; exit 125; }
        fi
    done
    local rc=0
    LFD_VCAN_MODE=native timeout --kill-after=5 "$timeout_s" "$@" || rc=$?
    if [ "$rc" = 124 ]; then
        err "timeout: '$*' did not finish within ${timeout_s} s; killed"
    fi
    exit "$rc"
}

run_vm() {
    local cache="${LFD_VCAN_CACHE:-$here/.cache}"
    if ! command -v qemu-system-x86_64 >/dev/null || [ ! -x /bin/busybox ] \
        || [ ! -f "$cache/kernel/current" ]; then
        "$here/setup.sh" >&2 || { err "setup.sh failed: no VM for vcan"; exit 125; }
    fi
    exec "$here/vm.sh" --timeout "$timeout_s" -- "$@"
}

case "$mode" in
    native)
        host_has_vcan || { err "LFD_VCAN_RUN=native but this kernel has no vcan"; exit 125; }
        run_native "$@"
        ;;
    vm) run_vm "$@" ;;
    auto)
        if host_has_vcan; then run_native "$@"; else run_vm "$@"; fi
        ;;
    *) err "LFD_VCAN_RUN must be auto, native or vm, got '$mode'"; exit 2 ;;
esac
