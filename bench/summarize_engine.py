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
    """The allocation sentence, its conclusion derived from the numbers.

    diff = long run's allocations - short run's, over (packets - packets / 10) more packets. The noise is the set-up's
    run-to-run variation: |short - short_again| where the bench made the short run twice (older result lines have
    one short run: noise 0, so any difference is reported as a rate). Within the noise (or negative: the longer run
    cannot have allocated less per packet), nothing is attributed to the steady state."""
    short, long_, n = r["allocs_short"], r["allocs_long"], r["packets"]
    extra = n - n // 10
    diff = long_ - short
    again = r.get("allocs_short_again")
    noise = abs(short - again) if again is not None else 0
    counts = f"{short} allocations for {n // 10} packets, {long_} for {n}"
    if again is not None:
        counts += f"; the short run again: {again}"
    head = f"- Heap allocations per packet in steady state ({r['mode'].split('_')[1]} chain of {r['chain']}): "
    if diff <= noise:
        why = (f"the long run made {-diff} fewer, noise in the set-up" if diff < 0 else
               "the same count" if diff == 0 else
               f"{diff} more, within the set-up's run-to-run variation of {noise}")
        return head + f"**0** within noise ({counts}: {why}: all of them set-up)."
    per = diff / extra
    digits = max(4, 1 - math.floor(math.log10(per)))  # two significant figures below 0.001
    return head + (f"**{per:.{digits}f}** ({counts}: {diff} more for {extra} more packets, "
                   f"≈ 1 per {extra / diff:,.0f} packets after set-up).")


for r in rows:
    if r["mode"].startswith("allocs"):
        print(allocs_line(r))
    if r["mode"] == "stats_overhead":
        print(f"- Always-on statistics, on vs off (chain of {r['chain']}, medians of 5 alternated runs): inline hop "
              f"{r['inline_ns_on']:.1f} vs {r['inline_ns_off']:.1f} ns (**{r['inline_overhead_pct']:+.1f}%**), burst "
              f"{r['burst_pps_on']:,} vs {r['burst_pps_off']:,} packets/s (**{r['burst_overhead_pct']:+.1f}%**).")
