#!/usr/bin/env python3
"""docs/pipeline.md's parameter study: a wedge of the Jet's drag coefficient, each run's
spread (the slope of the smoke's mass-median radius against height over 0.1-0.4 m, as
README "Paper fidelity" measures it) and particle count, plotted with matplotlib.

    pip install ./python matplotlib && python3 docs/pipeline_wedge.py [OUT.png]
"""
import sys

import numpy as np

import gasfx


def spread(sim):
    """Slope of the mass-median radius about the axis x = z = 0.5 over heights 0.1-0.4 m."""
    d, g = sim.field("density"), sim.grid
    c = np.asarray(g["origin"]) + (np.indices(d.shape).transpose(1, 2, 3, 0) + 0.5) * g["dx"]
    r, y = np.hypot(c[..., 0] - 0.5, c[..., 2] - 0.5), c[0, :, 0, 1]
    rows = [j for j in range(d.shape[1]) if 0.1 <= y[j] <= 0.4 and d[:, j].sum() > 0]
    med = [np.sort(r[:, j].ravel())[np.searchsorted(np.cumsum(d[:, j].ravel()[np.argsort(r[:, j].ravel())]), d[:, j].sum() / 2)] for j in rows]
    return np.polyfit(y[rows], med, 1)[0]


def study(kds, frames=40, scale=1.0):
    """(spread at `frames`, particle count by frame) for each drag coefficient."""
    out = {}
    for kd in kds:
        g = gasfx.load("graphs/jet.ron").set("drag.kd", kd)
        sim = gasfx.Simulation(g, scale=scale)
        counts = [sim.step()["particles"] for _ in range(frames)]
        out[kd] = (spread(sim), counts)
    return out


if __name__ == "__main__":
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = study([1.0, 2.0, 3.2, 5.0, 8.0])
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    a.plot(list(res), [s for s, _ in res.values()], "o-")
    a.set(xlabel="drag.kd", ylabel="spread (radius per height)", title="Jet: spread at frame 40")
    for kd, (_, counts) in res.items():
        b.plot(range(1, len(counts) + 1), counts, label=f"kd {kd}")
    b.set(xlabel="frame", ylabel="particles", title="particle count")
    b.legend()
    fig.tight_layout()
    fig.savefig(sys.argv[1] if len(sys.argv) > 1 else "wedge.png", dpi=110)
    for kd, (s, counts) in res.items():
        print(f"kd {kd}: spread {s:.3f}, particles at frame 40 {counts[-1]}")
