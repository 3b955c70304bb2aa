"""The peer of bench/city.py: what a user would write with trimesh, shapely and pyastar2d.

    python bench/city_peer.py CITY.glb X0 Z0 X1 Z1 OUT.txt

Loads the GLB, rasterises every object's footprint (the convex hull of its
vertices projected to XZ) on 1-unit cells over the ground (nodes named
``ground*``), blocks the cells within the MIN pose radius (3) of an obstacle
or the edge, runs pyastar2d's N = 3 block-and-replan loop from (X0, Z0) to
(X1, Z1), and writes each path's moves and cell centres to OUT.txt.
"""
import sys

import numpy as np
import pyastar2d
import shapely
import trimesh
from scipy import ndimage

glb, (x0, z0, x1, z1), out = sys.argv[1], map(float, sys.argv[2:6]), sys.argv[6]
scene = trimesh.load(glb, force="scene")
hulls = []
for node in scene.graph.nodes_geometry:
    T, geom = scene.graph[node]
    xz = trimesh.transform_points(scene.geometry[geom].vertices, T)[:, [0, 2]]
    if node.startswith("ground"):
        lo, hi = xz.min(0), xz.max(0)
    else:
        hulls.append(shapely.MultiPoint(xz).convex_hull)
W, H = np.ceil(hi - lo).astype(int)
blocked = np.zeros((H, W), bool)
for hull in hulls:
    c0, r0, c1, r1 = np.clip(np.floor(np.array(hull.bounds) - [*lo, *lo]).astype(int),
                             0, [W - 1, H - 1, W - 1, H - 1])
    xs, zs = np.meshgrid(lo[0] + np.arange(c0, c1 + 1) + 0.5, lo[1] + np.arange(r0, r1 + 1) + 0.5)
    blocked[r0:r1 + 1, c0:c1 + 1] |= shapely.contains_xy(hull, xs, zs)
free = ndimage.distance_transform_edt(np.pad(~blocked, 1))[1:-1, 1:-1] > 3   # MIN pose 6
weights = np.where(free, 1.0, np.inf).astype(np.float32)
start, goal = (int(z0 - lo[1]), int(x0 - lo[0])), (int(z1 - lo[1]), int(x1 - lo[0]))
paths = []
for _ in range(3):
    p = pyastar2d.astar_path(weights, start, goal, allow_diagonal=False)
    if p is None:
        break
    paths.append(p)
    weights[p[1:-1, 0], p[1:-1, 1]] = np.inf
with open(out, "w") as fh:
    for i, p in enumerate(paths, 1):
        fh.write(f"path {i}: {len(p) - 1} moves\n")
        fh.writelines(f"{lo[0] + c + 0.5:g} {lo[1] + r + 0.5:g}\n" for r, c in p)
