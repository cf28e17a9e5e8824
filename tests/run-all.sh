#!/usr/bin/env bash
# tests/run-all.sh: the project's one test command. Everything CI runs, in
# order: install what the tests need (idempotent), formatting, lints, the unit and
# workspace tests, every fuzz target for a bounded time (tests/fuzz.sh), then
# the vcan suite on real SocketCAN (natively where the kernel has vcan, else
# in the suite's VM; see tests/vcan/).
#
# Usage: tests/run-all.sh            (from anywhere in the repository)
# Environment:
#   LFD_SKIP_INSTALL=1   do not apt-get/pip install (you have everything)
#   LFD_SKIP_VCAN=1      skip the vcan suite (says so loudly)
#   LFD_FUZZ_SECONDS=N   seconds per fuzz target (default 20; 0 replays the corpus)
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"

# The vcan VM has a /tmp of its own: a checkout under the host's /tmp must be
# shared into it explicitly (tests/vcan/vm.sh).
case "$repo/" in
    /tmp/*) export LFD_VCAN_RW="${LFD_VCAN_RW:+$LFD_VCAN_RW:}$repo" ;;
esac

step() { printf '\n==> %s\n' "$*"; }

if [ "${LFD_SKIP_INSTALL:-0}" != 1 ]; then
    step "install test dependencies"
    tests/install-deps.sh
fi

# Incremental caches double the debug tree and a CI checkout builds once.
if [ -n "${CI:-}" ]; then export CARGO_INCREMENTAL=0; fi

step "format"
cargo fmt --all -- --check

step "lints (clippy, every target, warnings are errors)"
cargo clippy --workspace --all-targets -- -D warnings

step "build (debug, every binary: the workspace tests spawn them)"
cargo build --workspace --bins

step "unit, property, corpus and workspace tests"
cargo test --workspace --no-fail-fast
tests/fuzz.sh   # every fuzz target, LFD_FUZZ_SECONDS (20) each, stable toolchain

if [ "${LFD_SKIP_VCAN:-0}" = 1 ]; then
    step "vcan suite SKIPPED (LFD_SKIP_VCAN=1)"
    exit 0
fi

step "vcan suite (release binaries on vcan0/vcan1)"
cargo build --release --workspace --bins
LFD_BIN_DIR="$repo/target/release" \
    tests/vcan/cargo-test.sh --release -p lfd-system-tests --tests \
    -- --ignored --test-threads=1 --nocapture
