#!/usr/bin/env bash
# `moodflow train` end to end on CREMA-D 1001 (neutral/happy/angry) + two HDTF clips for head motion, from
# ../shared/data (skips, exit 77, without it): the bundle has every table, its files load in every node, and the
# happy clip replays through tracking → factoring → retargeting → blending and speech → pitch → head motion with
# one rig frame per video frame and one pose per 1/30 s. The training report has every section with its images
# (and, trained again without [[headmotion]], says the database is missing). A broken training file is an error
# naming file:line. A check that cannot run here (the read-only mount) is said, and the test then reports skipped
# (exit 77) instead of passing.
set -euo pipefail
mf=$1
root=$(cd "$(dirname "$0")/../.." && pwd)
data="$root/../shared/data"
if [ ! -d "$data/crema-d/actor1001" ] || [ ! -d "$data/hdtf" ]; then
  echo "skip: needs ../shared/data (CREMA-D 1001 and HDTF)"
  exit 77
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
skipped=()
"$mf" train "$root/tests/train/crema1001.toml" --out "$tmp/bundle" | tee "$tmp/train.log"
for table in face bilinear keyshapes headmotion; do
  grep -q "^\[$table\]" "$tmp/bundle/performer.toml" || { echo "FAIL: no [$table] in performer.toml"; exit 1; }
done
for f in face_shape.pca face_texture.pca bilinear.mat keyshapes.mat keymorphs.toml headmotion.mat keyshapes/happy_sheet.png; do
  [ -s "$tmp/bundle/$f" ] || { echo "FAIL: $f missing"; exit 1; }
done
# The training report: printed at the end, every section's heading in order, every image it references there and
# non-empty (PNGs with the PNG signature, SVGs well-formed XML with an <svg> root), and, with every step's data
# present, no section that says it has none.
check_report() {  # BUNDLE_DIR LOG EXPECTED_NOTES (the sections that must say they have no data, comma-separated ids)
  grep -qx "report: $1/report/index.html" "$2" || { cat "$2"; echo "FAIL: no 'report: $1/report/index.html' line"; exit 1; }
  /usr/bin/python3 - "$1/report/index.html" "$3" <<'PY'
import html.parser, os, sys, xml.dom.minidom
index, want_notes = sys.argv[1], set(filter(None, sys.argv[2].split(",")))
base = os.path.dirname(index)
class Page(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.sections, self.section, self.in_h2 = [], None, False
    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "h2":
            self.section = {"id": a.get("id"), "title": "", "images": [], "notes": 0}
            self.sections.append(self.section)
            self.in_h2 = True
        elif tag == "img" and self.section is not None:
            self.section["images"].append(a["src"])
        elif tag == "p" and a.get("class") == "note" and self.section is not None:
            self.section["notes"] += 1
    def handle_endtag(self, tag):
        if tag == "h2":
            self.in_h2 = False
    def handle_data(self, d):
        if self.in_h2:
            self.section["title"] += d
page = Page()
page.feed(open(index, encoding="utf-8").read())
titles = [s["title"] for s in page.sections]
want = ["1. Tracked landmarks on sample frames", "2. PCA variance", "3. Bilinear fit convergence",
        "4. Expression vectors of each clip", "5. Keyshape contact sheets", "6. Pitch contour with segments",
        "7. Head-motion database coverage"]
assert titles == want, titles
images = 0
for s in page.sections:
    if s["id"] in want_notes:
        assert s["notes"] > 0 and not s["images"], f"section {s['id']} should say it has no data: {s}"
        continue
    assert s["notes"] == 0, f"section {s['id']} says it has no data"
    assert s["images"], f"section {s['id']} has no image"
    for src in s["images"]:
        f = os.path.normpath(os.path.join(base, src))
        assert os.path.isfile(f) and os.path.getsize(f) > 0, f"{src}: missing or empty"
        if f.endswith(".svg"):
            root = xml.dom.minidom.parse(f).documentElement
            assert root.tagName == "svg", f"{src}: root <{root.tagName}>"
            assert root.getElementsByTagName("polyline") or root.getElementsByTagName("circle") or root.getElementsByTagName("rect"), f"{src}: no data"
        else:
            assert open(f, "rb").read(8) == b"\x89PNG\r\n\x1a\n", f"{src}: not a PNG"
        images += 1
print(f"report: {len(titles)} sections, {images} images checked" + (f", no data in {sorted(want_notes)} as expected" if want_notes else ""))
PY
}
check_report "$tmp/bundle" "$tmp/train.log" ""
[ -s "$tmp/bundle/report/landmarks_2_2.png" ] || { echo "FAIL: no landmark thumbnails of the third clip"; exit 1; }
# Without [[headmotion]]: the pitch section falls back to the first clip's audio; the coverage section says there is none.
# (stderr is no terminal here: no progress bar may reach the log.)
sed -e '/^\[\[headmotion\]\]/,$d' -e "s#\"\.\./\.\./\.\./shared/data#\"$data#" "$root/tests/train/crema1001.toml" > "$tmp/nohm.toml"
"$mf" train "$tmp/nohm.toml" --out "$tmp/nohm" > "$tmp/nohm.log" 2>&1 || { cat "$tmp/nohm.log"; echo "FAIL: train without head motion"; exit 1; }
check_report "$tmp/nohm" "$tmp/nohm.log" "coverage"
if grep -q $'\r' "$tmp/nohm.log"; then echo "FAIL: progress output without a terminal"; exit 1; fi
grep -q "training clip audio" "$tmp/nohm/report/index.html" || { echo "FAIL: the pitch section does not use the clip audio"; exit 1; }
# A report that cannot be written (its folder a read-only mount, where this machine lets the test make one): a warning
# naming the file, exit 0, the bundle complete.
mkdir -p "$tmp/ro/report" "$tmp/empty" "$tmp/probe"
if unshare -m mount --bind -o ro "$tmp/empty" "$tmp/probe" 2> /dev/null; then
  unshare -m bash -c 'mount --bind -o ro "$1" "$2/report" && exec "$3" train "$4" --out "$2"' _ "$tmp/empty" "$tmp/ro" "$mf" "$tmp/nohm.toml" \
    > "$tmp/ro.log" 2> "$tmp/ro.err" || { cat "$tmp/ro.log" "$tmp/ro.err"; echo "FAIL: an unwritable report failed the training"; exit 1; }
  grep -q "warning: the training report was not written: $tmp/ro/report/" "$tmp/ro.err" || { cat "$tmp/ro.err"; echo "FAIL: no warning naming the report file"; exit 1; }
  [ -s "$tmp/ro/performer.toml" ] && [ -s "$tmp/ro/keymorphs.toml" ] || { echo "FAIL: bundle incomplete"; exit 1; }
  echo "report: unwritable -> $(cat "$tmp/ro.err")"
else
  echo "SKIP: the unwritable-report check: no permission to make a read-only bind mount here (run as root)"
  skipped+=("the unwritable-report check (no read-only mount)")
fi
# The keymorphs training wrote are suggestions from the keyshapes' geometry, so `keymorphs check` (a linear map from
# that geometry fitted over all sets; exit 0 consistent, 3 disagreements listed, 1 the bundle does not load) must
# find them consistent: exit 0 only (measured: 0, every value within the 0.3 threshold). A 3 here would mean suggest
# and check disagree about the same geometry.
rc=0
"$mf" keymorphs check "$tmp/bundle" > "$tmp/check.txt" 2>&1 || rc=$?
echo "keymorphs check: exit $rc, $(head -1 "$tmp/check.txt")"
[ $rc -eq 0 ] || { cat "$tmp/check.txt"; echo "FAIL: keymorphs check exit $rc on the suggested keymorphs (want 0)"; exit 1; }
"$mf" run "$root/tests/train/replay_retarget.toml" --stats \
  --set "video.path=$data/crema-d/actor1001/video/1001_DFA_HAP_XX.flv" \
  --set "speech.path=$data/crema-d/actor1001/wav16k/1001_DFA_HAP_XX.wav" \
  --arg "performer=$tmp/bundle" --set "csv.path=$tmp/out.csv" > "$tmp/stats.txt" 2>&1 || { cat "$tmp/stats.txt"; echo "FAIL: replay"; exit 1; }
frames=$(ffprobe -v error -count_frames -select_streams v:0 -show_entries stream=nb_read_frames -of csv=p=0 "$data/crema-d/actor1001/video/1001_DFA_HAP_XX.flv")
rig=$(awk '$1 == "rig_sink" {print $3}' "$tmp/stats.txt")
poses=$(awk '$1 == "pose_sink" {print $3}' "$tmp/stats.txt")
echo "replay: $frames video frames -> $rig rig frames; $poses head poses"
[ "$rig" -eq "$frames" ] || { cat "$tmp/stats.txt"; echo "FAIL: $rig rig frames for $frames video frames"; exit 1; }
# One pose per 1/30 s of the speech: the count from the WAV's duration (ffprobe), within 2 (the pitch frames cover the
# audio less half a window at each end).
speech_s=$(ffprobe -v error -show_entries format=duration -of csv=p=0 "$data/crema-d/actor1001/wav16k/1001_DFA_HAP_XX.wav")
want_poses=$(awk -v d="$speech_s" 'BEGIN { printf "%d", d * 30 + 0.5 }')
echo "head poses: $poses for $speech_s s of speech ($want_poses at one per 1/30 s)"
[ "$poses" -ge $((want_poses - 2)) ] && [ "$poses" -le $((want_poses + 2)) ] || { echo "FAIL: $poses poses, expected $want_poses ± 2"; exit 1; }
# The CSV: a header and one row per video frame, every row as wide as the header, the named columns present,
# alpha on the simplex, rig values in [0, 1], no non-finite values.
/usr/bin/python3 - "$tmp/out.csv" "$frames" <<'PY'
import csv, math, sys
rows = list(csv.reader(open(sys.argv[1])))
header, body = rows[0], rows[1:]
assert len(body) == int(sys.argv[2]), f"{len(body)} rows for {sys.argv[2]} frames"
for c in ("frame", "timestamp", "success", "x_0", "y_67", "alpha_happy", "jawOpen", "mouthSmileLeft", "head_yaw_deg"):
    assert c in header, f"no column {c}"
for r in body:
    assert len(r) == len(header), f"row of {len(r)} fields, header {len(header)}"
    for v in r[4:]:
        if v and v not in ("neutral", "happy", "angry"):
            assert math.isfinite(float(v)), v
    a = [float(r[header.index("alpha_" + n)]) for n in ("neutral", "happy", "angry") if r[header.index("alpha_" + n)]]
    if a:
        assert abs(sum(a) - 1) < 1e-3 and min(a) >= -1e-6, a
    j = r[header.index("jawOpen")]
    if j:
        assert 0 <= float(j) <= 1, j
happy = sum(1 for r in body if r[header.index("expression")] == "happy")
print(f"csv: {len(body)} rows x {len(header)} columns; expression label 'happy' on {happy} rows")
PY
# A broken training file: an error naming file:line, exit 2.
printf 'reference = "neutral"\n[[clip]]\nexpression = "neutral"\n' > "$tmp/bad.toml"
set +e
"$mf" train "$tmp/bad.toml" --out "$tmp/b2" 2> "$tmp/err.txt"
rc=$?
set -e
[ $rc -eq 2 ] || { echo "FAIL: broken training file rc $rc"; exit 1; }
grep -q "bad.toml" "$tmp/err.txt" || { cat "$tmp/err.txt"; echo "FAIL: message does not name the file"; exit 1; }
if [ ${#skipped[@]} -gt 0 ]; then
  echo "train_test: every check that ran passed; not run here (so reported as skipped): ${skipped[*]}"
  exit 77
fi
echo "train_test: ok"
