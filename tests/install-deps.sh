#!/usr/bin/env bash
# tests/install-deps.sh: installs what the test suite needs on a fresh Debian
# 12 machine (as root), and does nothing when it is all there: the VM pieces
# for the vcan suite (tests/vcan/setup.sh: qemu, busybox, can-utils, a Debian
# kernel unpacked into a cache, never installed) and the Python clients the
# interop tests read our files with (pip, pinned below).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

"$repo/tests/vcan/setup.sh"

# Python clients no one here wrote, used by the interop tests (lz4: the
# mcap writer's lz4 chunks, for the lz4 conformance test of lfd-log;
# pandas: LeRobot's tasks table is read as pandas reads it; lerobot-doctor:
# the LeRobot dataset validator, no torch; pyspark: Spark in local mode reads
# the fleet datasets, about 100 s and 490 MB to install, runs on the
# machine's Java 17).
py_pkgs=(mcap==1.6.0 lz4 pyarrow polars duckdb numpy scikit-learn pandas lerobot-doctor==0.2.0 pyspark)
missing=0
python3 - <<'PY' || missing=1
import importlib.util, sys
mods = ["mcap", "lz4", "pyarrow", "polars", "duckdb", "numpy", "sklearn", "pandas",
        "lerobot_doctor", "pyspark"]
sys.exit(0 if all(importlib.util.find_spec(m) for m in mods) else 1)
PY
if [ "$missing" = 1 ]; then
    python3 -m pip install --quiet --disable-pip-version-check "${py_pkgs[@]}"
fi
echo "install-deps: python interop clients present"

# --- lfd-review: browser tests (crates/lfd-review/tests/browser.rs, benches/frame_time.rs) ---
# Debian's headless Chromium and its WebDriver (chromedriver); the tests drive
# it with their own std-only WebDriver client, so nothing else is needed (no
# npm, no pip, no browser download). With LFD_REQUIRE_BROWSER=1 (.ci/run) a
# missing browser fails those tests instead of skipping them.
if [ ! -x /usr/bin/chromium ] || [ ! -x /usr/bin/chromedriver ]; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
        chromium chromium-driver
fi
echo "install-deps: chromium $(/usr/bin/chromium --version 2>/dev/null | awk '{print $2}'), chromedriver present"
# --- end lfd-review ---

# --- lfd-log: Foxglove's own JSON Schemas (tests that validate the /foxglove/* channels) ---
# npm's @foxglove/schemas, pinned, unpacked into target/foxglove-schemas/ (never
# into the repo); each schema of its `jsonschema` module is written out as
# NAME.json for the Rust tests (lfd_testkit::foxglove). With
# LFD_REQUIRE_BROWSER=1 or LFD_REQUIRE_PYTHON_INTEROP=1 (.ci/run) missing
# schemas fail those tests instead of skipping them.
foxglove_version=2.1.0
foxglove_dir="$repo/target/foxglove-schemas/$foxglove_version"
if [ ! -f "$foxglove_dir/PoseInFrame.json" ]; then
    rm -rf "$foxglove_dir.tmp"
    mkdir -p "$foxglove_dir.tmp"
    (cd "$foxglove_dir.tmp" && npm pack --silent "@foxglove/schemas@$foxglove_version" >/dev/null \
        && tar xzf "foxglove-schemas-$foxglove_version.tgz" \
        && node -e '
            const fs = require("fs");
            const s = require("./package/dist/jsonschema/index.js");
            for (const [name, schema] of Object.entries(s)) {
                fs.writeFileSync(name + ".json", JSON.stringify(schema, null, 1) + "\n");
            }')
    rm -rf "$foxglove_dir"
    mv "$foxglove_dir.tmp" "$foxglove_dir"
fi
echo "install-deps: @foxglove/schemas $foxglove_version JSON Schemas in $foxglove_dir"
# --- end lfd-log ---
