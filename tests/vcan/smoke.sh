#!/usr/bin/env bash
# tests/vcan/smoke.sh: prove the vcan harness end to end, and measure it.
#
# Usage: tests/vcan/smoke.sh
#
# Runs itself (with --inner) through run.sh, so natively where the host has
# vcan and in the VM otherwise. Inside:
#   1. check: candump -L on vcan0 in the background, `cangen vcan0 -g 1 -n 1000
#      -I 123 -L 8 -D i`; passes only when all 1000 frames arrived, each once,
#      with the incrementing payload in order;
#   2. measure (no pass/fail): `cangen vcan0 -g 0 -n $LFD_VCAN_SMOKE_FAST_N`
#      with `candump -d -L` receiving: frames/s sent, frames received, loss,
#      candump's SO_RXQ_OVFL drop count and the kernel's backlog drops
#      (/proc/net/softnet_stat; a sentinel frame after the burst makes
#      candump see the final drop count), once with candump's default receive buffer
#      and once with -r $LFD_VCAN_SMOKE_RCVBUF.
# On the host it also measures the time from launch to the command's first
# output line (the VM's boot-to-command time) and the whole run's wall time.
# Exit code 0 only when check 1 passed (and the harness worked).
#
# Environment:
#   LFD_VCAN_SMOKE_FAST_N   frames for the measurement (default 50000)
#   LFD_VCAN_SMOKE_RCVBUF   receive buffer for the second run (default 4194304)
#   LFD_VCAN_OUT            where the dump files go (default target/vcan-out;
#                           this script uses its smoke/ subdirectory)
#   and those of run.sh / vm.sh (LFD_VCAN_RUN=vm forces the VM, ...).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"

now_s() { date +%s.%N; }
elapsed() { echo "$1 $2" | awk '{ printf "%.3f", $2 - $1 }'; }
say() { printf 'smoke: %s\n' "$*"; }

# Wait until the candump writing to $1 is ready: send probe frames (ID 7FF)
# until one shows up in its output.
wait_listening() {
    local _
    for _ in $(seq 1 200); do
        cansend vcan0 7FF#
        sleep 0.05
        grep ' 7FF#' "$1" >/dev/null 2>&1 && return 0
    done
    say "candump never saw the probe frames"
    return 1
}

stop_candump() {
    kill -INT "$1" 2>/dev/null || true
    wait "$1" 2>/dev/null || true
}

softnet_drops() {
    # Second column of each CPU's line: packets dropped because the backlog
    # queue was full (hex).
    local sum=0 v
    for v in $(awk '{ print $2 }' /proc/net/softnet_stat); do sum=$((sum + 16#$v)); done
    echo "$sum"
}

inner() {
    local dir="$1" work="${TMPDIR:-/tmp}/lfd-vcan-smoke.$$"
    mkdir -p "$dir" "$work"
    say "started in mode ${LFD_VCAN_MODE:-?}"

    # --- 1: 1000 frames at 1 ms, none lost ---------------------------------
    local log="$dir/check.log"
    : >"$log"
    candump -L vcan0 >"$log" &
    local cd_pid=$!
    wait_listening "$log"
    local t0 t1
    t0="$(now_s)"
    cangen vcan0 -g 1 -n 1000 -I 123 -L 8 -D i
    t1="$(now_s)"
    sleep 0.5
    stop_candump "$cd_pid"
    local got uniq order
    # -D i: the payload is a little-endian counter; in order means each
    # frame's first byte is the previous one's plus 1 (mod 256).
    got="$(grep -c ' vcan0 123#' "$log" || true)"
    uniq="$(grep ' vcan0 123#' "$log" | cut -d' ' -f3 | sort -u | wc -l)"
    order=yes
    local prev=-1 hex v
    while IFS= read -r hex; do
        v=$((16#$hex))
        if [ "$prev" -ge 0 ] && [ "$v" != $(((prev + 1) % 256)) ]; then order=no; fi
        prev=$v
    done < <(grep ' vcan0 123#' "$log" | cut -d'#' -f2 | cut -c1-2)
    say "check: sent 1000 frames with a 1 ms gap in $(elapsed "$t0" "$t1") s; candump received $got ($uniq distinct), in order: $order"
    local check_ok=0
    [ "$got" = 1000 ] && [ "$uniq" = 1000 ] && [ "$order" = yes ] && check_ok=1

    # --- 2: as fast as cangen can ----------------------------------------------
    local n="${LFD_VCAN_SMOKE_FAST_N:-50000}" rcvbuf
    for rcvbuf in default "${LFD_VCAN_SMOKE_RCVBUF:-4194304}"; do
        local fast="$work/fast.log" args=(-d -L)
        [ "$rcvbuf" = default ] || args+=(-r "$rcvbuf")
        : >"$fast"
        candump "${args[@]}" vcan0 >"$fast" &
        cd_pid=$!
        wait_listening "$fast"
        local sd0 sd1 send_rc=0
        sd0="$(softnet_drops)"
        t0="$(now_s)"
        cangen vcan0 -g 0 -n "$n" -I 124 -L 8 -D i || send_rc=$?
        t1="$(now_s)"
        # SO_RXQ_OVFL reaches candump only with a frame received after the
        # drops: a sentinel frame brings the final count.
        sleep 0.5
        cansend vcan0 7FE#
        sleep 0.5
        stop_candump "$cd_pid"
        sd1="$(softnet_drops)"
        got="$(grep -c ' vcan0 124#' "$fast" || true)"
        local drops
        drops="$(sed -n 's/.*total drops \([0-9]*\)).*/\1/p' "$fast" | tail -n 1)"
        local secs rate
        secs="$(elapsed "$t0" "$t1")"
        rate="$(echo "$n $secs" | awk '{ printf "%d", ($2 > 0) ? $1 / $2 : 0 }')"
        say "fast (candump rcvbuf $rcvbuf): cangen -g 0 sent $n frames in $secs s = $rate frames/s (exit $send_rc); candump received $got, lost $((n - got)); candump SO_RXQ_OVFL drops: ${drops:-0}; kernel backlog drops: $((sd1 - sd0))"
    done
    rm -rf "$work"

    if [ "$check_ok" = 1 ]; then
        say "PASS: all 1000 frames arrived"
        return 0
    fi
    say "FAIL: expected 1000 frames 123# in order, got $got"
    return 1
}

if [ "${1:-}" = --inner ]; then
    inner "$2"
    exit $?
fi

out="${LFD_VCAN_OUT:-$repo/target/vcan-out}"
mkdir -p "$out/smoke"
out="$(cd "$out" && pwd -P)"
export LFD_VCAN_OUT="$out"
stamp="$(mktemp)"
trap 'rm -f "$stamp"' EXIT
t_launch="$(now_s)"
set +e
"$here/run.sh" --timeout "${LFD_VCAN_TIMEOUT:-300}" -- "$here/smoke.sh" --inner "$out/smoke" \
    | while IFS= read -r line; do
        [ -s "$stamp" ] || now_s >"$stamp"
        printf '%s\n' "$line"
    done
rc="${PIPESTATUS[0]}"
set -e
t_end="$(now_s)"
if [ -s "$stamp" ]; then
    say "launch to first output line: $(elapsed "$t_launch" "$(cat "$stamp")") s; whole run: $(elapsed "$t_launch" "$t_end") s"
fi
exit "$rc"
