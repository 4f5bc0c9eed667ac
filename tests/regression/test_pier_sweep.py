"""`sabo sweep --bisect` on the coarse pier (cases/pier/coarse.toml): bisecting bonds.alpha
between 0.4 and 1.0 against 'broken_bonds > 0' finds a threshold interval no wider than 0.05,
and the runs at its two ends disagree on the criterion. Labelled `long` (six runs, about 15
minutes on 2 cores): `ctest -L long`."""
import csv
import os

from common import Checks, case, out_dir, run, run_json

c = Checks()
d = out_dir("pier_sweep")
p = run(["sweep", case("pier", "coarse.toml"), "--param", "bonds.alpha", "--bisect", "0.4:1.0",
         "--tol", "0.05", "--criterion", "broken_bonds > 0", "--out", d, "--threads", "2"])
print(p.stdout)
rows = list(csv.DictReader(open(os.path.join(d, "sweep.csv"))))
lo_row = max((r for r in rows if r["criterion"] == "1"), key=lambda r: float(r["value"]))
hi_row = min((r for r in rows if r["criterion"] == "0"), key=lambda r: float(r["value"]))
lo, hi = float(lo_row["value"]), float(hi_row["value"])
c.check(0 < hi - lo <= 0.05, f"threshold interval [{lo}, {hi}], width {hi - lo:.4f} <= 0.05, "
                             f"after {len(rows)} runs")
b_lo = run_json(lo_row["out"])["metrics"]["broken_bonds"]
b_hi = run_json(hi_row["out"])["metrics"]["broken_bonds"]
c.check(b_lo > 0 and b_hi == 0, f"alpha {lo}: {b_lo} bonds broken; alpha {hi}: {b_hi}")
c.check(os.path.getsize(os.path.join(d, "sweep.png")) > 1000, "sweep.png written")
c.done()
