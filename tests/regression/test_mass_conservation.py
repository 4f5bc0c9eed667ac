"""Mass is conserved exactly (particle count x mass) and excluded particles are counted: water
falls through a tank with no floor and leaves the domain."""
import os

import h5py
import numpy as np

from common import Checks, case, out_dir, run, run_json

c = Checks()
d = out_dir("mass_conservation")
text = open(case("still_tank")).read().replace('max = [0.2, 0.2, 0.4]', 'max = [0.2, 0.2, 0.4]\nwalls = ["x-", "x+", "y-", "y+"]')
path = d + "_case.toml"
open(path, "w").write(text)
# Most of the water leaves on purpose: no limit on the excluded share.
run(["run", path, "--out", d, "--quiet", "--end-time", "0.3", "--set", "case.max_excluded_fraction=1"])
r = run_json(d)
m = r["metrics"]["fluid_mass"]
n0, n1, ex = r["initial_particles"]["fluid"], r["particles"]["fluid"], r["excluded_particles"]
c.check(ex > 0, f"{ex} particles left the domain and were excluded")
c.check(n1 + ex == n0, f"count: {n1} kept + {ex} excluded == {n0} initial")
# Exact: every particle has the same mass, so mass is count x m with no round-off drift.
# The mass against what the files hold, not against the counters it is computed from: the
# fluid particles of the first and the last snapshot, each of mass rho0 dp^3 from the case
# (PHYSICS.md §4), and the rows of excluded.h5. Break tried: run.json's initial mass from the
# particle mass rounded to float fails it (12.0000006 kg for 1500 x 0.008 kg).
import glob
import tomllib

with open(case("still_tank"), "rb") as f:
    cfg = tomllib.load(f)
mp = cfg["fluid"]["rho0"] * cfg["sph"]["dp"] ** 3
snaps = sorted(glob.glob(os.path.join(d, "particles_*.h5")))
with h5py.File(snaps[0]) as h:
    f0 = int(np.sum(h["kind"][()] == 0))
with h5py.File(snaps[-1]) as h:
    f1 = int(np.sum(h["kind"][()] == 0))
with h5py.File(os.path.join(d, "excluded.h5")) as h:
    fx = int(h["id"].shape[0])
c.check(f0 == n0 and f1 + fx == f0, f"files: {f0} fluid at t = 0, {f1} in the last snapshot + "
        f"{fx} rows of excluded.h5")
close = lambda a, b: abs(a - b) <= 1e-12 * abs(b)  # one rounding of a product of doubles
c.check(close(m["initial"], f0 * mp) and close(m["final"], f1 * mp) and close(m["excluded"], fx * mp),
        f"mass: initial {m['initial']:.9g} kg = {f0} x {mp:.6g}, final {m['final']:.9g} = {f1} x, "
        f"excluded {m['excluded']:.9g} = {fx} x (rho0 dp^3 from the case)")
# excluded.h5 lists each one once, as having left the domain (reason 3), below the tank.
with h5py.File(os.path.join(d, "excluded.h5")) as h:
    ids, why, z = h["id"][()], h["reason"][()], h["position"][()][:, 2]
c.check(len(ids) == ex and len(np.unique(ids)) == ex and (why == 3).all() and (z < 0).all(),
        f"excluded.h5: {len(ids)} rows, distinct ids, all 'left the domain' below z = 0")
c.done()
