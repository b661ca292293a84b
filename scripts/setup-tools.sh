#!/usr/bin/env bash
# Installs the project's npm tools (as the user, after scripts/install-deps.sh): the Khronos glTF validator and
# three.js (to load the exports as a web viewer does), pinned by
# tools/gltf-validator/package-lock.json. Needs node and npm (install-deps.sh installs Debian's where none is on the
# PATH). Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v npm > /dev/null; then
  echo "setup-tools.sh: npm not found: the glTF validator test will skip" >&2
  exit 0
fi
if [ ! -d tools/gltf-validator/node_modules/gltf-validator ] || [ ! -d tools/gltf-validator/node_modules/three ]; then
  # A machine whose npm cannot reach the registry still builds, runs the demo and the tests: the glTF checks skip.
  if ! npm ci --prefix tools/gltf-validator --no-audit --no-fund --loglevel=error; then
    echo "setup-tools.sh: npm could not install tools/gltf-validator: the glTF validator and three.js checks will skip" >&2
  fi
fi
