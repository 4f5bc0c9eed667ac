"""known_failure: what issue 23 asks of mDBC walls and they do not yet do (README, "Walls: DBC
and mDBC"); `ctest -L known_failure -V` shows the figures.

1. The still tank's bottom pressure within 1 % of rho0 g H (dp 0.02). The probe (a Shepard
   average of the fluid's pressure at the floor, as in test_still_tank.py) reads -2.9 % with
   DBC and -1.05 % with mDBC. The fluid's own pressure is about 2 % high with either wall
   (fitted over the column's middle and extrapolated to the floor, +1.9 % with DBC; its
   gradient 2 % steeper than rho0 g), and the probe's one-sided average sits below it: which
   "bottom pressure" the 1 % is meant for is the decision this check waits on.
2. The still tank at dp 0.01 stays in its tank. With mDBC the first fluid particles at the
   bottom edges creep towards the corner from 0.3 s and pass into the floor at 0.9 s (a
   periodic floor without edges stays put): at rest the penetration control has no approach
   speed to act on, and the extrapolated density no memory of the creep, which DBC's
   integrated one has.
"""
import glob

import h5py
import numpy as np

from common import Checks, case, out_dir, run, series

c = Checks()
H, g, rho0 = 0.3, 9.81, 1000.0
for cond in ("dbc", "mdbc"):
    d = out_dir(f"mdbc_known_tank_{cond}")
    run(["run", case("still_tank"), "--out", d, "--quiet", "--set", f"boundary.condition={cond}"])
    p = series(f"{d}/probes.csv")["p_bottom_pressure_Pa"][-1]
    err = p / (rho0 * g * H) - 1
    if cond == "mdbc":
        # The bound.
        c.check(abs(err) < 0.01, f"mDBC bottom pressure {p:.1f} Pa, {100 * err:+.2f} % of rho0 g H (within 1 %)")
    else:
        print(f"DBC bottom pressure {p:.1f} Pa, {100 * err:+.2f} % of rho0 g H")

d = out_dir("mdbc_known_tank_fine")
run(["run", case("still_tank", "mdbc.toml"), "--out", d, "--quiet", "--set", "sph.dp=0.01"])
lowest = []
for fn in sorted(glob.glob(f"{d}/particles_*.h5")):
    with h5py.File(fn) as f:
        x = f["position"][:][f["kind"][:] == 0]
    lowest.append(min(x[:, 2].min(), x[:, 0].min(), x[:, 1].min(), 0.2 - x[:, 0].max(), 0.2 - x[:, 1].max()))
dp = 0.01
c.check(min(lowest) > 0, "still tank at dp 0.01: the fluid's nearest approach to a wall's surface, per "
        "snapshot (dp): " + " ".join(f"{v / dp:.2f}" for v in lowest))
c.done()
