"""SIGINT during a run stops it after the current step: exit code 130, run.json status
"interrupted" with the reason, and every snapshot listed in the .xdmf is readable. SIGTERM (a
batch system's stop) does the same with exit code 143; both leave a checkpoint."""
import os
import re
import signal
import subprocess
import time

import h5py

from common import Checks, SABO, case, out_dir, run_json

c = Checks()


def stop_run(name, sig, after_file):
    """Starts the still tank (a snapshot every 0.01 s), sends sig once after_file exists;
    returns the run folder and the exit code."""
    d = out_dir(name)
    p = subprocess.Popen([SABO, "run", case("still_tank"), "--out", d, "--quiet",
                          "--set", "case.output_interval=0.01"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not os.path.exists(os.path.join(d, after_file)):
        time.sleep(0.05)
    p.send_signal(sig)
    p.communicate(timeout=60)
    return d, p.returncode


d, rc = stop_run("interrupt", signal.SIGINT, "particles_00002.h5")
c.check(rc == 130, f"exit code {rc} (130 expected)")
r = run_json(d)
c.check(r["status"] == "interrupted" and "SIGINT" in r.get("reason", ""), f"run.json status {r['status']}: {r.get('reason')}")
c.check(0 < r["simulated_time"] < 1.0, f"stopped early at t = {r['simulated_time']:.4f} s")
files = re.findall(r"(particles_\d+\.h5):/position", open(os.path.join(d, "particles.xdmf")).read())
ok = True
for f in sorted(set(files)):
    with h5py.File(os.path.join(d, f)) as h:
        ok &= h["position"].shape[0] == h["id"].shape[0] > 0
c.check(ok and len(set(files)) >= 3, f"{len(set(files))} snapshots in the .xdmf, all readable")
c.check(not any(n.endswith(".tmp") for n in os.listdir(d)), "no .tmp file left behind")

d, rc = stop_run("interrupt_term", signal.SIGTERM, "particles_00001.h5")
r = run_json(d)
c.check(rc == 143 and r["status"] == "interrupted" and "SIGTERM" in r.get("reason", ""),
        f"SIGTERM: exit code {rc} (143 expected), status {r['status']}")
c.check(os.path.exists(os.path.join(d, "checkpoint.h5")), "SIGTERM: a checkpoint was written")
c.done()
