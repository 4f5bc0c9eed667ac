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
calls = {name: p["calls"] for name, p in r["profile"].items()}
counts = {}
for e in ev:
    counts[e["name"]] = counts.get(e["name"], 0) + 1
c.check(all(counts.get(n, 0) == k for n, k in calls.items()), f"one event per node run ({len(ev)} events)")
c.check(all(e["ph"] == "X" and e["dur"] >= 0 for e in ev), "complete events with durations")
b = [e for e in ev if e["name"] == "cells.bin"]
q = [e for e in ev if e["name"] == "sph.eos"]
overlaps = sum(1 for y in q for x in b
               if x["tid"] != y["tid"] and x["ts"] < y["ts"] + y["dur"] and y["ts"] < x["ts"] + x["dur"])
# In the corrector both are successors of the start node only; with two threads they run side by
# side in almost every step (38 of 40 measured). One overlap shows the graph overlaps them.
c.check(overlaps >= 1, f"cells.bin and sph.eos overlap on two threads in {overlaps} of {len(q)} corrector half-steps")
c.done()
