"""sabo sweep: bisecting bonds.alpha of the cantilever column against 'intact_bond_fraction < 0.9'
finds a threshold interval no wider than the tolerance, the runs at its two ends disagree on the
criterion, and sweep.csv and sweep.png are written; a list of values runs each; a malformed
criterion is refused with a message."""
import csv
import os

from common import Checks, case, out_dir, run, run_json

c = Checks()
d = out_dir("sweep_bisect")
p = run(["sweep", case("bonded_column", "cantilever.toml"), "--param", "bonds.alpha",
         "--bisect", "0.3:1.0", "--tol", "0.05", "--criterion", "intact_bond_fraction < 0.9",
         "--out", d, "--threads", "2"])
rows = list(csv.DictReader(open(os.path.join(d, "sweep.csv"))))
line = [l for l in p.stdout.splitlines() if l.startswith("threshold:")]
c.check(len(line) == 1, f"threshold reported: {line}")
lo_row = max((r for r in rows if r["criterion"] == "1"), key=lambda r: float(r["value"]))
hi_row = min((r for r in rows if r["criterion"] == "0"), key=lambda r: float(r["value"]))
lo, hi = float(lo_row["value"]), float(hi_row["value"])
c.check(0 < hi - lo <= 0.05, f"interval [{lo}, {hi}] of width {hi - lo:.4f} <= 0.05 after {len(rows)} runs")
# The two runs that bound the interval, read back from their own run.json.
f_lo = run_json(lo_row["out"])["metrics"]["intact_bond_fraction"]
f_hi = run_json(hi_row["out"])["metrics"]["intact_bond_fraction"]
c.check(f_lo < 0.9 <= f_hi, f"alpha {lo}: intact fraction {f_lo} (< 0.9, fails); alpha {hi}: {f_hi} (holds)")
c.check(all(float(r["value"]) <= lo or float(r["value"]) >= hi for r in rows) and
        all((r["criterion"] == "1") == (float(r["value"]) <= lo) for r in rows),
        "every run below the interval fails the criterion and every run above holds")
try:
    import matplotlib.image as mpimg
    img = mpimg.imread(os.path.join(d, "sweep.png"))
    c.check(img.shape[0] > 100 and float(img.std()) > 0.01, f"sweep.png {img.shape[1]}x{img.shape[0]}, not blank")
except ImportError:
    c.check(os.path.getsize(os.path.join(d, "sweep.png")) > 1000, "sweep.png written")

d = out_dir("sweep_values")
p = run(["sweep", case("bonded_column", "cantilever.toml"), "--param", "bonds.alpha",
         "--values", "0.3,1.0", "--criterion", "broken_bonds > 0", "--out", d,
         "--set", "case.end_time=0.02"])
rows = list(csv.DictReader(open(os.path.join(d, "sweep.csv"))))
c.check([r["value"] for r in rows] == ["0.3", "1"] and all(r["metric"] == "0" for r in rows),
        f"--values: {len(rows)} runs at alpha 0.3 and 1, no break within 0.02 s")

p = run(["sweep", case("bonded_column", "cantilever.toml"), "--param", "bonds.alpha",
         "--values", "0.5", "--criterion", "intact_bond_fraction is low"], check=False)
c.check(p.returncode != 0 and "expected '<metric> <op> <number>'" in p.stderr,
        f"malformed criterion refused: {p.stderr.strip()[:120]}")
c.done()
