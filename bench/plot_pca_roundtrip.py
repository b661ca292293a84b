#!/usr/bin/env python3
"""Draws the PCA round-trip figure (SVG, no plotting library needed) from bench_face_model's CSV:
reconstruction error of shape (% of the eye distance) and texture (RMS, σ units) versus components kept,
training frames and held-out frames, log-scaled component axis."""
import csv
import math
import sys
from pathlib import Path

src, out = Path(sys.argv[1]), Path(sys.argv[2])
rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(open(src))]
W, H, L, B, GAP = 860, 340, 56, 44, 70
PW = (W - 2 * L - GAP) / 2
kmax = max(r["components"] for r in rows)
sx = lambda x0, k: x0 + PW * math.log10(k) / math.log10(kmax)
svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
       f'<rect width="{W}" height="{H}" fill="white"/>']
panels = [("shape", "shape_train_pct_iod", "shape_test_pct_iod", "shape error (% of the eye distance)"),
          ("texture", "texture_train_rms", "texture_test_rms", "texture error (RMS, gray σ units)")]
for i, (name, tr, te, label) in enumerate(panels):
    x0 = L + i * (PW + GAP)
    ymax = max(max(r[tr], r[te]) for r in rows) * 1.08 or 1
    sy = lambda y: H - B - (H - B - 24) * y / ymax
    svg += [f'<line x1="{x0}" y1="{H-B}" x2="{x0+PW}" y2="{H-B}" stroke="black"/>',
            f'<line x1="{x0}" y1="24" x2="{x0}" y2="{H-B}" stroke="black"/>',
            f'<text x="{x0+PW/2}" y="{H-8}" text-anchor="middle">components kept (log scale)</text>',
            f'<text x="{x0-40}" y="{(H-B+24)/2}" transform="rotate(-90 {x0-40} {(H-B+24)/2})" text-anchor="middle">{label}</text>']
    for j in range(6):
        y = ymax * j / 5
        svg.append(f'<text x="{x0-6}" y="{sy(y)+4:.1f}" text-anchor="end">{y:.2f}</text>')
        svg.append(f'<line x1="{x0}" y1="{sy(y):.1f}" x2="{x0+PW}" y2="{sy(y):.1f}" stroke="#eee"/>')
    for k in (1, 2, 5, 10, 20, 50, 100, 200):
        if k <= kmax:
            svg.append(f'<text x="{sx(x0, k):.1f}" y="{H-B+16}" text-anchor="middle">{k}</text>')
    for key, color, what in ((tr, "#1f77b4", "training frames"), (te, "#d62728", "held-out frames")):
        pts = " ".join(f"{sx(x0, r['components']):.1f},{sy(r[key]):.1f}" for r in rows)
        svg.append(f'<polyline fill="none" stroke="{color}" stroke-width="1.8" points="{pts}"/>')
    svg += [f'<text x="{x0+PW-4}" y="40" text-anchor="end" fill="#1f77b4">training frames</text>',
            f'<text x="{x0+PW-4}" y="56" text-anchor="end" fill="#d62728">held-out frames</text>',
            f'<text x="{x0+4}" y="16">{name} PCA (Eq. {1 if name == "shape" else 2})</text>']
svg.append("</svg>")
out.write_text("\n".join(svg))
