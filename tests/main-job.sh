#!/usr/bin/env bash
# tests/main-job.sh: the main job until the offline pipeline lands: a
# simulated drive on real SocketCAN. The simulated RMP (lfd-rmp-sim) sends
# 100 Hz status on vcan0, scripted teleop (lfd-teleop) drives it for about
# 12 s, the recorder (lfd-record) writes a real MCAP log, and `lfd log info`
# describes it. Runs natively where the kernel has vcan, else in the vcan VM
# (tests/vcan/run.sh), installing what that needs.
#
# Output: target/vcan-out/main-job/drive.mcap (+ the simulator's truth file),
# printed at the end.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"

# The vcan VM has a /tmp of its own: a checkout under the host's /tmp must be
# shared into it explicitly (tests/vcan/vm.sh).
case "$repo/" in
    /tmp/*) export LFD_VCAN_RW="${LFD_VCAN_RW:+$LFD_VCAN_RW:}$repo" ;;
esac

if [ "${1:-}" != --inner ]; then
    cargo build --release -p lfd-robot -p lfd-rmp-sim -p lfd-cli --bins
    out="${LFD_VCAN_OUT:-$repo/target/vcan-out}/main-job"
    rm -rf "$out"
    mkdir -p "$out"
    LFD_MAIN_OUT="$out" tests/vcan/run.sh -- "$repo/tests/main-job.sh" --inner
    echo
    echo "log:   $out/drive.mcap"
    echo "truth: $out/truth.json (the simulator's own account)"
    echo "inspect it with: target/release/lfd log info $out/drive.mcap"
    exit 0
fi

# Inside: vcan0 exists here.
bin="$repo/target/release"
out="$LFD_MAIN_OUT"
"$bin/lfd-record" --iface vcan0 --out "$out/drive.mcap" --kind demonstration \
    --task positioning --teacher demo-script --goal 2.0,0.5,0 --quiet \
    --summary-out "$out/record.json" &
rec=$!
while [ ! -e "$out/drive.mcap.partial" ]; do
    kill -0 "$rec" 2>/dev/null || { echo "main-job: recorder failed to start" >&2; exit 1; }
    sleep 0.1
done
"$bin/lfd-rmp-sim" --iface vcan0 --seed 1 --truth-out "$out/truth.json" &
sim=$!
sleep 0.5
"$bin/lfd-teleop" --iface vcan0 --script "$repo/crates/lfd-robot/scripts/demo-drive.txt"
sleep 0.5
kill -TERM "$sim"; wait "$sim"
sleep 0.3
kill -TERM "$rec"; wait "$rec"
"$bin/lfd" log info "$out/drive.mcap"
