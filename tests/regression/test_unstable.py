"""Diagnosis of unstable runs (issue 8).

- The still tank with its time step forced to 10 x the CFL one (sph.dt_fixed = 0.004 s): the
  run stops a few steps after the first particle goes wrong, with the first excluded particle
  named (step, time, id, kind, position, why), an error naming the share of fluid lost, run.json
  "failed" with the reason, and a last snapshot of the failed state.
- 25 x the CFL step: the time-step floor stops it in its first step, naming the limiting term
  and the particle (id, kind, position).
- A NaN injected into one particle's velocity at step 5 (tests/plugin/fault_plugin.cpp): the
  run stops at step 5 naming the field, the module that owns it and the particle."""
import os
import re

import h5py
import numpy as np

from common import Checks, case, out_dir, run, run_json

c = Checks()
TANK = case("still_tank")
FAULT = os.environ.get("SABO_FAULT_PLUGIN", "")


def last_snapshot(d):
    files = re.findall(r"(particles_\d+\.h5):/position", open(os.path.join(d, "particles.xdmf")).read())
    return os.path.join(d, files[-1])


# --- 10 x the CFL step ---------------------------------------------------------------------
d = out_dir("unstable_dt")
p = run(["run", TANK, "--out", d, "--quiet", "--set", "sph.dt_fixed=0.004"], check=False)
r = run_json(d)
err = p.stderr.strip().splitlines()[-1]
first = re.search(r"step (\d+), t = ([0-9.e+-]+) s: fluid particle id (\d+) at \(([^)]+)\) excluded: ([a-z ]+)", p.stderr)
c.check(p.returncode == 1 and r["status"] == "failed" and "max_excluded_fraction" in r["reason"],
        f"dt 10 x CFL: exit {p.returncode}, run.json {r['status']}: {r['reason'][:120]}")
c.check(first is not None, "the first excluded particle is named with step, time, id, kind, position and why"
        + (f": step {first.group(1)}, id {first.group(3)}, {first.group(5)}" if first else ""))
if first:
    c.check(0 < r["steps"] - int(first.group(1)) <= 5,
            f"stopped at step {r['steps']}, {r['steps'] - int(first.group(1))} steps after the first "
            f"exclusion (step {first.group(1)}; at most 5)")
snap = last_snapshot(d)
with h5py.File(snap) as h:
    t_snap = float(h.attrs["time"])
c.check(abs(t_snap - r["simulated_time"]) < 1e-12,
        f"a last snapshot at the failure: {os.path.basename(snap)} at t = {t_snap:.4f} s")
with h5py.File(os.path.join(d, "excluded.h5")) as h:
    n_ex = len(h["id"])
c.check(n_ex > 150, f"excluded.h5 lists the {n_ex} excluded particles")

# --- 25 x: the floor ------------------------------------------------------------------------
d = out_dir("unstable_floor")
p = run(["run", TANK, "--out", d, "--quiet", "--set", "sph.dt_fixed=0.1"], check=False)
err = p.stderr.strip().splitlines()[-1]
ok = re.search(r"fell below the floor .* limited by the (.+) of particle id (\d+) in step (\d+): "
               r"particle id \d+ \((fluid|boundary|block)\) at \(", err)
c.check(p.returncode == 1 and ok is not None and run_json(d)["status"] == "failed",
        f"dt 25 x CFL: the floor names the term, particle, kind and position ({err[13:200]})")

# --- a NaN at step 5 ------------------------------------------------------------------------
if FAULT:
    d = out_dir("unstable_nan")
    text = open(TANK).read().replace(
        "[case]", '[case]\nmodules = ["sph", "boundary", "hbp", "symplectic", "cfl", "probes", "fault"]', 1)
    text += "\n[fault]\nstep = 5\nid = 700\n"
    path = d + "_case.toml"
    open(path, "w").write(text)
    p = run(["--plugin", FAULT, "run", path, "--out", d, "--quiet"], check=False)
    err = p.stderr.strip().splitlines()[-1]
    r = run_json(d)
    ok = re.search(r"non-finite 'velocity' \(set by sph\) in step 5, t = .* particle id 700 \(fluid\) at \(", err)
    c.check(p.returncode == 1 and ok is not None and r["steps"] == 6,
            f"NaN in step 5 (steps count from 0): stopped after it, naming field, owner and particle ({err[13:220]})")
    with h5py.File(last_snapshot(d)) as h:
        v = h["velocity"][()][h["id"][()] == 700]
    c.check(v.shape[0] == 1 and np.isnan(v).any(), "the last snapshot holds the NaN for inspection")
else:
    c.check(False, "SABO_FAULT_PLUGIN is not set (ctest sets it)")
c.done()
