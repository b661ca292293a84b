#!/usr/bin/env python3
"""Turns bench/run_engine_bench.sh's JSON lines into bench/results/engine.md (quoted in docs/benchmarks.md)."""
import json
import math
import platform
import statistics
import sys

rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
cores = sys.argv[2] if len(sys.argv) > 2 else "?"
systems = ["moodflow", "tbb", "gstreamer"]
names = {"moodflow": "moodflow", "tbb": "oneTBB", "gstreamer": "GStreamer"}


def med(mode, system, chain, field):
    v = [r[field] for r in rows if r["mode"] == mode and r["system"] == system and r["chain"] == chain
         and r.get(field) is not None]
    return statistics.median(v) if v else float("nan")


def ratio(a, b):
    return f"{a / b:.2f}×" if b and b == b and a == a else "-"


def fmt(v, digits=1):
    return "-" if v != v else f"{v:,.{digits}f}"


print(f"Machine: {cores} cores, {platform.machine()}, {platform.platform()}. Medians of the runs in "
      "`bench/results/engine.jsonl`; ratios are moodflow / peer (below 1 is better for time, above 1 for "
      "throughput).\n")

print("**Inline hop** (every stage on the producer's thread): ns per hop = time / (packets × stages), "
      "and the marginal cost of one more stage, (T16 − T4) / 12.\n")
print("| stages | " + " | ".join(names[s] for s in systems) + " | vs oneTBB | vs GStreamer |")
print("|---|---|---|---|---|---|")
for c in (1, 4, 16):
    v = {s: med("inline", s, c, "per_hop_ns") for s in systems}
    print(f"| {c} | " + " | ".join(fmt(v[s]) for s in systems) + f" | {ratio(v['moodflow'], v['tbb'])} | "
          f"{ratio(v['moodflow'], v['gstreamer'])} |")
marg = {s: (16 * med("inline", s, 16, "per_hop_ns") - 4 * med("inline", s, 4, "per_hop_ns")) / 12 for s in systems}
print("| marginal | " + " | ".join(fmt(marg[s]) for s in systems) +
      f" | {ratio(marg['moodflow'], marg['tbb'])} | {ratio(marg['moodflow'], marg['gstreamer'])} |\n")

print("**Cross-thread hop latency** (a 1 kHz paced source, 2000 packets, first 100 left out; end-to-end "
      "p50 / p99 in µs; every stage on a worker, as far as each framework allows):\n")
print("| stages | " + " | ".join(names[s] for s in systems) + " | p50 vs oneTBB | p50 vs GStreamer |")
print("|---|---|---|---|---|---|")
for c in (1, 4, 16):
    cells = []
    for s in systems:
        cells.append(f"{fmt(med('hop', s, c, 'p50_us'))} / {fmt(med('hop', s, c, 'p99_us'))}")
    print(f"| {c} | " + " | ".join(cells) + f" | {ratio(med('hop', 'moodflow', c, 'p50_us'), med('hop', 'tbb', c, 'p50_us'))} | "
          f"{ratio(med('hop', 'moodflow', c, 'p50_us'), med('hop', 'gstreamer', c, 'p50_us'))} |")
print()
print("**Burst throughput** (as fast as possible through worker stages, queues of 200; packets/s):\n")
print("| stages | " + " | ".join(names[s] for s in systems) + " | vs oneTBB | vs GStreamer |")
print("|---|---|---|---|---|---|")
for c in (1, 4, 16):
    v = {s: med("burst", s, c, "throughput_pps") for s in systems}
    print(f"| {c} | " + " | ".join(fmt(v[s], 0) for s in systems) + f" | {ratio(v['moodflow'], v['tbb'])} | "
          f"{ratio(v['moodflow'], v['gstreamer'])} |")
print()
def allocs_line(r):
    """The allocation sentence: the heap allocations the sink saw made while it took the window's packets (20% to
    90% of one run: set-up and growth to the run's peak in flight come before it)."""
    n, w = r["allocs_in_window"], r["window_packets"]
    rtc = "" if r.get("run_to_completion", True) else ", run-to-completion off"
    head = f"- Heap allocations per packet in steady state ({r['mode'].split('_')[1]} chain of {r['chain']}{rtc}): "
    per = f"**{n / w:.6f}**" if n else "**0**"
    return head + f"{per} ({n} allocations while the sink took packets {r['packets'] // 5}–{r['packets'] * 9 // 10} of {r['packets']}; {r['allocs_run']} in the whole run, set-up included)."


print("**Run-to-completion**, on vs off (off: every hop between worker nodes through its queue, the consumer handed "
      "to the pool; p50 / p99 µs for the hop, packets/s for the burst):\n")
print("| stages | hop, on | hop, off | burst, on | burst, off | burst on / off |")
print("|---|---|---|---|---|---|")
for c in (1, 4, 16):
    on, off = med("burst", "moodflow", c, "throughput_pps"), med("burst", "moodflow-queued", c, "throughput_pps")
    print(f"| {c} | {fmt(med('hop', 'moodflow', c, 'p50_us'))} / {fmt(med('hop', 'moodflow', c, 'p99_us'))} | "
          f"{fmt(med('hop', 'moodflow-queued', c, 'p50_us'))} / {fmt(med('hop', 'moodflow-queued', c, 'p99_us'))} | "
          f"{fmt(on, 0)} | {fmt(off, 0)} | {ratio(on, off)} |")
print()

for r in rows:
    if r["mode"].startswith("allocs"):
        print(allocs_line(r))
    if r["mode"] == "stats_overhead":
        print(f"- Always-on statistics, on vs off (chain of {r['chain']}, medians of 21 alternated runs): inline hop "
              f"{r['inline_ns_on']:.1f} vs {r['inline_ns_off']:.1f} ns (**{r['inline_overhead_pct']:+.1f}%**), burst "
              f"{r['burst_pps_on']:,} vs {r['burst_pps_off']:,} packets/s (**{r['burst_overhead_pct']:+.1f}%**)"
              + (f"; a clock read costs {r['tsc_read_ns']:.1f} ns (TSC) and {r['clock_read_ns']:.1f} ns (CLOCK_MONOTONIC) "
                 "on this host." if "tsc_read_ns" in r else "."))
