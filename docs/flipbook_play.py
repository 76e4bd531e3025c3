#!/usr/bin/env python3
"""Plays a gasfx flipbook as a game engine's motion-vector flipbook shader does.

    python3 docs/flipbook_play.py out/explosion/flipbooks/explosion.json \
        --tile 4 --phases 0,0.25,0.5,0.75,1 --out strip.png
    python3 docs/flipbook_play.py out/explosion/flipbooks/explosion.json --check
    python3 docs/flipbook_play.py out/explosion/flipbooks/explosion.json --preview atlas.png

Reads the sidecar JSON, the colour atlas and the motion atlas (decoding the motion as
the JSON says: motion = (rg * 2 - 1) * scale, in tile widths and heights, v up), and
between tile k and k + 1 at phase t shows

    A = tile_k   sampled at uv - mv_k(uv) * t
    B = tile_k+1 sampled at uv + mv_k+1(uv) * (1 - t)
    colour = lerp(A, B, t)

(premultiplied linear colour, bilinear lookups). `--out` writes the in-between frames
side by side over a grey backdrop, `--preview` the whole atlas over it; `--check` measures, for every pair of tiles, how far
tile k is from tile k + 1 unwarped and carried by its motion vectors (the second must
be smaller) and exits 1 where it is not.

Needs numpy. PNGs are read with Pillow where it is installed, else with the small
reader below (stdlib zlib; slow for large atlases, fine for tests).
"""

import argparse
import json
import struct
import sys
import zlib
from pathlib import Path

import numpy as np


def read_png(path):
    """An 8-bit RGB or RGBA PNG as a uint8 array (height, width, channels)."""
    try:
        from PIL import Image

        return np.asarray(Image.open(path))
    except ImportError:
        pass
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path}: not a PNG"
    pos, idat, w = 8, b"", None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos : pos + 8])
        body = data[pos + 8 : pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, colour = struct.unpack(">IIBB", body[:10])
            assert depth == 8 and colour in (2, 6), f"{path}: 8-bit RGB(A) only"
            ch = 3 if colour == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(h, 1 + w * ch)
    out = np.zeros((h, w * ch), np.int32)
    prev = np.zeros(w * ch, np.int32)
    for y in range(h):
        f, row = raw[y, 0], raw[y, 1:].astype(np.int32)
        if f == 0:
            cur = row
        elif f == 1:  # sub: a running sum per channel
            cur = np.cumsum(row.reshape(w, ch), axis=0).reshape(-1) % 256
        elif f == 2:
            cur = (row + prev) % 256
        else:
            cur = row.copy()
            for x in range(w * ch):
                a = cur[x - ch] if x >= ch else 0
                b = prev[x]
                c = prev[x - ch] if x >= ch else 0
                if f == 3:
                    pred = (a + b) // 2
                else:  # Paeth
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                cur[x] = (cur[x] + pred) % 256
        out[y], prev = cur, cur
    return out.reshape(h, w, ch).astype(np.uint8)


def write_png(path, rgb):
    """A uint8 (height, width, 3) array as a PNG."""
    h, w, _ = rgb.shape
    rows = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    Path(path).write_bytes(png + chunk(b"IDAT", zlib.compress(rows, 9)) + chunk(b"IEND", b""))


def srgb_to_linear(c):
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c):
    c = np.clip(c, 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


class Flipbook:
    def __init__(self, sidecar):
        sidecar = Path(sidecar)
        self.meta = json.loads(sidecar.read_text())
        m = self.meta
        self.tw, self.th, self.cols = m["tile_width"], m["tile_height"], m["columns"]
        rgba = read_png(sidecar.parent / m["image"]).astype(np.float32) / 255.0
        alpha = rgba[..., 3:4]
        colour = srgb_to_linear(rgba[..., :3])
        if m["alpha"] == "premultiplied":  # gasfx premultiplies in sRGB
            colour = srgb_to_linear(np.where(alpha > 0, rgba[..., :3] / np.maximum(alpha, 1e-6), 0))
        # premultiplied linear RGBA, as an engine blends it
        self.rgba = np.concatenate([colour * alpha, alpha], axis=-1)
        mv = read_png(sidecar.parent / m["motion"]["image"]).astype(np.float32)[..., :2]
        self.motion = (mv / 255.0 * 2.0 - 1.0) * m["motion"]["scale"]

    def tile(self, k, img):
        r, c = divmod(k, self.cols)
        return img[r * self.th : (r + 1) * self.th, c * self.tw : (c + 1) * self.tw]

    def warp(self, k, s):
        """Tile k with each pixel uv taking the colour at uv - s * mv_k(uv)."""
        img, mv = self.tile(k, self.rgba), self.tile(k, self.motion)
        h, w = img.shape[:2]
        ys, xs = np.mgrid[0:h, 0:w].astype(np.float32) + 0.5
        fx = xs - s * mv[..., 0] * w  # u to the right
        fy = ys + s * mv[..., 1] * h  # v up, rows down
        return bilinear(img, fx, fy)

    def play(self, k, t):
        """What the shader shows at phase t from tile k toward tile k + 1."""
        return (1 - t) * self.warp(k, t) + t * self.warp(k + 1, t - 1)


def bilinear(img, fx, fy):
    h, w = img.shape[:2]
    gx, gy = fx - 0.5, fy - 0.5
    x0, y0 = np.floor(gx).astype(int), np.floor(gy).astype(int)
    tx, ty = (gx - x0)[..., None], (gy - y0)[..., None]

    def at(x, y):
        inside = ((x >= 0) & (x < w) & (y >= 0) & (y < h))[..., None]
        return np.where(inside, img[np.clip(y, 0, h - 1), np.clip(x, 0, w - 1)], 0.0)

    top = at(x0, y0) * (1 - tx) + at(x0 + 1, y0) * tx
    bottom = at(x0, y0 + 1) * (1 - tx) + at(x0 + 1, y0 + 1) * tx
    return top * (1 - ty) + bottom * ty


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("sidecar", help="flipbooks/<name>.json")
    ap.add_argument("--tile", type=int, default=0, help="blend from this tile to the next")
    ap.add_argument("--phases", default="0,0.25,0.5,0.75,1")
    ap.add_argument("--out", help="write the in-between frames side by side here (PNG)")
    ap.add_argument("--preview", help="write the whole atlas over the backdrop here (PNG)")
    ap.add_argument("--shrink", type=int, default=1, help="--preview: average blocks of N x N pixels")
    ap.add_argument("--background", type=float, default=0.18, help="grey of the backdrop (linear)")
    ap.add_argument("--check", action="store_true", help="motion vectors must predict every next tile")
    a = ap.parse_args()
    fb = Flipbook(a.sidecar)
    over = lambda c: (linear_to_srgb(c[..., :3] + a.background * (1 - c[..., 3:4])) * 255 + 0.5).astype(np.uint8)
    if a.preview:
        c, n = fb.rgba, max(a.shrink, 1)
        h, w = c.shape[0] // n * n, c.shape[1] // n * n
        c = c[:h, :w].reshape(h // n, n, w // n, n, 4).mean(axis=(1, 3))
        write_png(a.preview, over(c))
    if a.out:
        frames = []
        for t in (float(p) for p in a.phases.split(",")):
            frames.append(over(fb.play(a.tile, t)))
        write_png(a.out, np.concatenate(frames, axis=1))
    if a.check:
        worse = 0
        for k in range(fb.meta["tiles"] - 1):
            nxt = fb.tile(k + 1, fb.rgba)
            still = np.abs(fb.tile(k, fb.rgba) - nxt).mean()
            moved = np.abs(fb.warp(k, 1.0) - nxt).mean()
            print(f"tile {k} -> {k + 1}: unwarped {still:.5f}, carried by its motion {moved:.5f}")
            worse += moved >= still
        if worse:
            print(f"{worse} tile(s) predicted no better by their motion vectors", file=sys.stderr)
            sys.exit(1)


if __name__ == "__main__":
    main()
