#!/usr/bin/env python3
"""Plots `gasfx bench --activity docs/activity.csv` as docs/activity.svg (no dependencies):
left, each scene's active share of the box per frame (gas, particles and sources only);
right, seconds per frame against active cells. On the dense grid the cost follows the box,
not the active cells: that gap is what the sparse grid of issue 18 is for."""
import csv
import sys
from collections import defaultdict

from svgplot import H, W, panel, start

src = sys.argv[1] if len(sys.argv) > 1 else "docs/activity.csv"
dst = sys.argv[2] if len(sys.argv) > 2 else "docs/activity.svg"
rows = defaultdict(list)
for r in csv.DictReader(open(src)):
    rows[r["scene"]].append(
        (int(r["frame"]), int(r["active_cells_gas"]), int(r["box_cells"]), float(r["seconds"]))
    )
colours = ["#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b"]
svg = start()


names = list(rows)
frames = max(f for v in rows.values() for f, *_ in v)
share = [(n, [(f, 100.0 * a / b) for f, a, b, _ in rows[n]], colours[i % 6], True) for i, n in enumerate(names)]
panel(svg, 0, "active share of the box (gas only)", "frame", "% of box cells", frames,
      max(y for _, p, _, _ in share for _, y in p) * 1.1, share)
cost = [(n, [(a / 1e6, s) for f, a, b, s in rows[n] if f >= 6], colours[i % 6], False) for i, n in enumerate(names)]
panel(svg, W + 20, "dense cost against active cells", "active cells (millions)", "s per frame",
      max(x for _, p, _, _ in cost for x, _ in p) * 1.1, max(y for _, p, _, _ in cost for _, y in p) * 1.1, cost)
for i, n in enumerate(names):
    svg.append(f'<rect x="{20 + 142 * i}" y="{H + 50}" width="10" height="10" fill="{colours[i % 6]}"/>')
    svg.append(f'<text x="{34 + 142 * i}" y="{H + 59}">{n} ({rows[n][0][2] / 1e6:.2f} M cells)</text>')
svg.append("</svg>")
open(dst, "w").write("\n".join(svg))
print(dst)
