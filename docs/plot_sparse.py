#!/usr/bin/env python3
"""Plots `gasfx bench --sparse docs/sparse.csv` as docs/sparse.svg (no dependencies):
left, the cells each run simulates per frame (the dense Jet's box; the sparse Jet's
window in boxes of 128³, 192³ and 256³; the window of two Jets 0.7 m apart, and the
cells of its tiles that hold gas, what a pool of tiles would simulate; "+held": the
window's cells less those held at the far field, `Simulation::set_hold_tiles`); right, seconds
per frame against those cells. The sparse runs' cost follows the cells their window
holds, not their box."""
import csv
import sys
from collections import defaultdict

from svgplot import H, W, panel, start

src = sys.argv[1] if len(sys.argv) > 1 else "docs/sparse.csv"
dst = sys.argv[2] if len(sys.argv) > 2 else "docs/sparse.svg"
rows = defaultdict(list)
for r in csv.DictReader(open(src)):
    side = round(int(r["box_cells"]) ** (1 / 3))
    label = f'{r["graph"]} {side}³' + (" dense" if r["graph"] == "jet" else " sparse")
    rows[label].append((int(r["frame"]), int(r["cells"]), float(r["seconds"])))
    if r["graph"] == "two_plumes":
        rows[f"{r['graph']} {side}³ gas tiles"].append((int(r["frame"]), int(r["gas_tile_cells"]), None))
colours = ["#000000", "#1f77b4", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#ff7f0e", "#7f7f7f"]
svg = start()


names = list(rows)
frames = max(f for v in rows.values() for f, *_ in v)
cells = [(n, [(f, c / 1e6) for f, c, _ in rows[n]], colours[i % len(colours)], True) for i, n in enumerate(names)]
panel(svg, 0, "cells simulated per frame", "frame", "million cells", frames,
      max(y for _, p, _, _ in cells for _, y in p) * 1.1, cells)
cost = [(n, [(c / 1e6, s) for f, c, s in rows[n] if f >= 6], colours[i % len(colours)], False)
        for i, n in enumerate(names) if rows[n][0][2] is not None]
panel(svg, W + 20, "cost against simulated cells (frames 6-)", "simulated cells (millions)", "s per frame",
      max(x for _, p, _, _ in cost for x, _ in p) * 1.1, max(y for _, p, _, _ in cost for _, y in p) * 1.1, cost)
svg[0] = svg[0].replace(f'height="{H + 70}"', f'height="{H + 90}"')
for i, n in enumerate(names):
    x, y = 20 + 220 * (i % 4), H + 50 + 18 * (i // 4)
    svg.append(f'<rect x="{x}" y="{y}" width="10" height="10" fill="{colours[i % len(colours)]}"/>')
    svg.append(f'<text x="{x + 14}" y="{y + 9}">{n}</text>')
svg.append("</svg>")
open(dst, "w").write("\n".join(svg))
print(dst)
