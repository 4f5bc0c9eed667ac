"""The valley case's set-up (cases/valley/coarse.toml, dp = 2 m): the terrain read from
valley.asc becomes a wall `layers` particles deep under the surface with no holes; the dam is
keyed into it (no block particle under the surface or closer than dp to a terrain particle,
every one of its 5 x 2 blocks kept, some bonded to the terrain); the debris source holds the
lattice's share of the ~2e4 m3 above the terrain. Then a few steps run."""
import math
import os
import re
import sys

import h5py
import numpy as np

from common import ROOT, Checks, case, out_dir, run, run_json

sys.path.insert(0, os.path.join(ROOT, "cases", "valley"))
import make_valley as valley  # noqa: E402  (the generator's surface, exact)

c = Checks()
d = out_dir("valley_setup")
p = run(["run", case("valley", "coarse.toml"), "--out", d, "--steps", "5", "--quiet",
         "--set", "case.output_interval=1e-9"])
j = run_json(d)
dp, layers = 2.0, 2
lo = np.array([120.0, -40.0, 4.0])
with h5py.File(os.path.join(d, "particles_00000.h5")) as f:
    kind = f["kind"][:]
    pos = f["position"][:]
    bid = f["block_id"][:]
zsurf = np.vectorize(valley.elevation)


def slope(x, y, e=0.05):
    gx = (valley.elevation(x + e, y) - valley.elevation(x - e, y)) / (2 * e)
    gy = (valley.elevation(x, y + e) - valley.elevation(x, y - e)) / (2 * e)
    return math.hypot(gx, gy)


# Terrain: sabo interpolates the 2.5 m grid bilinearly; against the exact surface that differs
# by at most curvature x cell^2 / 8 (0.14 m at the rounded bed), so 0.2 m of slack.
t = pos[kind == 1]
zs = zsurf(t[:, 0], t[:, 1])
def depth_of(x, y):
    """The column's depth: layers dp sqrt(1 + |grad z|^2), and at least layers dp below the
    lowest of the four neighbouring columns' surfaces."""
    z = valley.elevation(x, y)
    step = max(z - valley.elevation(x + ox, y + oy)
               for ox, oy in ((dp, 0), (-dp, 0), (0, dp), (0, -dp)))
    return max(layers * dp * math.sqrt(1 + slope(x, y) ** 2), layers * dp + step)


depth = np.array([depth_of(x, y) for x, y in t[:, :2]])
below = zs - t[:, 2]
c.check(below.min() > -0.2 and (below - depth).max() < 0.2,
        f"{len(t)} terrain particles lie between the surface and the column's depth under it "
        f"(depth below it {below.min():.3f} to {below.max():.3f} m; excess over the layer "
        f"{(below - depth).max():.3f} m)")
# No holes: every lattice column whose surface lies inside the domain (below z = 190 m, well
# under its top) has at least `layers` particles.
cols = {}
for x, y in t[:, :2]:
    key = (round((x - lo[0]) / dp - 0.5), round((y - lo[1]) / dp - 0.5))
    cols[key] = cols.get(key, 0) + 1
short = []
for i in range(int(round(880 / dp))):
    for k in range(int(round(80 / dp))):
        x, y = lo[0] + (i + 0.5) * dp, lo[1] + (k + 0.5) * dp
        if valley.elevation(x, y) < 190 and cols.get((i, k), 0) < layers:
            short.append((x, y))
c.check(not short, f"every lattice column under z = 190 m has >= {layers} terrain particles "
                   f"({len(short)} short: {short[:3]})")

# The dam, keyed into the terrain.
b = pos[kind == 2]
c.check(sorted(set(bid[kind == 2].tolist())) == list(range(10)),
        f"all 10 blocks of the dam kept ({len(b)} particles)")
zb = zsurf(b[:, 0], b[:, 1])
c.check((b[:, 2] >= zb - 0.2).all(), f"no block particle under the surface (lowest "
                                     f"{(b[:, 2] - zb).min():+.3f} m relative to it)")
near = t[(t[:, 0] > 760) & (t[:, 0] < 782)]
dmin = min(np.sqrt(((near - x) ** 2).sum(axis=1)).min() for x in b)
c.check(dmin >= dp * (1 - 1e-6), f"no block particle closer than dp to a terrain particle "
                                 f"(closest {dmin / dp:.6f} dp)")
m = re.search(r"(\d+) bonds between its 10 blocks, (\d+) to the foundation", p.stderr)
c.check(m is not None and int(m.group(1)) > 0 and int(m.group(2)) > 0,
        f"the dam's blocks are bonded to each other and to the terrain: {m.group(0) if m else p.stderr[-300:]}")
mid = [k for k in range(10) if abs(np.mean(b[bid[kind == 2] == k][:, 1])) < 5]
c.check(len(mid) == 2, f"a mid-span column exists (blocks {mid} centred within 5 m of the axis)")

# The debris source: the lattice points of the fill box (x 200-256, y -40..40, z 120-162.4)
# at least dp above the top terrain particle of their column (which lies within dp under the
# surface, dp/2 on average). Expected: the integral of the column heights above the surface.
n_fluid = int((kind == 0).sum())
top = 120 + math.floor((162.4 - 120) / dp) * dp  # highest lattice level is top - dp/2
vol_lattice = vol_exact = 0.0
step = 0.5
for x in np.arange(200 + step / 2, 256, step):
    for y in np.arange(-40 + step / 2, 40, step):
        z = valley.elevation(x, y)
        vol_exact += max(0.0, 162.4 - z) * step * step
        vol_lattice += max(0.0, top - z) * step * step
# The lattice counts whole dp steps in each column: against the integral of the column heights
# it is off by half a step per column on average over a 56 x 80 m footprint whose wet edge
# moves by up to dp, so 8 %.
err = n_fluid * dp ** 3 / vol_lattice - 1
c.check(abs(err) < 0.08, f"debris: {n_fluid} particles = {n_fluid * dp ** 3:.0f} m3 vs "
                         f"{vol_lattice:.0f} m3 for the lattice ({100 * err:+.1f} %); "
                         f"{vol_exact:.0f} m3 above the terrain in the source box")
c.check(1.5e4 < vol_exact < 2.5e4, f"the source holds about 2e4 m3 ({vol_exact:.0f})")
c.check(j["status"] == "completed" and j["steps"] == 5, f"5 steps ran ({j['status']})")
c.done()
