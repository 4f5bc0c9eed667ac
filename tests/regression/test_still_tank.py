"""Still tank: after 1 s at rest, max |v| < 2 % of sqrt(g H), bottom pressure within 5 % of
rho0 g H, and no particle leaves the tank (PHYSICS.md §1-2, issue acceptance). The height probe
(the water level: where the fluid fraction falls to 0.5) reads the volume-based depth, fluid
particle count x dp^3 / plan area, within 0.01 dp at t = 0 and 0.1 dp after 1 s (why: beside
the checks). Break tried: the level's threshold 0.4 instead of 0.5 reads 0.3044 m at t = 0
(+0.22 dp) and fails both."""
import math
import re

import h5py
import numpy as np

from common import Checks, case, out_dir, run, run_json, series

c = Checks()
d = out_dir("still_tank")
run(["run", case("still_tank"), "--out", d, "--quiet"])
r = run_json(d)
H, g, rho0 = 0.3, 9.81, 1000.0
c.check(r["status"] == "completed" and abs(r["simulated_time"] - 1.0) < 1e-9, "ran to t = 1 s")
with h5py.File(f"{d}/particles_{10:05d}.h5") as f:
    c.check(abs(f.attrs["time"] - 1.0) < 1e-9, "last snapshot at t = 1 s")
    kind = f["kind"][:]
    v = f["velocity"][:][kind == 0]
    x = f["position"][:][kind == 0]
vmax = np.linalg.norm(v, axis=1).max()
ref = math.sqrt(g * H)
# 2 % of the long-wave speed: the acceptance bound for a column that must stay at rest.
c.check(vmax < 0.02 * ref, f"max |v| = {vmax:.4g} m/s < 2 % of sqrt(gH) = {0.02 * ref:.4g}")
s = series(f"{d}/probes.csv")
p_bottom = s["p_bottom_pressure_Pa"][-1]
# 5 %: the interpolation point sits at the floor, half a particle below the first fluid layer.
c.check(abs(p_bottom - rho0 * g * H) < 0.05 * rho0 * g * H,
        f"bottom pressure {p_bottom:.1f} Pa within 5 % of rho0 g H = {rho0 * g * H:.1f} Pa")
# The level against the volume-based depth, N dp^3 / A. At t = 0 the fill is a lattice: the
# level of a lattice's layer is within 0.0014 dp of its depth (the kernel's lattice sum,
# tests/unit/test_probes.cpp), and the hydrostatic initial densities make the volumes within
# the kernel's reach of the surface 0.2 % smaller than dp^3 (0.002 dp lower): 0.01 dp. After
# 1 s the column has settled from its lattice against the walls' boundary particles (its
# bottom layer 0.17 dp lower, the columns by the walls 0.05 dp closer to them) and its surface
# with it: it reads 0.045 dp high; 0.1 dp allows twice that, and is a fifth of the top
# particle's dp/2 (the old height probe's resolution).
dp, area = 0.02, 0.2 * 0.2
depth = r["initial_particles"]["fluid"] * dp**3 / area
level = s["surface_height_m"]
c.check(abs(level[0] - depth) < 0.01 * dp,
        f"level at t = 0: {level[0]:.5f} m vs the volume-based depth {depth:.5f} m (within 0.01 dp)")
c.check(abs(level[-1] - depth) < 0.1 * dp,
        f"level at t = 1 s: {level[-1]:.5f} m vs the volume-based depth {depth:.5f} m (within 0.1 dp)")
inside = (x[:, 0] > 0) & (x[:, 0] < 0.2) & (x[:, 1] > 0) & (x[:, 1] < 0.2) & (x[:, 2] > 0)
c.check(bool(inside.all()) and r["excluded_particles"] == 0 and len(x) == r["initial_particles"]["fluid"],
        f"no particle left the tank ({len(x)} fluid inside, {r['excluded_particles']} excluded)")

# `sabo info` estimates the steps from a short calibration: a column at rest keeps its acoustic
# step, so the estimate must be within 10 % of the steps the run took (a flow that speeds up
# would take more than estimated; this one does not).
p = run(["info", case("still_tank"), "--calibrate", "20"])
m = re.search(r"calibration: (\d+) steps on \d+ threads, ([\d.e+-]+) s a step .*\n"
              r"estimate: about (\d+) steps and (.+) of wall time to t = 1 s, (\d+) MB peak memory",
              p.stdout)
c.check(m is not None and int(m.group(1)) == 20, f"info reports a calibration: {p.stdout[-400:]!r}")
if m:
    est = int(m.group(3))
    c.check(abs(est - r["steps"]) <= 0.1 * r["steps"],
            f"info's estimate {est} steps against the run's {r['steps']} (within 10 %)")
c.done()
