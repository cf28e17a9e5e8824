#!/usr/bin/env bash
# tests/fuzz.sh: builds the fuzz targets (fuzz/, its own workspace) with the
# stable toolchain and runs each for a bounded time on its corpus. No
# nightly, no cargo-fuzz: the targets are plain libfuzzer-sys binaries
# (libfuzzer-sys compiles libFuzzer with the C++ compiler) built with the
# coverage instrumentation flags cargo-fuzz would pass; see fuzz/README.md.
#
# A crash (panic, abort, timeout, out-of-memory) fails the run: the script
# prints the input's path under fuzz/artifacts/<target>/ and the end of the
# fuzzer's log. Inputs that reach new coverage land in
# fuzz/corpus/<target>/found-<sha1>; a developer commits them (in CI they
# are left in the clone). Nothing is minimized unless LFD_FUZZ_MERGE=1.
#
# Usage: tests/fuzz.sh [TARGET...]      (default: every target)
# Environment:
#   LFD_FUZZ_SECONDS=N   seconds per target (default 20); 0 only replays the corpus
#   LFD_FUZZ_TIMEOUT_S=N one input running longer is a crash (default 10)
#   LFD_FUZZ_RSS_MB=N    memory above this is a crash (default 2048)
#   LFD_FUZZ_MERGE=1     instead of fuzzing, minimize each corpus (before a
#                        developer commits new finds): keep every file not
#                        named found-* (seed-*, regress-*) and the fewest
#                        found-* files reaching the same code edges
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo/fuzz"
mkdir -p artifacts

seconds="${LFD_FUZZ_SECONDS:-20}"
timeout_s="${LFD_FUZZ_TIMEOUT_S:-10}"
rss_mb="${LFD_FUZZ_RSS_MB:-2048}"
all=(rmp_decode candump_line mcap_read mcap_recover annotation operator_set track_file bundle review_request)
if [ $# -gt 0 ]; then targets=("$@"); else targets=("${all[@]}"); fi

# Coverage for libFuzzer (SanitizerCoverage: 8-bit counters, PC table,
# comparison tracing), `cfg(fuzzing)`, and debug assertions and overflow
# checks so that an arithmetic overflow is a crash too. No sanitizer: they
# need nightly (-Zsanitizer), and safe Rust needs no AddressSanitizer to
# catch out-of-bounds access. An explicit --target keeps these flags off
# build scripts and proc macros.
host="$(rustc -vV | sed -n 's/^host: //p')"
if ! command -v "${CXX:-c++}" > /dev/null; then
    echo "tests/fuzz.sh: no C++ compiler (${CXX:-c++}); libfuzzer-sys builds libFuzzer with it (apt-get install g++)" >&2
    exit 1
fi
export RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
-Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
-Cllvm-args=-sanitizer-coverage-trace-compares --cfg fuzzing -Cdebug-assertions -Coverflow-checks"
printf '\n==> fuzz: build %d targets (release, %s)\n' "${#targets[@]}" "$host"
cargo build --quiet --release --target "$host" \
    $(printf -- '--bin %s ' "${targets[@]}")
bin="${CARGO_TARGET_DIR:-target}/$host/release"

if [ "${LFD_FUZZ_MERGE:-0}" = 1 ]; then
    for t in "${targets[@]}"; do
        corpus="corpus/$t"
        merged="$(mktemp -d "artifacts/merge-$t.XXXXXX")"
        find "$corpus" -maxdepth 1 -type f ! -name 'found-*' -exec cp {} "$merged/" \;
        before=$(find "$corpus" -type f | wc -l)
        "$bin/$t" -merge=1 -use_counters=0 -timeout="$timeout_s" -rss_limit_mb="$rss_mb" \
            "$merged" "$corpus" > "artifacts/merge-$t.log" 2>&1 ||
            { echo "merge of $t failed: fuzz/artifacts/merge-$t.log"; exit 1; }
        find "$corpus" -maxdepth 1 -type f -name 'found-*' -delete
        find "$merged" -maxdepth 1 -type f -regextype posix-extended -regex '.*/[0-9a-f]{40}' |
            while read -r f; do mv "$f" "$corpus/found-$(basename "$f")"; done
        rm -r "$merged"
        printf '%-15s corpus %d -> %d\n' "$t" "$before" "$(find "$corpus" -type f | wc -l)"
    done
    exit 0
fi

if [ "$seconds" = 0 ]; then mode=(-runs=0); else mode=(-max_total_time="$seconds"); fi
failed=()
for t in "${targets[@]}"; do
    corpus="corpus/$t"
    artifacts="artifacts/$t"
    mkdir -p "$corpus" "$artifacts"
    log="$artifacts/fuzz.log"
    before=$(find "$corpus" -type f | wc -l)
    status=0
    RUST_BACKTRACE=1 "$bin/$t" "${mode[@]}" -timeout="$timeout_s" -rss_limit_mb="$rss_mb" \
        -print_final_stats=1 -artifact_prefix="$artifacts/" "$corpus" > "$log" 2>&1 || status=$?
    # libFuzzer names new inputs by their SHA-1; the corpus's convention is found-<sha1>.
    find "$corpus" -maxdepth 1 -type f -regextype posix-extended -regex '.*/[0-9a-f]{40}' |
        while read -r f; do mv -f "$f" "$corpus/found-$(basename "$f")"; done
    after=$(find "$corpus" -type f | wc -l)
    stat() { sed -n "s/^stat::$1: *//p" "$log" | tail -n 1; }
    printf '%-15s %8s execs %7s/s  corpus %d -> %d  peak %s MB' "$t" \
        "$(stat number_of_executed_units)" "$(stat average_exec_per_sec)" \
        "$before" "$after" "$(stat peak_rss_mb)"
    if [ "$status" = 0 ]; then
        printf '\n'
    else
        printf '  FAILED (exit %d)\n' "$status"
        crash=$(sed -n 's/.*Test unit written to \(.*\)$/\1/p' "$log" | tail -n 1)
        printf '    crashing input: %s\n' "${crash:-<none written; see $log>}"
        printf '    reproduce: RUST_BACKTRACE=1 fuzz/%s/%s %s\n' "$bin" "$t" "${crash:+fuzz/$crash}"
        grep -v '^#\|^INFO:\|^WARNING: Failed to find' "$log" | tail -n 40 | sed 's/^/    | /'
        failed+=("$t")
    fi
done

if [ ${#failed[@]} -gt 0 ]; then
    printf '==> fuzz: %d target(s) crashed: %s\n' "${#failed[@]}" "${failed[*]}"
    exit 1
fi
printf '==> fuzz: no crash in %d target(s)\n' "${#targets[@]}"
