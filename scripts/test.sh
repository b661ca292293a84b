#!/usr/bin/env bash
# Sets up a fresh machine (system packages, as root) and runs the whole test suite: build (release
# preset) then CTest. Tests that need ../shared/data skip with a message where it is absent.
# Usage: scripts/test.sh [--preset release|debug|asan|tsan]
set -euo pipefail
cd "$(dirname "$0")/.."
preset=release
if [ "${1:-}" = "--preset" ]; then preset=$2; fi
bash scripts/install-deps.sh
bash scripts/setup-tools.sh
jobs=$(nproc)
cmake --preset "$preset" -DMOODFLOW_BUILD_TESTS=ON
cmake --build --preset "$preset" -j "$jobs"
# Every engine-free model library configured, built and tested on its own (no engine, no nodes).
if [ "$preset" = release ]; then bash scripts/model-libs.sh; fi
ctest --preset "$preset" -j "$jobs"
