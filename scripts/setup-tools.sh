#!/usr/bin/env bash
# Installs the project's npm packages (as the user, after scripts/install-deps.sh), pinned by their package-lock.json:
#  - tools/gltf-validator: the Khronos glTF validator and three.js (to load the exports as a web viewer does);
#  - web/: what `moodflow view` and web_monitor serve to the browser (three.js, @pixiv/three-vrm; served from the
#    project, nothing fetched at run time) and puppeteer-core, which drives Debian's Chromium in their tests (it
#    downloads no browser).
# Needs node and npm (install-deps.sh installs Debian's where none is on the PATH). Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v npm > /dev/null; then
  echo "setup-tools.sh: npm not found: the glTF validator and browser checks will skip, and moodflow view / web_monitor have no page" >&2
  exit 0
fi
if [ ! -d tools/gltf-validator/node_modules/gltf-validator ] || [ ! -d tools/gltf-validator/node_modules/three ]; then
  # A machine whose npm cannot reach the registry still builds, runs the demo and the tests: the glTF checks skip.
  if ! npm ci --prefix tools/gltf-validator --no-audit --no-fund --loglevel=error; then
    echo "setup-tools.sh: npm could not install tools/gltf-validator: the glTF validator and three.js checks will skip" >&2
  fi
fi
if [ ! -d web/node_modules/three ] || [ ! -d web/node_modules/@pixiv/three-vrm ] || [ ! -d web/node_modules/puppeteer-core ]; then
  if ! PUPPETEER_SKIP_DOWNLOAD=1 npm ci --prefix web --no-audit --no-fund --loglevel=error; then
    echo "setup-tools.sh: npm could not install web/: moodflow view and web_monitor have no page, their browser checks skip" >&2
  fi
fi
