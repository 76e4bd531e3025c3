#!/usr/bin/env python3
"""The spread measures of BENCHMARKS.md / README "Paper fidelity" (issue 14), from the
Mitsuba .vol density volumes `gasfx run GRAPH --volumes vol` writes.

  python3 docs/measure_spread.py jet   OUT/volumes/volume_density.0040.vol
      mass-median radius of each horizontal slice about the axis x = z = 0.5, a straight
      line fitted against height over 0.1-0.4 m (a round turbulent jet: about 0.1)
  python3 docs/measure_spread.py axis  FILE "(ox,oy,oz)" "(dx,dy,dz)" S0 S1 [DS] [RMAX]
      the same along an exhaust axis from its nozzle: slices from S0 to S1 m along it,
      cells within RMAX m of the axis (missile: (0.3,0.18,0.3328) (-0.6,-0.8,0) 0.02 0.10)

Needs numpy. tests/fidelity.rs computes the vertical measure in Rust for the test.
"""
import struct
import sys

import numpy as np


def read_vol(path):
    b = open(path, "rb").read()
    assert b[:3] == b"VOL", f"{path}: not a Mitsuba grid volume"
    nx, ny, nz, _channels = struct.unpack("<4i", b[8:24])
    bbox = struct.unpack("<6f", b[24:48])
    return np.frombuffer(b[48:], dtype="<f4").reshape(nz, ny, nx), bbox


def median_radius(weights, radii):
    order = np.argsort(radii)
    c = np.cumsum(weights[order])
    return radii[order][np.searchsorted(c, 0.5 * c[-1])]


def vertical(path, axis=(0.5, 0.5), y0=0.1, y1=0.4):
    a, bb = read_vol(path)
    nz, ny, nx = a.shape
    dx = (bb[3] - bb[0]) / nx
    xs = bb[0] + (np.arange(nx) + 0.5) * dx
    ys = bb[1] + (np.arange(ny) + 0.5) * dx
    zs = bb[2] + (np.arange(nz) + 0.5) * dx
    r = np.sqrt((xs[None, :] - axis[0]) ** 2 + (zs[:, None] - axis[1]) ** 2).ravel()
    hs, rs = [], []
    for j, y in enumerate(ys):
        s = a[:, j, :].ravel()
        if y0 <= y <= y1 and s.sum() > 1e-9 * a.sum():
            hs.append(y)
            rs.append(median_radius(s, r))
    slices = a.sum(axis=(0, 2))
    top = ys[np.nonzero(slices > 0.01 * slices.max())[0].max()] if slices.max() > 0 else 0.0
    return np.polyfit(hs, rs, 1)[0], top, rs


def along(path, origin, direction, s0, s1, ds=0.01, rmax=0.12):
    a, bb = read_vol(path)
    nz, ny, nx = a.shape
    dx = (bb[3] - bb[0]) / nx
    o, d = np.array(origin), np.array(direction, dtype=float)
    d /= np.linalg.norm(d)
    axes = [bb[i] + (np.arange(n) + 0.5) * dx for i, n in ((0, nx), (1, ny), (2, nz))]
    Z, Y, X = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    p = np.stack([X - o[0], Y - o[1], Z - o[2]], -1)
    s = p @ d
    r = np.linalg.norm(p - s[..., None] * d, axis=-1)
    out = []
    for c in np.arange(s0, s1, ds):
        m = (s >= c) & (s < c + ds) & (a > 0) & (r < rmax)
        if a[m].sum() > 0:
            out.append((c + ds / 2, median_radius(a[m], r[m])))
    out = np.array(out)
    return np.polyfit(out[:, 0], out[:, 1], 1)[0], out


if __name__ == "__main__":
    if sys.argv[1] == "jet":
        for f in sys.argv[2:]:
            k, top, rs = vertical(f)
            print(f"{f}: spread {k:.3f}, smoke top {top:.3f} m, r(0.1)/r(0.4) {rs[0]:.3f}/{rs[-1]:.3f}")
    else:
        f, o, d, s0, s1 = sys.argv[2], eval(sys.argv[3]), eval(sys.argv[4]), float(sys.argv[5]), float(sys.argv[6])
        ds = float(sys.argv[7]) if len(sys.argv) > 7 else 0.01
        rmax = float(sys.argv[8]) if len(sys.argv) > 8 else 0.12
        k, out = along(f, o, d, s0, s1, ds, rmax)
        print(f"{f}: spread {k:.3f} per unit length, r {out[0, 1]:.3f} -> {out[-1, 1]:.3f}")
