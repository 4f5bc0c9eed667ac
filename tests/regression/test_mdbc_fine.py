"""mDBC walls at dp 0.01 (label long: about 3 minutes on 2 threads): the still tank
(cases/still_tank/mdbc.toml, its default 3 layers of wall particles) keeps its water at rest for
1 s, its first fluid layer never nearer a wall's surface than 0.3 dp (0.5 dp is the lattice's
spacing from a wall; the settled column's side layer comes to 0.38 dp), and the bottom probe
reads within 1 % of rho0 g H (the issue's bound; -0.0 % measured, DBC -0.3 %). Break tried:
with 2 layers (boundary.layers = 2) the bottom edges creep in and the water is in the floor at
0.9 s, failing both the approach and the probe."""
import glob

import h5py

from common import Checks, case, out_dir, run, run_json, series

c = Checks()
dp, H, g, rho0 = 0.01, 0.3, 9.81, 1000.0
d = out_dir("mdbc_fine")
run(["run", case("still_tank", "mdbc.toml"), "--out", d, "--quiet", "--threads", "2",
     "--set", f"sph.dp={dp}"])
r = run_json(d)
nearest = []
for fn in sorted(glob.glob(f"{d}/particles_*.h5")):
    with h5py.File(fn) as f:
        x = f["position"][:][f["kind"][:] == 0]
    nearest.append(min(x[:, 2].min(), x[:, 0].min(), x[:, 1].min(), 0.2 - x[:, 0].max(),
                       0.2 - x[:, 1].max()) / dp)
c.check(r["excluded_particles"] == 0 and min(nearest) > 0.3,
        "nearest approach to a wall's surface per snapshot (dp): " + " ".join(f"{v:.2f}" for v in nearest))
p = series(f"{d}/probes.csv")["p_bottom_pressure_Pa"][-1]
err = p / (rho0 * g * H) - 1
c.check(abs(err) < 0.01, f"bottom pressure {p:.1f} Pa, {100 * err:+.2f} % of rho0 g H (within 1 %)")
c.done()
