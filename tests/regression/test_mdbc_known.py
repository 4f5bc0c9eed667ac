"""known_failure: what issue 23 asks of mDBC walls and they do not yet do (README, "Walls: DBC
and mDBC"); `ctest -L known_failure -V` shows the figures.

1. The still tank's bottom pressure within 1 % of rho0 g H. The probe (a Shepard average of
   the fluid's pressure at the floor, as in test_still_tank.py) reads -2.9 % with DBC and
   -2.3 % with mDBC at dp 0.02. The fluid's own pressure is what keeps it from 1 %: fitted over
   the column's middle and extrapolated to the floor it is +1.9 % (DBC) and +2.4 % (mDBC) of
   rho0 g H, its gradient 2 % steeper than rho0 g, with either wall; the probe's one-sided
   average then sits below it. Which "bottom pressure" the 1 % is meant for is the decision
   this check waits on.
2. No fluid passes into the walls in the dam break (cases/dambreak/case.toml, dp 0.03): with
   DBC no particle is ever more than 0.3 dp inside a wall; with mDBC up to 227 are (from
   0.6 s on), where the water is pressed onto a wall (the obstacle's base first, later the open
   floor where the splash falls back): the extrapolated density has no memory of an approach,
   as DBC's integrated one has. The still tank at dp 0.01 shows the same at rest: particles at its bottom edges
   creep into the floor from 0.3 s on and leak by 0.7 s.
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

dp = 0.03
obstacle = ((0.9, 0.24, 0.0), (1.02, 0.36, 0.45))
tank = ((0.0, 0.0, 0.0), (1.6, 0.67, 0.4))
for cond in ("dbc", "mdbc"):
    d = out_dir(f"mdbc_known_dambreak_{cond}")
    run(["run", case("dambreak"), "--out", d, "--quiet", "--set", f"boundary.condition={cond}"])
    worst = 0
    for fn in sorted(glob.glob(f"{d}/particles_*.h5")):
        with h5py.File(fn) as f:
            x = f["position"][:][f["kind"][:] == 0]
        e = 0.3 * dp  # deeper than this into a wall's material: inside it
        lo, hi = np.array(tank[0]), np.array(tank[1])
        out_tank = ((x[:, :2] < lo[:2] - e) | (x[:, :2] > hi[:2] + e)).any(1) | (x[:, 2] < lo[2] - e)
        olo, ohi = np.array(obstacle[0]), np.array(obstacle[1])
        in_obst = ((x > olo + e) & (x < ohi - e)).all(1)
        worst = max(worst, int((out_tank | in_obst).sum()))
    if cond == "mdbc":
        c.check(worst == 0, f"mDBC dam break: at most {worst} fluid particles inside the walls in a snapshot (none allowed)")
    else:
        print(f"DBC dam break: at most {worst} fluid particles inside the walls in a snapshot")
c.done()
