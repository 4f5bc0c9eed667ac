"""Geometry from CAD (issue "Ecosystem"): closed STL / OBJ surfaces sampled on the dp lattice.

- A cube and a cylinder STL as [[structure]] meshes give volume / dp^3 particles within 2 %.
- The coarse pier's structure given as an STL of its box gives the box's particle set bit for
  bit (positions, block ids), and the same run.
- The dam break's obstacle as a [[boundary.mesh]] (binary STL) gives as many wall particles as
  the [[boundary.box]] it replaces.
- A drawing in mm with scale = 0.001 is reported with its triangles, bounds and volume in m.
"""
import math
import os
import re
import struct

import h5py
import numpy as np

from common import Checks, OUT, case, run

c = Checks()
tmp = os.path.join(OUT, "mesh_import")
os.makedirs(tmp, exist_ok=True)


def box_triangles(lo, hi):
    corner = lambda i: tuple(hi[a] if i >> a & 1 else lo[a] for a in range(3))
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    return [t for q in quads for t in ((corner(q[0]), corner(q[1]), corner(q[2])),
                                        (corner(q[0]), corner(q[2]), corner(q[3])))]


def cylinder_triangles(centre, r, h, segments=256):
    cx, cy, z0 = centre
    ring = [(cx + r * math.cos(2 * math.pi * s / segments), cy + r * math.sin(2 * math.pi * s / segments))
            for s in range(segments)]
    t = []
    for s in range(segments):
        (x0, y0), (x1, y1) = ring[s], ring[(s + 1) % segments]
        t += [((cx, cy, z0), (x1, y1, z0), (x0, y0, z0)),
              ((cx, cy, z0 + h), (x0, y0, z0 + h), (x1, y1, z0 + h)),
              ((x0, y0, z0), (x1, y1, z0), (x1, y1, z0 + h)),
              ((x0, y0, z0), (x1, y1, z0 + h), (x0, y0, z0 + h))]
    return t


def write_stl(path, triangles, binary=False):
    if binary:
        with open(path, "wb") as f:
            f.write(b"sabo test".ljust(80, b" ") + struct.pack("<I", len(triangles)))
            for t in triangles:
                f.write(struct.pack("<12fH", 0, 0, 0, *[x for v in t for x in v], 0))
        return
    with open(path, "w") as f:
        f.write("solid test\n")
        for t in triangles:
            f.write("facet normal 0 0 0\nouter loop\n")
            for v in t:
                f.write("vertex %.17g %.17g %.17g\n" % v)
            f.write("endloop\nendfacet\n")
        f.write("endsolid test\n")


def counts(stderr):
    m = re.search(r"particles: (\d+) fluid, (\d+) boundary, (\d+) block", stderr)
    return tuple(int(v) for v in m.groups()) if m else None


# --- cube and cylinder structures: volume / dp^3 -------------------------------------------
tank = open(case("still_tank")).read()
dp = 0.02
shapes = {
    # Beside the tank, in a domain widened to hold them: a 0.2 m cube, a cylinder of radius
    # 0.25 m (12.5 dp) and height 0.2 m.
    "cube": (box_triangles((0.5, 0.5, 0.6), (0.7, 0.7, 0.8)), 0.2 ** 3),
    "cylinder": (cylinder_triangles((0.75, 0.75, 0.6), 0.25, 0.2), math.pi * 0.25 ** 2 * 0.2),
}
for name, (tris, volume) in shapes.items():
    stl = os.path.join(tmp, f"{name}.stl")
    write_stl(stl, tris)
    path = os.path.join(tmp, f"{name}.toml")
    with open(path, "w") as f:
        f.write(tank.replace('[case]\nname = "still_tank"', '[case]\nname = "still_tank"\n'
                             'modules = ["sph", "boundary", "symplectic", "cfl", "blocks"]')
                .replace("max = [0.3, 0.3, 0.5]", "max = [1.1, 1.1, 1.0]")
                .split("[[probe]]")[0]
                + f'\n[[structure]]\nname = "{name}"\nmesh = "{name}.stl"\ndensity = 2400.0\n'
                  'E = 1e7\nnu = 0.3\n')
    p = run(["info", path], check=False)
    n = counts(p.stderr + p.stdout)
    expected = volume / dp ** 3
    ok = p.returncode == 0 and n is not None and abs(n[2] - expected) / expected <= 0.02
    # 2 %: the bound (a circle of 12.5 dp radius holds 489 lattice points against an
    # area of 490.9 dp^2; the cube's count is exact).
    c.check(ok, f"{name} STL: {n[2] if n else '?'} block particles, volume / dp^3 = "
                f"{expected:.1f} (within 2 %) {'' if p.returncode == 0 else p.stderr[-300:]}")

# --- the coarse pier from an STL of its box ----------------------------------------------
pier = open(case("pier", "coarse.toml")).read()
lo, hi = (2.7, 0.275, 0.0), (2.85, 0.425, 0.45)
write_stl(os.path.join(tmp, "pier.stl"), box_triangles(lo, hi))
stl_case = os.path.join(tmp, "pier_stl.toml")
box_case = os.path.join(tmp, "pier_box.toml")
with open(stl_case, "w") as f:
    f.write(pier.replace("min = [2.7, 0.275, 0.0]\nmax = [2.85, 0.425, 0.45]", 'mesh = "pier.stl"'))
with open(box_case, "w") as f:
    f.write(pier)
snap = {}
for label, path in (("box", box_case), ("stl", stl_case)):
    d = os.path.join(tmp, f"pier_{label}")
    run(["run", path, "--out", d, "--quiet", "--steps", "5"])
    with h5py.File(sorted(f for f in (os.path.join(d, x) for x in os.listdir(d))
                          if re.search(r"particles_\d+\.h5$", f))[-1]) as h:
        snap[label] = {k: h[k][:] for k in ("id", "kind", "position", "velocity", "block_id")}
same = all(np.array_equal(snap["box"][k], snap["stl"][k]) for k in snap["box"])
nblock = int((snap["box"]["kind"] == 2).sum())
c.check(same and nblock == 3 * 3 * 9,
        f"the STL pier gives the box pier's {nblock} block particles and, after 5 steps, the same "
        f"state bit for bit")

# --- a boundary mesh in place of the dam break's obstacle box ------------------------------
db = open(case("dambreak")).read()
write_stl(os.path.join(tmp, "obstacle.stl"), box_triangles((0.9, 0.24, 0.0), (1.02, 0.36, 0.45)),
          binary=True)
mesh_case = os.path.join(tmp, "dambreak_mesh.toml")
with open(mesh_case, "w") as f:
    f.write(re.sub(r"\[\[boundary\.box\]\]\nmin = .*\nmax = .*\nlayers = 2\n",
                   '[[boundary.mesh]]\nfile = "obstacle.stl"\n', db))
p_box = run(["info", case("dambreak")], check=False)
p_mesh = run(["info", mesh_case], check=False)
nb, nm = counts(p_box.stderr + p_box.stdout), counts(p_mesh.stderr + p_mesh.stdout)
# 4 x 4 x 15 particles either way: the box's own lattice and the domain's hold the same count.
c.check(p_mesh.returncode == 0 and nb and nm and nb == nm,
        f"the obstacle as a binary STL mesh: {nm} particles, as a box {nb}")

# --- units: a drawing in mm ------------------------------------------------------------------
write_stl(os.path.join(tmp, "obstacle_mm.stl"),
          box_triangles((900.0, 240.0, 0.0), (1020.0, 360.0, 450.0)))
mm_case = os.path.join(tmp, "dambreak_mm.toml")
with open(mm_case, "w") as f:
    f.write(open(mesh_case).read().replace('file = "obstacle.stl"',
                                           'file = "obstacle_mm.stl"\nscale = 0.001'))
p = run(["info", mm_case], check=False)
m = re.search(r"boundary\.mesh\[0\]: mesh .*obstacle_mm\.stl \(scale 0\.001\): 12 triangles, closed, "
              r"x 0\.9 to 1\.02, y 0\.24 to 0\.36, z 0 to 0\.45 m, volume 0\.00648 m\^3", p.stderr)
c.check(p.returncode == 0 and m is not None and counts(p.stderr + p.stdout) == nb,
        f"a mm drawing at scale 0.001 is reported in m and gives the same particles: "
        f"{p.stderr.splitlines()[:3]}")
# Out of the domain (forgotten scale): refused before any particle, naming the bounds.
bad = os.path.join(tmp, "dambreak_noscale.toml")
with open(bad, "w") as f:
    f.write(open(mesh_case).read().replace('file = "obstacle.stl"', 'file = "obstacle_mm.stl"'))
p = run(["info", bad], check=False)
c.check(p.returncode == 1 and "'boundary.mesh[0]' reaches beyond the domain on axis x: the mesh "
        "spans 900 to 1020 m" in p.stderr, f"an unscaled mm drawing is refused: {p.stderr[-300:]!r}")
c.done()
