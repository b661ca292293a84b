#!/usr/bin/env bash
# Regenerates the README's node catalogue (between its nodes:begin / nodes:end markers) from the registry:
# `moodflow nodes --markdown`. tests/engine/cli_test.sh checks that the README's copy is current.
# Usage: scripts/update-readme-nodes.sh [MOODFLOW]   (default: build/release/apps/moodflow)
set -euo pipefail
cd "$(dirname "$0")/.."
mf=${1:-build/release/apps/moodflow}
table=$("$mf" nodes --markdown)
python3 - "$table" <<'PY'
import re, sys
table = sys.argv[1]
text = open("README.md").read()
begin = re.search(r"^<!-- nodes:begin.*-->\n", text, re.M)
end = re.search(r"^<!-- nodes:end -->", text, re.M)
if not begin or not end or end.start() < begin.end():
    sys.exit("README.md: no <!-- nodes:begin ... --> / <!-- nodes:end --> markers")
open("README.md", "w").write(text[:begin.end()] + table + "\n" + text[end.start():])
PY
