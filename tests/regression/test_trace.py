"""--trace writes a Chrome trace with one event per node run on the thread that ran it, and with
two threads the independent nodes cells.bin and sph.eos overlap in time."""
import json
import os

from common import Checks, case, out_dir, run, run_json

c = Checks()
d = out_dir("trace")
trace = os.path.join(d, "trace.json")
# 100 steps: another process on the cores can keep the second thread off them for a whole short
# run (0 of 20 corrector half-steps overlapped while a compile ran beside a 20-step run).
run(["run", case("dambreak"), "--out", d, "--quiet", "--steps", "100", "--threads", "2", "--trace", trace])
ev = json.load(open(trace))["traceEvents"]
r = run_json(d)
counts = {}
for e in ev:
    counts[e["name"]] = counts.get(e["name"], 0) + 1
# Counts the scheme fixes, not the profiler (which the trace is written beside): 100 steps are
# 100 predictors and 100 correctors (PHYSICS.md §6), and the cells are binned in each of the
# 200 half-steps. Break tried: the writer keeping one thread's events only fails this (84 of 200
# cells.bin events).
STEPS = 100
c.check(r["steps"] == STEPS, f"run.json: {r['steps']} steps")
for name, n in (("symplectic.predictor", STEPS), ("symplectic.corrector", STEPS),
                ("cells.bin", 2 * STEPS), ("sph.forces", 2 * STEPS)):
    c.check(counts.get(name, 0) == n, f"{name}: {counts.get(name, 0)} events, {n} expected")
c.check(all(e["ph"] == "X" and e["dur"] >= 0 for e in ev), "complete events with durations")
# The events span at most the run's wall time (run.json's clock, not the trace's).
t0, t1 = min(e["ts"] for e in ev), max(e["ts"] + e["dur"] for e in ev)
c.check(t0 >= 0 and t1 - t0 <= r["wall_time"] * 1e6,
        f"events span {(t1 - t0) / 1e6:.2f} s of the run's {r['wall_time']:.2f} s")
b = [e for e in ev if e["name"] == "cells.bin"]
q = [e for e in ev if e["name"] == "sph.eos"]
overlaps = sum(1 for y in q for x in b
               if x["tid"] != y["tid"] and x["ts"] < y["ts"] + y["dur"] and y["ts"] < x["ts"] + x["dur"])
# In the corrector both are successors of the start node only; with two threads they run side by
# side in almost every step (38 of 40 measured). One overlap shows the graph overlaps them.
c.check(overlaps >= 1, f"cells.bin and sph.eos overlap on two threads in {overlaps} of {len(q)} corrector half-steps")
c.done()
