"""Run inside Blender: `blender -b --factory-startup --python tests/clients/blender_grids.py
-- FILE.vdb`. Imports the OpenVDB file as a volume object, as an artist's File > Import >
OpenVDB does, and prints as JSON the grids Blender sees (name, data type, channels) and the
object's world bounding box, so a test can check the volume stands upright (z-up)."""
import json
import sys

import bpy

path = sys.argv[sys.argv.index("--") + 1]
bpy.ops.object.volume_import(filepath=path, files=[])
obj = bpy.context.selected_objects[0]
vol = obj.data
ok = vol.grids.load()
grids = [
    {"name": g.name, "data_type": g.data_type, "channels": g.channels} for g in vol.grids
]
corners = [obj.matrix_world @ __import__("mathutils").Vector(c) for c in obj.bound_box]
lo = [min(c[a] for c in corners) for a in range(3)]
hi = [max(c[a] for c in corners) for a in range(3)]
print("GASFX_BLENDER " + json.dumps({"loaded": ok, "grids": grids, "min": lo, "max": hi}))
