#!/usr/bin/env bash
# The moodflow command line: exit codes (0 ok, 1 runtime error, 2 invalid graph/usage, 130 interrupted),
# messages naming file:line:col, --set, the node catalogue, dot output, SIGINT draining.
set -u
mf=$1
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fails=0; passes=0
check() {  # check NAME EXPECTED_RC ACTUAL_RC [OUTPUT PATTERN]
  local name=$1 want=$2 got=$3
  if [ "$want" != "$got" ]; then echo "FAIL $name: exit $got, expected $want"; fails=$((fails+1)); return; fi
  if [ $# -ge 5 ] && ! grep -qF -- "$5" <<<"$4"; then
    echo "FAIL $name: output lacks: $5"; echo "$4" | head -20; fails=$((fails+1)); return
  fi
  passes=$((passes+1))
}

cat > "$tmp/ok.toml" <<'G'
[[node]]
id = "src"
type = "synthetic_source"
count = 50
[[node]]
id = "sink"
type = "latency_sink"
csv = "OUT"
in = { in = "src.out" }
G
sed -i "s|OUT|$tmp/lat.csv|" "$tmp/ok.toml"

out=$("$mf" run "$tmp/ok.toml" --stats 2>&1); check run_ok 0 $? "$out" "node 'sink' (latency_sink): 50 packets"
check run_stats 0 0 "$out" "compute p50/p99/max us"
rows=$(($(wc -l < "$tmp/lat.csv") - 1)); check latency_csv_rows 50 "$rows"

out=$("$mf" run "$tmp/ok.toml" --set src.count=7 --trace "$tmp/t.json" 2>&1); check run_set 0 $? "$out" "7 packets"
python3 -c "import json,sys; j=json.load(open('$tmp/t.json')); sys.exit(0 if any(e.get('ph')=='X' for e in j['traceEvents']) else 1)"
check trace_json 0 $?

# --set id.type= swaps a node (a camera for a recording): the file's parameters the new type lacks are dropped with a
# warning naming them; --set parameters are still checked against the new type.
out=$("$mf" run "$tmp/ok.toml" --set src.type=busy 2>&1); check set_type_needs_inputs 2 $? "$out" "busy"
cat > "$tmp/swap.toml" <<'G'
[[node]]
id = "src"
type = "synthetic_source"
count = 20
rate = 1000
[[node]]
id = "pass"
type = "busy"
cost_us = 10.0
in = { in = "src.out" }
[[node]]
id = "sink"
type = "latency_sink"
in = { in = "pass.out" }
G
out=$("$mf" run "$tmp/swap.toml" --set pass.type=passthrough 2>&1); check set_type_swap 0 $? "$out" "node 'sink' (latency_sink): 20 packets"
check set_type_swap_warns 0 0 "$out" "node 'pass' is a passthrough now: the file's parameters cost_us do not apply to it and are dropped"
out=$("$mf" run "$tmp/swap.toml" --set pass.type=passthrough --set pass.nosuch=1 2>&1); check set_type_checks_set_params 2 $? "$out" \
  "node 'pass' (passthrough) has no parameter 'nosuch'"
out=$("$mf" run "$tmp/swap.toml" --set pass.type=nosuch_type 2>&1); check set_type_unknown 2 $? "$out" "unknown node type 'nosuch_type'"

out=$("$mf" run "$tmp/ok.toml" --set src.count=x 2>&1); check set_bad_type 2 $? "$out" \
  "--set src.count=x: error: parameter 'count' of node 'src' expects an integer, got a string (\"x\")"
out=$("$mf" run "$tmp/ok.toml" --set nosuch 2>&1); check set_syntax 2 $? "$out" "expected node_id.param=value"

printf '[[node]]\nid = "src"\ntype = "synthetic_sorce"\n' > "$tmp/bad.toml"
out=$("$mf" validate "$tmp/bad.toml" 2>&1); check validate_bad 2 $? "$out" \
  "$tmp/bad.toml:3:8: error: unknown node type 'synthetic_sorce' (did you mean 'synthetic_source'?)"
out=$("$mf" validate "$tmp/ok.toml" 2>&1); check validate_ok 0 $? "$out" "ok (2 nodes, 1 connections, mode replay)"
out=$("$mf" validate "$tmp/missing.toml" 2>&1); check validate_missing 2 $? "$out" "missing.toml: error: no such graph file"

out=$("$mf" nodes 2>&1); check nodes_list 0 $? "$out" "synthetic_source"
out=$("$mf" nodes busy 2>&1); check nodes_describe 0 $? "$out" "cost_us          float        default 1000"
out=$("$mf" nodes bussy 2>&1); check nodes_unknown 2 $? "$out" "did you mean 'busy'?"
out=$("$mf" dot "$tmp/ok.toml" 2>&1); check dot 0 $? "$out" '"src":o_out -> "sink":i_in'
out=$("$mf" frobnicate 2>&1); check usage 2 $?

# A runtime error: exit 1, the message names the node and its graph line. (The CSV's folder is a file: sinks make
# missing folders, but not through a file.)
printf '[[node]]\nid = "src"\ntype = "synthetic_source"\n[[node]]\nid = "sink"\ntype = "latency_sink"\ncsv = "%s/rt.toml/x.csv"\nin = { in = "src.out" }\n' "$tmp" > "$tmp/rt.toml"
out=$("$mf" run "$tmp/rt.toml" 2>&1); check runtime_error 1 $? "$out" \
  "$tmp/rt.toml:4:1: error: node 'sink' (latency_sink): open failed: I/O error: cannot write '$tmp/rt.toml/x.csv'"

# Graph arguments: --arg sets one the graph declares; an unknown one, or one without a default left unset, is exit 2
# naming it; `validate` lists the arguments in force.
cat > "$tmp/args.toml" <<'G'
[args]
count = 5
out = { doc = "the CSV" }
[[node]]
id = "src"
type = "synthetic_source"
count = "${count}"
[[node]]
id = "sink"
type = "latency_sink"
csv = "${out}"
in = { in = "src.out" }
G
out=$("$mf" run "$tmp/args.toml" --arg count=9 --arg "out=$tmp/args.csv" 2>&1); check arg_run 0 $? "$out" "9 packets"
rows=$(($(wc -l < "$tmp/args.csv") - 1)); check arg_csv_rows 9 "$rows"
out=$("$mf" validate "$tmp/args.toml" 2>&1); check arg_unset 2 $? "$out" "args.toml:11:7: error: graph argument 'out' (declared at line 3) has no default and is not given: add --arg out=VALUE"
out=$("$mf" validate "$tmp/args.toml" --arg out=x --arg cuont=3 2>&1); check arg_unknown 2 $? "$out" "--arg cuont=3: error: the graph has no argument 'cuont' (did you mean 'count'?)"
out=$("$mf" validate "$tmp/args.toml" --arg out=x.csv 2>&1); check arg_validate_lists 0 $? "$out" "args count=5, out=x.csv"
out=$("$mf" run "$tmp/args.toml" --arg bad 2>&1); check arg_syntax 2 $? "$out" "--arg bad: expected name=value"

# A graph whose node cannot run without a performer bundle fails validation before anything opens, at file:line.
cat > "$tmp/noperf.toml" <<'G'
[[node]]
id = "face"
type = "landmarks_file"
path = "x.csv"
[[node]]
id = "factor"
type = "bilinear_factor"
in = { face = "face.face" }
G
out=$("$mf" validate "$tmp/noperf.toml" 2>&1); check no_performer 2 $? "$out" "noperf.toml:5:1: error: node 'factor' (bilinear_factor): missing required parameter 'performer'"

# The README's node catalogue is the registry's: `moodflow nodes --markdown` between its markers.
if bash scripts/update-readme-nodes.sh --check "$mf"; then passes=$((passes+1)); else echo "FAIL readme_catalogue"; fails=$((fails+1)); fi

# SIGINT: the endless source stops, in-flight packets drain, the sink's CSV is written and complete.
printf '[[node]]\nid = "src"\ntype = "synthetic_source"\ncount = 0\nrate = 1000\n[[node]]\nid = "sink"\ntype = "latency_sink"\ncsv = "%s"\nin = { in = "src.out" }\n' "$tmp/int.csv" > "$tmp/int.toml"
"$mf" run "$tmp/int.toml" --set mode=paced > "$tmp/int.log" 2>&1 &
pid=$!
# Interrupt once it is running (the CSV's first buffer is on disk; a sanitizer build starts slowly), at most 30 s on.
for _ in $(seq 60); do [ -s "$tmp/int.csv" ] && break; sleep 0.5; done
sleep 0.5
kill -INT $pid
wait $pid; rc=$?
check sigint_exit 130 $rc "$(cat "$tmp/int.log")" "interrupted: sources stopped"
n=$(($(wc -l < "$tmp/int.csv") - 1))
last=$(tail -1 "$tmp/int.csv" | cut -d, -f2)
if [ "$n" -gt 100 ] && [ "$last" = "$((n - 1))" ]; then passes=$((passes+1)); else echo "FAIL sigint_csv: $n rows, last seq $last"; fails=$((fails+1)); fi

echo "cli: $passes passed, $fails failed"
[ $fails -eq 0 ]
