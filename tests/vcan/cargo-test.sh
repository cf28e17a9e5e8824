#!/usr/bin/env bash
# tests/vcan/cargo-test.sh: build test binaries on the host, run them where
# vcan0/vcan1 exist.
#
# Usage: tests/vcan/cargo-test.sh [CARGO TEST ARGS...] [-- TEST BINARY ARGS...]
#   e.g. tests/vcan/cargo-test.sh -p lfd-system-tests -- --ignored --test-threads=1
#
# Compiling inside the VM would be very slow and would write the shared
# target/ behind the host's cargo locks, so this script runs
# `cargo test --no-run --message-format=json-render-diagnostics ARGS` on the
# host, then runs every test executable it built through run.sh: directly
# where the kernel has vcan, otherwise all of them in one VM boot. Each runs
# as `cargo test` would run it: in its package's directory, with
# CARGO_MANIFEST_DIR set, and the TEST BINARY ARGS. Their output is the usual
# libtest output ("test result: ok. N passed; ..." per binary).
#
# Exit code: 0 when every binary passed; 1 when one failed (all still run);
# 101 when the build failed; else run.sh's (124 timeout, 125 no VM).
#
# Environment: those of run.sh and vm.sh (LFD_VCAN_TIMEOUT, LFD_VCAN_OUT, ...).
# The list of binaries goes to $LFD_VCAN_OUT/cargo-test/.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"

if [ "${1:-}" = --inner ]; then
    # In the VM (or natively): run the listed binaries.
    list="$2"
    shift 2
    [ "${1:-}" = -- ] && shift
    failed=()
    n=0
    while IFS=$'\t' read -r dir exe; do
        n=$((n + 1))
        printf '     Running %s (vcan, %s)\n' "$exe" "${LFD_VCAN_MODE:-?}"
        if ! (cd "$dir" && CARGO_MANIFEST_DIR="$dir" "$exe" "$@"); then
            failed+=("$exe")
        fi
    done <"$list"
    if [ "${#failed[@]}" -gt 0 ]; then
        printf 'cargo-test.sh: %d of %d test binaries failed:\n' "${#failed[@]}" "$n"
        printf '  %s\n' "${failed[@]}"
        exit 1
    fi
    printf 'cargo-test.sh: all %d test binaries passed\n' "$n"
    exit 0
fi

cargo_args=()
while [ $# -gt 0 ] && [ "$1" != -- ]; do
    cargo_args+=("$1")
    shift
done
[ "${1:-}" = -- ] && shift

out="${LFD_VCAN_OUT:-$repo/target/vcan-out}"
mkdir -p "$out/cargo-test"
out="$(cd "$out" && pwd -P)"
export LFD_VCAN_OUT="$out"
list="$out/cargo-test/list.$$"
trap 'rm -f "$list" "$list.json"' EXIT

cd "$repo"
if ! cargo test --no-run --message-format=json-render-diagnostics "${cargo_args[@]}" >"$list.json"; then
    echo "cargo-test.sh: cargo test --no-run ${cargo_args[*]} failed" >&2
    exit 101
fi
# One line per test executable: package dir <TAB> executable. The profile
# object is flat, so a [^}]* match stays inside it.
grep '"reason":"compiler-artifact"' "$list.json" \
    | grep '"profile":{[^}]*"test":true' \
    | sed -n 's/.*"manifest_path":"\([^"]*\)\/Cargo.toml".*"executable":"\([^"]*\)".*/\1\t\2/p' \
    >"$list"
if [ ! -s "$list" ]; then
    echo "cargo-test.sh: cargo built no test executable for: ${cargo_args[*]}" >&2
    exit 1
fi
rc=0
"$here/run.sh" -- "$here/cargo-test.sh" --inner "$list" -- "$@" || rc=$?
exit "$rc"
