#!/usr/bin/env python3
"""Plots `gasfx bench --activity docs/activity.csv` as docs/activity.svg (no dependencies):
left, each scene's active share of the box per frame (gas, particles and sources only);
right, seconds per frame against active cells. On the dense grid the cost follows the box,
not the active cells: that gap is what the sparse grid of issue 18 is for."""
import csv
import sys
from collections import defaultdict

src = sys.argv[1] if len(sys.argv) > 1 else "docs/activity.csv"
dst = sys.argv[2] if len(sys.argv) > 2 else "docs/activity.svg"
rows = defaultdict(list)
for r in csv.DictReader(open(src)):
    rows[r["scene"]].append(
        (int(r["frame"]), int(r["active_cells_gas"]), int(r["box_cells"]), float(r["seconds"]))
    )
colours = ["#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b"]
W, H, M = 420, 300, 50
svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{2 * W + 40}" height="{H + 70}" font-family="sans-serif" font-size="11">',
       '<rect width="100%" height="100%" fill="white"/>']


def panel(x0, title, xlabel, ylabel, xmax, ymax, series):
    svg.append(f'<g transform="translate({x0},20)">')
    svg.append(f'<text x="{W / 2}" y="0" text-anchor="middle" font-weight="bold">{title}</text>')
    svg.append(f'<line x1="{M}" y1="{H - M + 20}" x2="{W - 10}" y2="{H - M + 20}" stroke="black"/>')
    svg.append(f'<line x1="{M}" y1="20" x2="{M}" y2="{H - M + 20}" stroke="black"/>')
    for i in range(6):
        fx, fy = xmax * i / 5, ymax * i / 5
        px = M + (W - 10 - M) * i / 5
        py = H - M + 20 - (H - M) * i / 5
        svg.append(f'<text x="{px}" y="{H - M + 34}" text-anchor="middle">{fx:.3g}</text>')
        svg.append(f'<text x="{M - 4}" y="{py + 4}" text-anchor="end">{fy:.3g}</text>')
    svg.append(f'<text x="{W / 2}" y="{H - M + 50}" text-anchor="middle">{xlabel}</text>')
    svg.append(f'<text transform="translate(12,{H / 2}) rotate(-90)" text-anchor="middle">{ylabel}</text>')
    for (name, pts, colour, line) in series:
        xy = [(M + (W - 10 - M) * x / xmax, H - M + 20 - (H - M) * y / ymax) for x, y in pts]
        if line:
            path = " ".join(f"{x:.1f},{y:.1f}" for x, y in xy)
            svg.append(f'<polyline points="{path}" fill="none" stroke="{colour}" stroke-width="1.5"/>')
        else:
            for x, y in xy:
                svg.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="2" fill="{colour}"/>')
    svg.append("</g>")


names = list(rows)
frames = max(f for v in rows.values() for f, *_ in v)
share = [(n, [(f, 100.0 * a / b) for f, a, b, _ in rows[n]], colours[i % 6], True) for i, n in enumerate(names)]
panel(0, "active share of the box (gas only)", "frame", "% of box cells", frames,
      max(y for _, p, _, _ in share for _, y in p) * 1.1, share)
cost = [(n, [(a / 1e6, s) for f, a, b, s in rows[n] if f >= 6], colours[i % 6], False) for i, n in enumerate(names)]
panel(W + 20, "dense cost against active cells", "active cells (millions)", "s per frame",
      max(x for _, p, _, _ in cost for x, _ in p) * 1.1, max(y for _, p, _, _ in cost for _, y in p) * 1.1, cost)
for i, n in enumerate(names):
    svg.append(f'<rect x="{20 + 142 * i}" y="{H + 50}" width="10" height="10" fill="{colours[i % 6]}"/>')
    svg.append(f'<text x="{34 + 142 * i}" y="{H + 59}">{n} ({rows[n][0][2] / 1e6:.2f} M cells)</text>')
svg.append("</svg>")
open(dst, "w").write("\n".join(svg))
print(dst)
