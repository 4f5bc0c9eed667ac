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
mp = m["particle_mass"]
c.check(m["initial"] == n0 * mp and m["final"] == n1 * mp and m["excluded"] == ex * mp,
        f"mass: initial {m['initial']} = {n0} m, final {m['final']} = {n1} m, excluded {m['excluded']} = {ex} m")
# excluded.h5 lists each one once, as having left the domain (reason 3), below the tank.
with h5py.File(os.path.join(d, "excluded.h5")) as h:
    ids, why, z = h["id"][()], h["reason"][()], h["position"][()][:, 2]
c.check(len(ids) == ex and len(np.unique(ids)) == ex and (why == 3).all() and (z < 0).all(),
        f"excluded.h5: {len(ids)} rows, distinct ids, all 'left the domain' below z = 0")
c.done()
