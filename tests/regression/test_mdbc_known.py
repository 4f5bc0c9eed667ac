"""known_failure: what issue 23 asks of mDBC walls and they do not yet do (README, "Walls: DBC
and mDBC"); `ctest -L known_failure -V` shows the figures.

1. The still tank's bottom pressure within 1 % of rho0 g H (dp 0.02). The probe (a Shepard
   average of the fluid's pressure at the floor, as in test_still_tank.py) reads -2.9 % with
   DBC and -2.0 % with mDBC (its default 3 layers; at dp 0.01 mDBC reads -0.0 %, DBC -0.3 %:
   test_mdbc_fine.py). The fluid's own pressure is about 2 % high with either wall
   (fitted over the column's middle and extrapolated to the floor, +1.9 % with DBC; its
   gradient 2 % steeper than rho0 g), and the probe's one-sided average sits below it: which
   "bottom pressure" the 1 % is meant for is the decision this check waits on.
"""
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

c.done()
