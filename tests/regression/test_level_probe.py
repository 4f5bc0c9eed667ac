"""Water-level gauges under spray (issue 21 §4): a height probe reads where the kernel-interpolated
fluid fraction falls to 0.5, a top probe the highest fluid particle (the height probe before).

- Drops over still water (the still tank with three single-particle fills 4-5 dp over its
  surface, near the gauge): the height probe reads the volume-based depth, particle count x dp^3
  / plan area, within 0.05 dp (why: beside the check); the top probe reads the highest drop.
  Six more drops fall out of the domain beside the tank: no probe reads one after the step that
  excluded it.
- The quasi-2D dam break (cases/dambreak/slab.toml) with a row of height and top probes along
  the tank, sampled with a snapshot every 0.01 s to 0.65 s:
  * every reading equals an independent recomputation from the snapshot of the same instant
    (numpy, every particle's every periodic image, no cell list): the probes found the particles
    at their current positions;
  * where the surge throws spray over the water (the top probe 5 dp or more over the level, and
    the fraction above the level nowhere back at 0.5: droplets, not a second body of water), the
    level is within 1.5 dp of the column-integrated depth below the spray (the fluid volume per
    plan area in a prism around the gauge, stacked on the column's lowest particle), while the
    top probe reads 5 to 25 dp higher. At least five such instants must occur.
Deliberate breaks tried, each failed here: the probes reading the engine's cell list as the
last step left it (re-binned only before the first step has binned it) read four of the six
falling drops once after the step that excluded them; not re-binned at all, every run with a
probe crashes at t = 0 (the list is empty then); the height probe computed as the top probe reads
0.408 m for the 0.300 m of still water and differs from the recomputation at the dam break.
"""
import csv
import glob
import math
import os

import h5py
import numpy as np

from common import Checks, case, out_dir, run, run_json, series

c = Checks()


def variant(name, base, extra):
    """The case `base` with `extra` appended, written into the output folder."""
    d = out_dir("level_probe_" + name)
    os.makedirs(d, exist_ok=True)
    with open(base) as f:
        text = f.read()
    path = os.path.join(d, "case.toml")
    with open(path, "w") as f:
        f.write(text + extra)
    return d, path


def probe(name, kind, x, y):
    return f'\n[[probe]]\nname = "{name}"\ntype = "{kind}"\nposition = [{x}, {y}, 0.0]\n'


# --- Drops over still water ------------------------------------------------------------------
# The still tank (0.2 x 0.2 m, 0.3 m deep, dp 0.02) and three drops (a one-particle fill each)
# at 0.39 to 0.41 m, within h = 0.035 m of the gauge at the tank's centre; they fall 0.09 m in
# 0.135 s, so at 0.05 s they are still 3.5 dp or more over the surface, beyond the kernel's reach
# 2h = 3.46 dp of it. Six more drops fall beside the tank, each under a top probe of its own,
# out of the domain's floor (z = -0.1) at about 0.14 s, a few steps apart; the probes sample
# after every step.
FALLING = [(0.28, 0.02 + 0.04 * k, 0.0037 * k) for k in range(6)]
drops = ""
for x, y, z in [(0.10, 0.10, 0.38), (0.12, 0.10, 0.40), (0.10, 0.08, 0.39)] + FALLING:
    drops += f"\n[[fluid.box]]\nmin = [{x - 0.01}, {y - 0.01}, {z}]\nmax = [{x + 0.01}, {y + 0.01}, {z + 0.02}]\n"
# The drops raise the fills' highest point and with it the rule's c0 (and the initial
# densities): the run takes the still tank's own c0, so that its water is the still tank's.
d0 = out_dir("level_probe_still")
run(["run", case("still_tank"), "--out", d0, "--quiet", "--end-time", "0.05"])
c0 = run_json(d0)["metrics"]["sph"]["c0"]
d, path = variant("drops", case("still_tank"),
                  drops + probe("drop_top", "top", 0.1, 0.1) +
                  "".join(probe(f"fall{k}", "top", x, y) for k, (x, y, z) in enumerate(FALLING)))
run(["run", path, "--out", d, "--quiet", "--end-time", "0.16", "--set", f"sph.c0={c0!r}",
     "--set", "case.sample_interval=1e-6"])
with h5py.File(f"{d}/particles_00000.h5") as f:
    x0 = f["position"][:][f["kind"][:] == 0]
dp, area = 0.02, 0.2 * 0.2
in_tank = (x0[:, 0] < 0.2) & (x0[:, 2] < 0.3)
n_water = int(np.sum(in_tank))
depth = n_water * dp**3 / area
s = series(f"{d}/probes.csv")
c.check(len(x0) - n_water == 9 and n_water == 1500,
        f"drops: 1500 water particles and 9 drops ({len(x0) - n_water})")
k = int(np.argmin(np.abs(np.array(s["time_s"]) - 0.05)))
level, top = s["surface_height_m"][k], s["drop_top_top_m"][k]
# 0.05 dp: the level of a lattice's layer is within 0.0014 dp of its depth (the kernel's lattice
# sum, tests/unit/test_probes.cpp), the hydrostatic initial densities make the volumes near the
# surface 0.2 % smaller than dp^3 (0.002 dp lower), and the column, released from the lattice,
# rings acoustically: the still tank's level moves by up to 0.025 dp over its first 0.1 s
# (0.01 dp at 0.05 s here, where the drops' speed in the CFL limit shifts the steps).
c.check(abs(level - depth) < 0.05 * dp,
        f"drops: level {level:.5f} m at t = {s['time_s'][k]:.4f} s vs the volume-based depth "
        f"{depth:.5f} m (within 0.05 dp)")
c.check(top > 0.38, f"drops: the top probe reads a drop, {top:.3f} m (the water is {depth:.3f} m)")
# A drop that leaves the domain (the walls push them out through x = 0.3) is excluded in the
# half-step that moved it out, and no probe may see it after that step: each falling drop's
# probe reads it up to the sample before, then nothing. (Through the cell list as the step left
# it, a probe sees a drop the corrector moved out once more: the corrector's binning, before its
# exclusion, holds it in a fluid slot until the next step bins again.)
with h5py.File(f"{d}/excluded.h5") as f:
    gone_t, gone_y = f["time"][:], f["position"][:][:, 1]
t_rows = np.array(s["time_s"])
clean = len(gone_t) == len(FALLING)
for k, (x, y, z) in enumerate(FALLING):
    fall = np.array(s[f"fall{k}_top_m"])
    hit = np.nonzero(np.abs(gone_y - y) < 0.015)[0]
    if len(hit) != 1:
        clean = False
        continue
    # The rows sampled after the excluding step, which started at gone_t (probes.csv keeps 9
    # significant digits; a step is 4e-4 s).
    after = t_rows > gone_t[hit[0]] + 1e-7
    clean &= bool(np.all(np.isnan(fall[after])) and np.all(np.isfinite(fall[~after])))
c.check(clean, f"drops: {len(gone_t)} of the {len(FALLING)} falling drops excluded; each probe read "
        "its drop up to the step that excluded it and nothing after")

# --- The quasi-2D dam break ------------------------------------------------------------------
DP, LY = 0.02, 0.08
H = math.sqrt(3) * DP  # coefh = 1
R = 2 * H
GAUGES = [round(0.05 * k, 2) for k in range(1, 32)]
extra = "".join(probe(f"g{k}", "height", x, 0.04) + probe(f"g{k}t", "top", x, 0.04)
                for k, x in enumerate(GAUGES))
d, path = variant("slab", case("dambreak", "slab.toml"), extra)
run(["run", path, "--out", d, "--quiet", "--threads", "2"])


def wendland(r):
    q = r / H
    t = np.clip(1 - q / 2, 0, None)
    return 21 / (16 * np.pi * H**3) * t**4 * (2 * q + 1) * (q < 2)


def recompute(x, vol, gx, gy):
    """(level, top, fraction profile (z, f)) at (gx, gy) from every particle's every y image."""
    best_top, near = -np.inf, []
    for shift in (-LY, 0.0, LY):
        dx, dy = gx - x[:, 0], gy - (x[:, 1] + shift)
        rh2 = dx * dx + dy * dy
        m = rh2 < R * R
        near.append((x[m, 2], rh2[m], vol[m]))
        t = rh2 < H * H
        if t.any():
            best_top = max(best_top, float((x[t, 2] + 0.5 * DP).max()))
    z = np.concatenate([n[0] for n in near])
    rh2 = np.concatenate([n[1] for n in near])
    v = np.concatenate([n[2] for n in near])
    top = best_top if np.isfinite(best_top) else math.nan
    if len(z) == 0:
        return math.nan, top, (np.zeros(0), np.zeros(0))
    dz = DP / 4
    k = np.arange(max(0, math.ceil((z.min() - R) / dz)), math.floor((z.max() + R) / dz) + 2)
    zs = k * dz  # the probe's samples: base (0) + k dz
    f = (v[None, :] * wendland(np.sqrt(rh2[None, :] + (z[None, :] - zs[:, None])**2))).sum(axis=1)
    wet = np.nonzero(f >= 0.5)[0]
    if len(wet) == 0:
        return math.nan, top, (zs, f)
    i = wet[0]
    while i + 1 < len(f) and f[i + 1] >= 0.5:
        i += 1
    if i + 1 == len(f):
        return zs[i], top, (zs, f)
    return zs[i] + (f[i] - 0.5) / (f[i] - f[i + 1]) * dz, top, (zs, f)


with open(f"{d}/probes.csv") as f:
    rows = list(csv.DictReader(f))
row_times = np.array([float(r["time_s"]) for r in rows])
snaps = sorted(glob.glob(f"{d}/particles_*.h5"))
worst, compared, wet_readings, spray = 0.0, 0, 0, []
for sp in snaps:
    with h5py.File(sp) as f:
        t = float(f.attrs["time"])
        kind = f["kind"][:]
        x = f["position"][:][kind == 0]
        vol = 1000.0 * DP**3 / f["density"][:][kind == 0].astype(np.float64)
    # The row sampled after the same step (probes.csv keeps 9 significant digits).
    i = int(np.argmin(np.abs(row_times - t)))
    if abs(row_times[i] - t) > 1e-8:
        continue
    r = rows[i]
    for k, gx in enumerate(GAUGES):
        level, top, (zs, frac) = recompute(x, vol, gx, 0.04)
        got_l, got_t = float(r[f"g{k}_height_m"]), float(r[f"g{k}t_top_m"])
        compared += 1
        for a, b in ((got_l, level), (got_t, top)):
            if math.isnan(a) != math.isnan(b):
                worst = math.inf
            elif not math.isnan(a):
                worst = max(worst, abs(a - b))
        if math.isnan(got_l):
            continue
        wet_readings += 1
        above = frac[zs > got_l]
        if got_t - got_l < 5 * DP or (above >= 0.5).any():
            continue
        # Spray over the water: the column-integrated depth of the water below it, the fluid
        # volume per plan area in a prism 4 dp long (the slab's width across), up to 2h over
        # the level (the kernel's reach: the water the level sees), stacked on the prism's
        # lowest particle (the wall boundary holds a fast flow about a particle off the floor,
        # a gap that is no water).
        m = np.abs(x[:, 0] - gx) < 2 * DP
        below = m & (x[:, 2] < got_l + R)
        col = x[m, 2].min() - 0.5 * DP + vol[below].sum() / (4 * DP * LY)
        spray.append((t, gx, got_l, got_t, col))
# 1e-9 m: the recomputation sums the same terms in another order (round-off ~1e-16 of ~1), and
# the crossing is linear in the two sums it interpolates between.
c.check(compared == 31 * 66 and wet_readings > 500 and worst < 1e-9,
        f"slab: {compared} readings ({wet_readings} wet levels) equal the recomputation from the "
        f"snapshots (largest difference {worst:.2e} m)")
print("| t (s) | x (m) | level (m) | top (m) | column depth (m) | level - column (dp) |")
for t, gx, lv, tp, col in spray:
    print(f"| {t:.3f} | {gx:.2f} | {lv:.4f} | {tp:.4f} | {col:.4f} | {(lv - col) / DP:+.2f} |")
# 1.5 dp: over all 1380 wet readings of this run, spray or not, 80 % of the levels lie within
# -0.8 and +0.5 dp of the column depth (a fast flow's loose packing, the noise of the lowest
# particle, the prism's 4 dp against the kernel's 2h around the line); the outliers are columns
# with an overturning jet or entrained air, which the spray readings exclude.
off = [abs(lv - col) / DP for t, gx, lv, tp, col in spray]
c.check(len(spray) >= 5 and max(off) < 1.5,
        f"slab: at {len(spray)} spray readings (>= 5) the level is within 1.5 dp of the column "
        f"depth (largest {max(off, default=math.nan):.2f} dp)")
fooled = [(tp - col) / DP for t, gx, lv, tp, col in spray]
c.check(len(fooled) >= 5 and min(fooled) > 3.5,
        f"slab: the top probe reads {min(fooled, default=math.nan):.1f} to "
        f"{max(fooled, default=math.nan):.1f} dp over the column depth there")
c.done()
