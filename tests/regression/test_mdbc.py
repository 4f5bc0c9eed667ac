"""mDBC walls (boundary.condition = "mdbc", PHYSICS.md §2) on the still tank at dp 0.02
(cases/still_tank/mdbc.toml), 1 s at rest:
- the walls' density is what the method says: recomputed from the snapshot by an independent
  implementation (mdbc_reference.py: double precision, every fluid particle, no cell list), it
  matches sabo's to 0.01 kg/m^3 (why: beside the check); break tried: with the gradient term
  left out of the extrapolation (rho_b = rho_g) the water leaks through the floor, 10 % of it
  by 0.95 s, and the run stops;
- the water stays at rest in the tank (max |v| < 2 % of sqrt(g H), nothing leaves), and the
  first fluid layer sits at most 0.6 dp from the floor and the side walls (the issue's "no gap
  larger than 0.6 dp"; 0.5 dp is the lattice's own spacing from a wall);
- run.json reports how the walls' density was found (corrected or Shepard);
- the same bits for 1 and 2 threads and after a restart;
- in the dam break (cases/dambreak/case.toml, dp 0.03, 1.5 s) no fluid particle is ever more
  than 0.3 dp inside a wall, as with DBC. Break tried: without the penetration control
  (boundary.mdbc_penetration = false, 2 layers) up to 227 are, and the check fails.
The issue's 1 % bottom-pressure bound at dp 0.02 is in test_mdbc_known.py (known_failure), the
still tank at dp 0.01 in test_mdbc_fine.py (long): README, "Walls: DBC and mDBC"."""
import glob
import math

import h5py
import numpy as np

from common import Checks, case, out_dir, run, run_json, series
from mdbc_reference import wall_density

c = Checks()
d = out_dir("mdbc")
run(["run", case("still_tank", "mdbc.toml"), "--out", d, "--quiet"])
r = run_json(d)
dp, H, g, rho0 = 0.02, 0.3, 9.81, 1000.0
c.check(r["status"] == "completed", "ran to the end")
m = r["metrics"].get("mdbc", {})
c.check(m.get("corrected", 0) > 0 and 0 <= m.get("shepard_fraction", -1) < 0.5,
        f"run.json's mdbc counts: {m}")

with h5py.File(f"{d}/particles_{10:05d}.h5") as f:
    kind = f["kind"][:]
    x = f["position"][:]
    v = f["velocity"][:]
    rho = f["density"][:]
idx, ref = wall_density(x, rho, kind, dp, rho0, lo=(0, 0, 0), hi=(0.2, 0.2, 0.4))
diff = np.abs(rho[idx] - ref)
# The snapshot's wall densities were computed at the start of the last step, from the fluid as
# it stood then; the reference uses the fluid at the end of it. Over one step (dt 4e-4 s) the
# water at rest moves by under 1e-5 m and its density by far less than 1e-3 kg/m^3; float
# densities carry 6e-5 kg/m^3. 0.01 kg/m^3 allows both many times over, and is 1/60 of what
# leaving out the gradient term changes (rho0 g dp / c0^2 = 0.67 kg/m^3 at the first layer).
c.check(len(idx) > 500 and diff.max() < 0.01,
        f"wall densities match the reference over {len(idx)} walls: largest difference "
        f"{diff.max():.2e} kg/m^3 (bound 0.01)")

fl = kind == 0
vmax = np.linalg.norm(v[fl], axis=1).max()
c.check(vmax < 0.02 * math.sqrt(g * H), f"max |v| = {vmax:.4g} m/s < 2 % of sqrt(gH)")
xf = x[fl]
inside = (xf[:, 0] > 0) & (xf[:, 0] < 0.2) & (xf[:, 1] > 0) & (xf[:, 1] < 0.2) & (xf[:, 2] > 0)
c.check(bool(inside.all()) and r["excluded_particles"] == 0,
        f"no particle left the tank ({int((~inside).sum())} outside, {r['excluded_particles']} excluded)")
# The first layer: the particles nearer a wall than dp, their mean distance from it.
for axis, name in ((2, "floor"), (0, "side wall x-"), (1, "side wall y-")):
    first = xf[:, axis][xf[:, axis] < dp]
    gap = first.mean() / dp
    c.check(len(first) > 50 and gap <= 0.6, f"first layer {gap:.3f} dp from the {name} (at most 0.6)")
s = series(f"{d}/probes.csv")
print(f"bottom pressure probe {s['p_bottom_pressure_Pa'][-1]:.1f} Pa, rho0 g H {rho0 * g * H:.1f} Pa "
      f"({100 * (s['p_bottom_pressure_Pa'][-1] / (rho0 * g * H) - 1):+.2f} %)")

# The dam break: fluid more than 0.3 dp inside the tank's walls or the obstacle, in any snapshot.
dp = 0.03
d = out_dir("mdbc_dambreak")
# Three layers, as mDBC needs at coefh 1 (the case's own 2 are DBC's).
run(["run", case("dambreak"), "--out", d, "--quiet", "--set", "boundary.condition=mdbc",
     "--set", "boundary.layers=3", "--set", "boundary.box[0].layers=3"])
worst = 0
for fn in sorted(glob.glob(f"{d}/particles_*.h5")):
    with h5py.File(fn) as f:
        xf = f["position"][:][f["kind"][:] == 0]
    e = 0.3 * dp
    out_tank = ((xf[:, :2] < -e) | (xf[:, :2] > np.array([1.6, 0.67]) + e)).any(1) | (xf[:, 2] < -e)
    in_obstacle = ((xf > np.array([0.9, 0.24, 0.0]) + e) & (xf < np.array([1.02, 0.36, 0.45]) - e)).all(1)
    worst = max(worst, int((out_tank | in_obstacle).sum()))
c.check(worst == 0 and run_json(d)["excluded_particles"] == 0,
        f"dam break: at most {worst} fluid particles inside the walls in a snapshot, "
        f"{run_json(d)['excluded_particles']} excluded (none allowed)")

# Determinism: the same bits on 1 and 2 threads, and after a restart (200 steps against 100 +
# 100 from the checkpoint: the walls' densities, velocities and the node's counters with it).
def last_snapshot(d):
    with h5py.File(sorted(glob.glob(f"{d}/particles_*.h5"))[-1]) as f:
        return {k: f[k][:] for k in f.keys() if isinstance(f[k], h5py.Dataset)}


mdbc = case("still_tank", "mdbc.toml")
runs = {}
for name, args in (("t1", ["--threads", "1", "--steps", "200"]),
                   ("t2", ["--threads", "2", "--steps", "200"]),
                   ("half", ["--threads", "2", "--steps", "100"])):
    runs[name] = out_dir(f"mdbc_{name}")
    run(["run", mdbc, "--out", runs[name], "--quiet"] + args)
resumed = out_dir("mdbc_resumed")
run(["run", mdbc, "--resume", f"{runs['half']}/checkpoint.h5", "--out", resumed, "--quiet",
     "--threads", "2", "--steps", "100"])
a, b, r = last_snapshot(runs["t1"]), last_snapshot(runs["t2"]), last_snapshot(resumed)
c.check(all(np.array_equal(a[k], b[k]) for k in a), "1 and 2 threads: the same bits")
c.check(all(np.array_equal(b[k], r[k]) for k in b)
        and run_json(resumed)["metrics"]["mdbc"] == run_json(runs["t2"])["metrics"]["mdbc"],
        "restarted at step 100: the same bits and counts at step 200")
c.done()
