"""gasfx's linear frame against Cycles' render of the same VDB, in the gas region.

    gasfx run graphs/explosion.ron --frames 1-12 --volumes vdb --volume-up z \\
        --set 'output.format="exr"' --set output.backdrop=false --set output.passes=false --out out/ex
    blender -b --factory-startup --python docs/blender_render.py -- \\
        out/ex/volumes/volume.0012.vdb graphs/explosion.ron out/ex/cycles.exr compare=1 bounces=16
    blender -b --factory-startup --python docs/cycles_compare.py -- \\
        out/ex/frames/beauty.0012.exr out/ex/cycles.exr

Both images are linear, premultiplied RGBA of the gas alone (no ground, no sky). The gas
region is where either alpha exceeds 0.05; printed as JSON: the mean relative error of
alpha and of RGB (Σ|gasfx − Cycles| / Σ Cycles over the region), and the ratio of the
mean RGB (gasfx / Cycles) that says which is brighter. Runs in Blender's Python (which
reads EXR and has NumPy)."""
import json
import sys

import bpy
import numpy as np

a_path, b_path = sys.argv[sys.argv.index("--") + 1 :][:2]


def rgba(path):
    im = bpy.data.images.load(path)
    im.colorspace_settings.name = "Non-Color"
    flat = np.array(im.pixels[:], dtype=np.float64)  # loads the image; then its size
    w, h = im.size
    return flat.reshape(h, w, 4)


g, c = rgba(a_path), rgba(b_path)
assert g.shape == c.shape, f"sizes differ: {g.shape} vs {c.shape}"
region = (g[..., 3] > 0.05) | (c[..., 3] > 0.05)
rel = lambda x, y: float(np.abs(x - y).sum() / max(np.abs(y).sum(), 1e-12))
out = {
    "pixels": int(region.sum()),
    "alpha_mean_relative_error": rel(g[region, 3], c[region, 3]),
    "rgb_mean_relative_error": rel(g[region, :3], c[region, :3]),
    "rgb_ratio_gasfx_over_cycles": float(g[region, :3].mean() / max(c[region, :3].mean(), 1e-12)),
    "alpha_ratio_gasfx_over_cycles": float(g[region, 3].mean() / max(c[region, 3].mean(), 1e-12)),
}
print("GASFX_COMPARE", json.dumps(out))
