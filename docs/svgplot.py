"""The two-panel SVG plots of docs/plot_activity.py and docs/plot_sparse.py (no
dependencies): axes with five ticks, lines or dots per series."""

W, H, M = 420, 300, 50


def start():
    return [f'<svg xmlns="http://www.w3.org/2000/svg" width="{2 * W + 40}" height="{H + 70}" font-family="sans-serif" font-size="11">',
            '<rect width="100%" height="100%" fill="white"/>']


def panel(svg, x0, title, xlabel, ylabel, xmax, ymax, series):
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
