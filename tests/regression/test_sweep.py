"""sabo sweep: bisecting bonds.alpha of the cantilever column against 'intact_bond_fraction < 0.9'
finds a threshold interval no wider than the tolerance, the runs at its two ends disagree on the
criterion, and sweep.csv, sweep.png and sweep.html are written; a list of values runs each; a
malformed criterion is refused with a message. --jobs 2 runs two at once (the same metrics as one
at a time; a bisection evaluating two points a round); a sweep interrupted after its second run
goes on with --resume to the same sweep.csv as an uninterrupted one, and --resume refuses the
folder of another sweep."""
import csv
import os
import re
import signal
import subprocess
import time

from common import SABO, Checks, case, out_dir, run, run_json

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

# sweep.html: a row per run linking its report.html (relative, each of them there).
html = open(os.path.join(d, "sweep.html")).read()
links = re.findall(r'href="(run_\d+)/report.html"', html)
c.check(sorted(links) == sorted(os.path.basename(r["out"]) for r in rows) and
        all(os.path.exists(os.path.join(d, l, "report.html")) for l in links) and
        'src="sweep.png"' in html and "threshold:" in html,
        f"sweep.html: the summary, the plot and {len(links)} links to the runs' reports")
bisect_rows = rows

d = out_dir("sweep_values")
p = run(["sweep", case("bonded_column", "cantilever.toml"), "--param", "bonds.alpha",
         "--values", "0.3,1.0", "--criterion", "broken_bonds > 0", "--out", d,
         "--set", "case.end_time=0.02"])
rows = list(csv.DictReader(open(os.path.join(d, "sweep.csv"))))
c.check([r["value"] for r in rows] == ["0.3", "1"] and all(r["metric"] == "0" for r in rows),
        f"--values: {len(rows)} runs at alpha 0.3 and 1, no break within 0.02 s")

values_rows = rows
# With --plots each run renders its views: sweep.html shows each run's end view, side by side.
d = out_dir("sweep_views")
p = run(["sweep", case("bonded_column", "cantilever.toml"), "--param", "bonds.alpha",
         "--values", "0.3,1.0", "--criterion", "broken_bonds > 0", "--out", d, "--plots",
         "--set", "case.end_time=0.02"])
html = open(os.path.join(d, "sweep.html")).read()
ends = re.findall(r'<img src="(run_\d+)/views/end.png"', html)
c.check(ends == ["run_000", "run_001"] and
        all(os.path.getsize(os.path.join(d, r, "views", "end.png")) > 5000 for r in ends),
        f"--plots: sweep.html shows the runs' end views side by side ({ends})")

# --jobs 2: the same runs, two at a time (the second starts before the first ends), each with
# the cores divided by the jobs. Starting one run at a time despite --jobs made this fail.
d = out_dir("sweep_values_jobs")
p = run(["sweep", case("bonded_column", "cantilever.toml"), "--param", "bonds.alpha",
         "--values", "0.3,1.0", "--criterion", "broken_bonds > 0", "--out", d, "--jobs", "2",
         "--set", "case.end_time=0.02"])
rows = list(csv.DictReader(open(os.path.join(d, "sweep.csv"))))
key = lambda rs: [(r["run"], r["value"], r["metric"], r["criterion"], r["status"]) for r in rs]
c.check(key(rows) == key(values_rows), f"--jobs 2 gives the rows of --jobs 1: {key(rows)}")
started_1 = os.path.getmtime(os.path.join(d, "run_001", "sweep_run.json"))
ended_0 = os.path.getmtime(os.path.join(d, "run_000", "run.json"))
threads = [run_json(os.path.join(d, f"run_00{k}"))["threads"] for k in (0, 1)]
c.check(started_1 < ended_0 and threads == [max(1, os.cpu_count() // 2)] * 2,
        f"two at once: run 1 started {ended_0 - started_1:.2f} s before run 0 ended; threads {threads}")

# A bisection with --jobs 2 evaluates two points a round (the interval shrinks 3-fold).
d = out_dir("sweep_bisect_jobs")
p = run(["sweep", case("bonded_column", "cantilever.toml"), "--param", "bonds.alpha",
         "--bisect", "0.3:1.0", "--tol", "0.05", "--criterion", "intact_bond_fraction < 0.9",
         "--out", d, "--jobs", "2"])
rows = list(csv.DictReader(open(os.path.join(d, "sweep.csv"))))
m = re.search(r"threshold: bonds.alpha in \[([\d.]+), ([\d.]+)\]", p.stdout)
lo, hi = float(m.group(1)), float(m.group(2))
c.check(len(rows) % 2 == 0 and 0 < hi - lo <= 0.05 and
        all((r["criterion"] == "1") == (float(r["value"]) <= lo) for r in rows) and
        float(rows[2]["value"]) == float(f"{0.3 + 0.7 / 3:.10g}"),
        f"--jobs 2 bisection: [{lo}, {hi}] after {len(rows)} runs in {len(rows) // 2} rounds "
        f"(one at a time: {len(bisect_rows)} runs)")

# Interrupted after its second run (SIGINT while the third runs), then resumed: the same
# sweep.csv (but for the folder) as the uninterrupted bisection above. A resume that reused no
# run made this fail.
d = out_dir("sweep_resume")
args = ["sweep", case("bonded_column", "cantilever.toml"), "--param", "bonds.alpha",
        "--bisect", "0.3:1.0", "--tol", "0.05", "--criterion", "intact_bond_fraction < 0.9",
        "--threads", "2"]
q = subprocess.Popen([SABO] + args + ["--out", d], stdout=subprocess.PIPE,
                     stderr=subprocess.PIPE, text=True)
second = os.path.join(d, "run_001", "run.json")
deadline = time.time() + 300
while time.time() < deadline and q.poll() is None and not (
        os.path.exists(second) and '"completed"' in open(second).read()):
    time.sleep(0.1)
time.sleep(0.5)
q.send_signal(signal.SIGINT)
out, err = q.communicate(timeout=300)
partial = list(csv.DictReader(open(os.path.join(d, "sweep.csv"))))
c.check(q.returncode == 130 and "--resume " + d in err and
        [r["status"] for r in partial][:2] == ["completed", "completed"] and len(partial) <= 3,
        f"interrupted: exit {q.returncode}, {len(partial)} rows "
        f"({[r['status'] for r in partial]}), told how to resume")
p = run(args + ["--resume", d])
rows = list(csv.DictReader(open(os.path.join(d, "sweep.csv"))))
same = lambda rs: [(r["run"], r["value"], r["metric"], r["criterion"], r["status"],
                    os.path.basename(r["out"])) for r in rs]
c.check(same(rows) == same(bisect_rows) and p.stderr.count("(reused)") == 2,
        f"resumed: {len(rows)} rows, the uninterrupted sweep's; 2 runs reused")
p = run([("0.1" if a == "0.05" else a) for a in args] + ["--resume", d], check=False)
c.check(p.returncode != 0 and "made by another sweep (it differs in tol" in p.stderr,
        f"another sweep's folder refused: {p.stderr.strip()[:140]}")

p = run(["sweep", case("bonded_column", "cantilever.toml"), "--param", "bonds.alpha",
         "--values", "0.5", "--criterion", "intact_bond_fraction is low"], check=False)
c.check(p.returncode != 0 and "expected '<metric> <op> <number>'" in p.stderr,
        f"malformed criterion refused: {p.stderr.strip()[:120]}")
c.done()
