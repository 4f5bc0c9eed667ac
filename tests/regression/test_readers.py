"""Outputs checked in the readers users have (issue "Ecosystem"):

- every output of a run with fluid, blocks, bonds and probes (the coarse pier, 0.06 s) opened
  with h5py and csv: the documented dataset names, types and shapes, root attributes, CSV
  headers with units, run.json keys;
- the snapshots opened by ParaView's own XDMF reader (pvpython, headless): point count, arrays
  and times as the .h5 files have them; open_in_paraview.py renders a PNG under xvfb-run that
  is not blank;
- report.html: static (no script, nothing fetched), and headless Chromium's screenshot of it
  shows the profile's bars and the plots.

pvpython (python3-paraview), xvfb-run and chromium are installed by scripts/test.sh.
"""
import csv
import glob
import json
import os
import re
import shutil
import subprocess

import h5py
import numpy as np
from matplotlib import image

from common import Checks, case, out_dir, run, run_json

c = Checks()
d = out_dir("readers_pier")
run(["run", case("pier", "coarse.toml"), "--out", d, "--quiet", "--end-time", "0.06",
     "--set", "case.output_interval=0.02", "--set", "case.sample_interval=0.005", "--plots"])

# --- HDF5 snapshots ------------------------------------------------------------------------
snaps = sorted(glob.glob(os.path.join(d, "particles_*.h5")))
c.check(len(snaps) == 4, f"4 snapshots (t = 0, 0.02, 0.04, 0.06), got {len(snaps)}")
expect = {"id": (np.uint64, 1), "kind": (np.uint8, 1), "block_id": (np.int32, 1),
          "position": (np.float64, 3), "velocity": (np.float64, 3), "density": (np.floating, 1),
          "pressure": (np.floating, 1), "viscosity": (np.floating, 1)}
times = []
for s in snaps:
    with h5py.File(s) as f:
        n = f["id"].shape[0]
        t = f.attrs["time"]
        times.append(float(t))
        bad = [k for k, (dt, comps) in expect.items()
               if k not in f or not np.issubdtype(f[k].dtype, dt)
               or f[k].shape != ((n,) if comps == 1 else (n, comps))]
        c.check(not bad and isinstance(t, np.float64),
                f"{os.path.basename(s)}: {n} rows, time {t:g} (float64), datasets "
                f"{sorted(expect)} with their types and shapes{': wrong ' + str(bad) if bad else ''}")
        kinds = set(np.unique(f["kind"][:]).tolist())
with h5py.File(snaps[-1]) as f:
    last = {k: f[k][:] for k in ("id", "kind", "block_id")}
c.check(kinds == {0, 1, 2} and np.all((last["block_id"] >= 0) == (last["kind"] == 2)),
        "fluid, boundary and block particles; block_id is -1 exactly off the blocks")
with h5py.File(os.path.join(d, "bonds.h5")) as f:
    names = sorted(f.keys())
c.check(len(names) > 0, f"bonds.h5 opens: {names}")

with h5py.File(os.path.join(d, "checkpoint.h5")) as f:
    fields = sorted(f["fields"].keys())
    ok = ("state" in f and {"position", "velocity", "kind", "id"} <= set(fields)
          and f["fields/position"].shape == (len(last["id"]), 3))
c.check(ok, f"checkpoint.h5 opens: /state and /fields ({len(fields)} fields, position N x 3)")

# --- CSV series: a unit in every column name ------------------------------------------------
UNIT = re.compile(r".*_(s|m|m_s|m_s2|N|N_s|Pa|kg|kg_m2_s|deg|rad_s)$")
IDS_AND_COUNTS = {"block", "target", "structure", "bonds", "intact", "yielded", "broken"}
for name in ("probes.csv", "blocks.csv", "forces.csv", "bonds.csv"):
    path = os.path.join(d, name)
    with open(path) as f:
        rows = list(csv.reader(f))
    header = rows[0]
    no_unit = [h for h in header if not UNIT.match(h) and h not in IDS_AND_COUNTS]
    c.check(len(rows) > 2 and header[0] == "time_s" and not no_unit
            and all(len(r) == len(header) for r in rows),
            f"{name}: {len(rows) - 1} rows of {len(header)} columns, time_s first, a unit in "
            f"every name{': none in ' + str(no_unit) if no_unit else ''}")

# --- run.json ----------------------------------------------------------------------------------
r = run_json(d)
keys = ["status", "case", "parameters", "build", "threads", "particles", "steps",
        "simulated_time", "wall_time", "particle_steps_per_second", "peak_rss_bytes", "profile",
        "excluded_particles", "metrics"]
c.check(all(k in r for k in keys) and r["status"] == "completed"
        and all({"calls", "total_ms", "mean_ms", "share"} <= set(v) for v in r["profile"].values()),
        "run.json has the documented keys, and calls / total_ms / mean_ms / share per node")

# --- ParaView's reader -----------------------------------------------------------------------
pvpython = shutil.which("pvpython")
c.check(pvpython is not None, "pvpython (python3-paraview) is installed")
if pvpython:
    probe = os.path.join(d, "read_with_paraview.py")
    with open(probe, "w") as f:
        f.write(
            "import json, sys\n"
            "from paraview import simple, servermanager\n"
            f"r = simple.Xdmf3ReaderS(FileName=[{os.path.join(d, 'particles.xdmf')!r}])\n"
            "r.UpdatePipelineInformation()\n"
            "times = list(r.TimestepValues)\n"
            "r.UpdatePipeline(times[-1])\n"
            "data = servermanager.Fetch(r)\n"
            "pd = data.GetPointData()\n"
            "arrays = {pd.GetArrayName(i): pd.GetArray(i).GetNumberOfComponents()\n"
            "          for i in range(pd.GetNumberOfArrays())}\n"
            "ids = [int(pd.GetArray('id').GetTuple1(i)) for i in range(data.GetNumberOfPoints())]\n"
            "print('SABO' + json.dumps({'points': data.GetNumberOfPoints(), 'times': times,\n"
            "      'arrays': arrays, 'cells': data.GetNumberOfCells(), 'ids': ids[:50]}))\n")
    p = subprocess.run([pvpython, "--force-offscreen-rendering", probe], capture_output=True,
                       text=True, timeout=300)
    out = next((l[4:] for l in p.stdout.splitlines() if l.startswith("SABO")), None)
    c.check(out is not None, f"pvpython read particles.xdmf (exit {p.returncode}) "
                             f"{'' if out else p.stdout[-300:] + p.stderr[-600:]}")
    if out:
        pv = json.loads(out)
        c.check(pv["points"] == len(last["id"]) and pv["cells"] == len(last["id"]),
                f"ParaView: {pv['points']} points and {pv['cells']} vertex cells at the last "
                f"time, the .h5 has {len(last['id'])}")
        c.check(np.allclose(pv["times"], times, rtol=0, atol=1e-12),
                f"ParaView's times {pv['times']} are the snapshots' {times}")
        want = {"id": 1, "kind": 1, "block_id": 1, "velocity": 3, "density": 1, "pressure": 1,
                "viscosity": 1}
        c.check(all(pv["arrays"].get(k) == v for k, v in want.items()),
                f"ParaView's point arrays {pv['arrays']} include {want}")
        c.check(pv["ids"] == [int(v) for v in last["id"][:50]],
                "ParaView's point order is the .h5 files' (first 50 ids)")

    xvfb = shutil.which("xvfb-run")
    c.check(xvfb is not None, "xvfb-run is installed")
    png = os.path.join(d, "paraview.png")
    if xvfb:
        p = subprocess.run([xvfb, "-a", "-s", "-screen 0 1280x1024x24", pvpython,
                            os.path.join(d, "open_in_paraview.py"), "--screenshot", png],
                           capture_output=True, text=True, timeout=300)
        ok = p.returncode == 0 and os.path.exists(png)
        c.check(ok, f"open_in_paraview.py --screenshot under xvfb-run (exit {p.returncode}): "
                    f"{(p.stdout + p.stderr)[-500:] if not ok else p.stdout.strip()}")
        if ok:
            img = image.imread(png)[..., :3]
            ink = float((img.min(axis=2) < 0.9).mean())
            colours = len(np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0))
            # Not blank: particles cover part of the frame (white background), in many colours
            # (speed and block colour maps, grey walls).
            c.check(ink > 0.02 and colours > 50,
                    f"the rendered snapshot is not blank: {100 * ink:.1f} % of the pixels drawn, "
                    f"{colours} colours")

# --- report.html ---------------------------------------------------------------------------------
report = os.path.join(d, "report.html")
html = open(report).read()
c.check("<script" not in html and not re.search(r"(src|href)=\"(https?:)?//", html)
        and all(f"plots/{os.path.basename(p)}" in html
                for p in glob.glob(os.path.join(d, "plots", "*.png")))
        and len(glob.glob(os.path.join(d, "plots", "*.png"))) >= 3,
        "report.html is static (no script, nothing fetched) and shows every plot")
chromium = shutil.which("chromium")
c.check(chromium is not None, "chromium is installed")
if chromium:
    shot = os.path.join(d, "report.png")
    p = subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu",
                        "--hide-scrollbars", f"--screenshot={shot}", "--window-size=1200,6000",
                        "file://" + report], capture_output=True, text=True, timeout=300)
    ok = p.returncode == 0 and os.path.exists(shot)
    c.check(ok, f"headless chromium screenshot (exit {p.returncode}) {'' if ok else p.stderr[-400:]}")
    if ok:
        img = (image.imread(shot)[..., :3] * 255).astype(int)

        def pixels(rgb, tol=10):
            return int((np.abs(img - np.array(rgb)).max(axis=2) <= tol).sum())

        bars = pixels((59, 117, 175))  # the profile's bars (#3b75af)
        lines = pixels((31, 119, 180), tol=6)  # matplotlib's first colour (#1f77b4) in the plots
        c.check(bars > 2000, f"the screenshot shows the profile chart ({bars} bar pixels)")
        c.check(lines > 500, f"the screenshot shows the plots ({lines} pixels of their lines)")
c.done()
