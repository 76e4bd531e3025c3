"""Reads an OpenVDB file with OpenVDB's own Python module (Debian python3-openvdb) and
prints, as JSON, per grid: its name, value type, active voxel count, the sum of its active
values (vectors: of each component), its transform's voxel size and the world position of
voxel (0, 0, 0), and the values at the voxels given as i,j,k arguments after the file."""
import json
import sys

import pyopenvdb as vdb

grids, meta = vdb.readAll(sys.argv[1])
probes = [tuple(int(x) for x in a.split(",")) for a in sys.argv[2:]]
out = {"file_meta": {k: str(v) for k, v in meta.items()}, "grids": []}
for g in grids:
    total = None
    for item in g.iterOnValues():
        v = item.value
        if isinstance(v, tuple):
            total = [a + b for a, b in zip(total or [0.0] * len(v), v)]
        else:
            total = (total or 0.0) + v
    acc = g.getConstAccessor()
    out["grids"].append(
        {
            "name": g.name,
            "type": g.valueTypeName,
            "active": g.activeVoxelCount(),
            "sum": total,
            "voxel_size": list(g.transform.voxelSize()),
            "origin": list(g.transform.indexToWorld((0, 0, 0))),
            "probes": [
                {"ijk": list(p), "value": acc.getValue(p), "on": acc.isValueOn(p)}
                for p in probes
            ],
        }
    )
print(json.dumps(out))
