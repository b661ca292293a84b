#!/usr/bin/env python3
"""Draws the live-overload figure (SVG, no plotting library needed) and its table from the two runs."""
import csv
import re
import sys
from pathlib import Path

src, out = Path(sys.argv[1]), sys.argv[2]
series, rows = {}, []
for policy in ("latest", "block"):
    pts = [(int(r["timestamp_us"]) / 1e6, float(r["latency_us"]) / 1e3) for r in csv.DictReader(open(src / f"{policy}.csv"))]
    series[policy] = pts
    lat = sorted(p[1] for p in pts)
    stats = (src / f"{policy}.stats").read_text()
    m = re.search(r"^slow\s+busy\s+(\d+)\s+\d+\s+\S+\s+\S+\s+\d+\s+(\d+)", stats, re.M)
    calls, drops = (int(m.group(1)), int(m.group(2))) if m else (len(pts), 0)
    q = lambda f: lat[min(len(lat) - 1, int(f * len(lat)))]
    rows.append((policy, len(pts), drops, q(0.5), q(0.99), lat[-1]))

W, H, L, B = 720, 360, 60, 40
xmax = max(p[0] for s in series.values() for p in s) or 1
ymax = max(p[1] for s in series.values() for p in s) * 1.05 or 1
sx = lambda x: L + (W - L - 20) * x / xmax
sy = lambda y: H - B - (H - B - 20) * y / ymax
svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
       f'<rect width="{W}" height="{H}" fill="white"/>',
       f'<line x1="{L}" y1="{H-B}" x2="{W-20}" y2="{H-B}" stroke="black"/>',
       f'<line x1="{L}" y1="20" x2="{L}" y2="{H-B}" stroke="black"/>',
       f'<text x="{(W+L)/2}" y="{H-8}" text-anchor="middle">media time of the frame (s)</text>',
       f'<text x="14" y="{H/2}" transform="rotate(-90 14 {H/2})" text-anchor="middle">end-to-end latency (ms)</text>']
for i in range(6):
    y = ymax * i / 5
    svg.append(f'<text x="{L-6}" y="{sy(y)+4:.1f}" text-anchor="end">{y:.0f}</text>')
    svg.append(f'<line x1="{L}" y1="{sy(y):.1f}" x2="{W-20}" y2="{sy(y):.1f}" stroke="#eee"/>')
for i in range(int(xmax) + 1):
    svg.append(f'<text x="{sx(i):.1f}" y="{H-B+16}" text-anchor="middle">{i}</text>')
colors = {"latest": "#1f77b4", "block": "#d62728"}
for k, (policy, pts) in enumerate(series.items()):
    path = " ".join(f"{sx(x):.1f},{sy(y):.1f}" for x, y in pts)
    svg.append(f'<polyline fill="none" stroke="{colors[policy]}" stroke-width="1.5" points="{path}"/>')
    svg.append(f'<text x="{L+12}" y="{34+16*k}" fill="{colors[policy]}">policy = "{policy}"</text>')
svg.append(f'<text x="{W-24}" y="34" text-anchor="end">30 fps paced source into a 50 ms node</text></svg>')
Path(out + ".svg").write_text("\n".join(svg))

md = ["| edge policy | frames processed | frames dropped (counted) | latency p50 ms | p99 ms | max ms |",
      "|---|---|---|---|---|---|"]
md += [f"| `{p}` | {n} | {d} | {a:.1f} | {b:.1f} | {c:.1f} |" for p, n, d, a, b, c in rows]
Path(out + ".md").write_text("\n".join(md) + "\n")
