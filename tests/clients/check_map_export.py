"""The real clients read `twin map export`'s files as users would, and find the same cells.

Usage: check_map_export.py DIR, where DIR holds map.bt, map.ot, map.pcd and map.ply of one map
at one time, and export.txt, what `twin map export` printed for each (its counts and the octree's
shift from the map's frame).

- OctoMap's Python binding (octomap-python) reads the .bt and the .ot: the .bt's occupied
  voxels (pruned ones expanded) are the .ot's occupied leaves, its occupied and free cells add
  up to the cells twin says it observed.
- Debian's octomap-tools: `bt2vrml` draws the .bt's occupied voxels (the same cells again), and
  `convert_octree` turns the .ot into a .bt with the same tree as ours, byte for byte.
- Open3D reads the PCD and the PLY: the same points, which shifted into the octree's frame are
  the octree's occupied cells, coloured static green or periodic red as twin counts them.
"""

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import octomap
import open3d as o3d

KEY_ZERO = 32768


def fail(msg):
    print(f"check_map_export: FAILED: {msg}")
    sys.exit(1)


def key(v, res):
    return int(math.floor(v / res)) + KEY_ZERO


def expand(center, size, res):
    """The keys of the full-depth cells in a voxel of `size` centred at `center`."""
    n = round(size / res)
    lo = [key(c - size / 2 + res / 2, res) for c in center]
    return {(lo[0] + i, lo[1] + j, lo[2] + k) for i in range(n) for j in range(n) for k in range(n)}


def octree_cells(tree, res):
    occ, free = set(), 0
    for leaf in tree.begin_leafs():
        cells = expand(leaf.getCoordinate(), leaf.getSize(), res)
        if tree.isNodeOccupied(leaf):
            occ |= cells
        else:
            free += len(cells)
    return occ, free


def tree_data(path):
    b = Path(path).read_bytes()
    return b[b.index(b"\ndata\n") + 6 :]


def main(d):
    d = Path(d)
    said = (d / "export.txt").read_text()
    m = re.search(r"(\d+) cells observed, (\d+) predicted occupied at .*? \((\d+) periodic\)", said)
    observed, occupied, periodic = map(int, m.groups())
    shift = [float(v) for v in re.search(r"map coordinates − \(([^)]*)\) m", said).group(1).split(", ")]
    # OctoMap's Python binding: the binary tree and the full tree.
    bt = octomap.OcTree(0.1)
    if not bt.readBinary(str(d / "map.bt").encode()):
        fail("octomap-python could not read map.bt")
    res = bt.getResolution()
    occ, free = octree_cells(bt, res)
    if len(occ) != occupied or len(occ) + free != observed:
        fail(f"map.bt: {len(occ)} occupied and {free} free cells; twin said {occupied} and {observed - occupied}")
    ot = octomap.OcTree.read(str(d / "map.ot").encode())
    if ot is None:
        fail("octomap-python could not read map.ot")
    if ot.getNumLeafNodes() != observed:
        fail(f"map.ot: {ot.getNumLeafNodes()} leaves, twin observed {observed} cells")
    ot_occ, ot_free = octree_cells(ot, ot.getResolution())
    if ot_occ != occ or ot_free != free:
        fail(f"map.ot's occupied leaves ({len(ot_occ)}) are not map.bt's ({len(occ)})")
    print(f"octomap-python: map.bt and map.ot at {res} m: {len(occ)} occupied, {free} free cells, as twin counted")
    # Debian's octomap-tools.
    subprocess.run(["bt2vrml", str(d / "map.bt")], check=True, capture_output=True)
    wrl = (d / "map.bt.wrl").read_text()
    vr = set()
    for x, y, z, s in re.findall(
        r"translation (\S+) (\S+) (\S+)\s+children \[ Shape \{ geometry Box \{ size (\S+)", wrl
    ):
        vr |= expand((float(x), float(y), float(z)), float(s), res)
    if vr != occ:
        fail(f"bt2vrml drew {len(vr)} occupied cells, octomap-python read {len(occ)}")
    subprocess.run(["convert_octree", str(d / "map.ot"), str(d / "map_from_ot.bt")], check=True, capture_output=True)
    if tree_data(d / "map_from_ot.bt") != tree_data(d / "map.bt"):
        fail("convert_octree's .bt of our .ot is not our .bt")
    print(f"octomap-tools: bt2vrml draws the same {len(vr)} cells; convert_octree map.ot gives map.bt's tree byte for byte")
    # Open3D: the point clouds.
    clouds = {}
    for f in ["map.pcd", "map.ply"]:
        pc = o3d.io.read_point_cloud(str(d / f))
        pts, cols = np.asarray(pc.points), np.round(np.asarray(pc.colors) * 255).astype(int)
        if len(pts) != occupied or len(cols) != occupied:
            fail(f"Open3D read {len(pts)} points and {len(cols)} colours from {f}; twin wrote {occupied}")
        keys = {tuple(key(p[a] - shift[a], res) for a in range(3)) for p in pts}
        if keys != occ:
            fail(f"{f}: its points shifted by {shift} are not the octree's occupied cells")
        red = int(np.all(cols == [230, 30, 30], axis=1).sum())
        green = int(np.all(cols == [30, 180, 30], axis=1).sum())
        if red != periodic or red + green != occupied:
            fail(f"{f}: {red} red and {green} green points; twin counted {periodic} periodic of {occupied}")
        clouds[f] = pts
    if not np.array_equal(clouds["map.pcd"], clouds["map.ply"]):
        fail("Open3D read different points from the PCD and the PLY")
    print(f"open3d {o3d.__version__}: map.pcd and map.ply hold the {occupied} occupied cells ({periodic} periodic, red)")


if __name__ == "__main__":
    main(sys.argv[1])
