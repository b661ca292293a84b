#!/usr/bin/env bash
# The README's node catalogue (between its nodes:begin / nodes:end markers) is `moodflow nodes --markdown`.
#   scripts/update-readme-nodes.sh [MOODFLOW]           regenerates it
#   scripts/update-readme-nodes.sh --check [MOODFLOW]   exit 1, with the difference, when the README's copy is stale
#                                                       (tests/engine/cli_test.sh)
# MOODFLOW defaults to build/release/apps/moodflow.
set -euo pipefail
cd "$(dirname "$0")/.."
mode=write
if [ "${1:-}" = "--check" ]; then mode=check; shift; fi
mf=${1:-build/release/apps/moodflow}
table=$("$mf" nodes --markdown)
python3 - "$mode" "$table" <<'PY'
import difflib, re, sys
mode, table = sys.argv[1], sys.argv[2] + "\n"
text = open("README.md").read()
begin = re.search(r"^<!-- nodes:begin.*-->\n", text, re.M)
end = re.search(r"^<!-- nodes:end -->", text, re.M)
if not begin or not end or end.start() < begin.end():
    sys.exit("README.md: no <!-- nodes:begin ... --> / <!-- nodes:end --> markers")
current = text[begin.end():end.start()]
if mode == "write":
    open("README.md", "w").write(text[:begin.end()] + table + text[end.start():])
elif current != table:
    sys.stdout.writelines(list(difflib.unified_diff(current.splitlines(True), table.splitlines(True),
                                                    "README.md", "moodflow nodes --markdown"))[:40])
    sys.exit("the README's node catalogue is not `moodflow nodes --markdown`: run scripts/update-readme-nodes.sh")
PY
