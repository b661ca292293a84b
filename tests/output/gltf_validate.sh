#!/usr/bin/env bash
# The glTF exports checked by the Khronos glTF validator (npm gltf-validator, installed in tools/gltf-validator by
# scripts/setup-tools.sh): the unit tests' exports — the reference head with an animation, and an animation written
# onto a user's character — which must also load and play in three.js. Skips (77) where node or the validator
# is not installed.
set -euo pipefail
mf=$1
v=tools/gltf-validator
if ! command -v node > /dev/null || [ ! -d "$v/node_modules/gltf-validator" ] || [ ! -d "$v/node_modules/three" ]; then
  echo "SKIP: the glTF validator is not installed (bash scripts/setup-tools.sh)"
  exit 77
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# The unit tests' exports (the reference head with an animation, and one written onto a user's character) kept.
MOODFLOW_EXPORT_DIR="$tmp" "$(dirname "$mf")/../tests/output/output_tests" --gtest_filter='GltfExport.*' > "$tmp/unit.log" 2>&1 || { cat "$tmp/unit.log"; exit 1; }
files=("$tmp"/*.glb)
[ ${#files[@]} -ge 2 ] || { echo "expected the unit tests' .glb files in $tmp"; exit 1; }
node "$v/validate.mjs" --strict "${files[@]}"
# And they load and play in three.js (GLTFLoader + AnimationMixer), as a web viewer would.
node "$v/load_three.mjs" "${files[@]}"
