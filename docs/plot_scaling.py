#!/usr/bin/env python3
"""Log-log plot of grid-step time against cell count, as docs/scaling.svg.

Input: the stats.jsonl folders of `gasfx run graphs/jet_grid_450.ron --scale S` runs
(see BENCHMARKS.md "Scaling"), given as arguments; the median of `grid_seconds` over
frames 3.. of each run is plotted with a cells^1 reference line through the first point
and the fitted exponent printed. Standard library only (no plotting package needed).
"""
import json
import math
import statistics
import sys


def run_point(folder):
    rows = [json.loads(l) for l in open(f"{folder}/stats.jsonl")]
    t = statistics.median(r["grid_seconds"] for r in rows[2:])
    its = [r["pressure_iterations"] for r in rows[2:]]
    return t, its


def main():
    if len(sys.argv) < 4 or len(sys.argv) % 2 == 1:
        sys.exit("usage: plot_scaling.py OUT.svg CELLS1 FOLDER1 [CELLS2 FOLDER2 ...]")
    out = sys.argv[1]
    pts = []
    for cells, folder in zip(sys.argv[2::2], sys.argv[3::2]):
        t, its = run_point(folder)
        pts.append((int(cells), t, its))
        print(f"{int(cells):>10} cells  {t:.4f} s/step  iterations {min(its)}-{max(its)}")
    xs = [math.log10(c) for c, _, _ in pts]
    ys = [math.log10(t) for _, t, _ in pts]
    n = len(pts)
    mx, my = sum(xs) / n, sum(ys) / n
    slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)
    print(f"least-squares exponent: time ~ cells^{slope:.2f}")
    W, H, L, R, T, B = 520, 360, 60, 460, 60, 300
    x0, x1 = math.floor(min(xs)), math.ceil(max(xs))
    y0, y1 = math.floor(min(ys)), math.ceil(max(ys))
    sx = lambda x: L + (x - x0) / (x1 - x0) * (R - L)
    sy = lambda y: B - (y - y0) / (y1 - y0) * (B - T)
    s = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
         f'<rect width="{W}" height="{H}" fill="white"/>',
         f'<line x1="{L}" y1="{B}" x2="{R}" y2="{B}" stroke="black"/>',
         f'<line x1="{L}" y1="{T}" x2="{L}" y2="{B}" stroke="black"/>']
    for e in range(x0, x1 + 1):
        s.append(f'<line x1="{sx(e)}" y1="{B}" x2="{sx(e)}" y2="{T}" stroke="#ddd"/><text x="{sx(e) - 12}" y="{B + 18}">1e{e}</text>')
    for e in range(y0, y1 + 1):
        s.append(f'<line x1="{L}" y1="{sy(e)}" x2="{R}" y2="{sy(e)}" stroke="#ddd"/><text x="{L - 40}" y="{sy(e) + 4}">1e{e} s</text>')
    # reference: linear in cells through the first point
    ref = [(x, ys[0] + (x - xs[0])) for x in (xs[0], xs[-1])]
    s.append(f'<line x1="{sx(ref[0][0])}" y1="{sy(ref[0][1])}" x2="{sx(ref[1][0])}" y2="{sy(ref[1][1])}" stroke="#999" stroke-dasharray="5,4"/>')
    s.append('<polyline fill="none" stroke="#c33" stroke-width="2" points="' +
             " ".join(f"{sx(x)},{sy(y)}" for x, y in zip(xs, ys)) + '"/>')
    for (c, t, _), x, y in zip(pts, xs, ys):
        s.append(f'<circle cx="{sx(x)}" cy="{sy(y)}" r="4" fill="#c33"/>')
        s.append(f'<text x="{sx(x) + 6}" y="{sy(y) - 6}">{round(c ** (1 / 3))}³ {t:.3g} s</text>')
    s.append(f'<text x="{L}" y="{T - 30}" font-size="14">gasfx grid step (jet_grid_450, MacCormack, MGPCG 1e-5), 2 threads</text>')
    s.append(f'<text x="{L}" y="{T - 12}">time ~ cells^{slope:.2f}; dashed: cells^1 through the first point</text>')
    s.append(f'<text x="{(L + R) / 2 - 20}" y="{H - 10}">cells</text>')
    s.append('</svg>')
    open(out, "w").write("\n".join(s) + "\n")


if __name__ == "__main__":
    main()
