"""sabo sweep --launcher slurm on a real one-node Slurm cluster (Debian's slurm-wlm and munge):
the test writes a minimal slurm.conf, starts slurmctld and slurmd on this machine (munged too
where none runs), and stops what it started by pid. A three-value sweep and a bisection of the
cantilever column run through it give the sweep.csv and the run.json metrics of the same sweeps
run locally; a failing task is submitted again with --retries 1, then reported with its Slurm
state and log, and stops the sweep;
--dry-run prints the job script and writes nothing. Taking each task's state from the wrong
array index made the failure check fail; never retrying made the --retries check fail."""
import csv
import json
import os
import shutil
import socket
import subprocess
import time

from common import SABO, Checks, case, out_dir, run

c = Checks()
d = out_dir("slurm")
need = ["slurmctld", "slurmd", "sbatch", "squeue", "scontrol", "munge", "munged"]
missing = [b for b in need if not shutil.which(b) and not os.path.exists("/usr/sbin/" + b)]
if missing:
    c.check(False, f"Slurm and munge are installed (scripts/deps.sh test): missing {missing}")
    c.done()

started = []  # (name, Popen or pid) of the daemons this test started


def munge_works():
    p = subprocess.run("munge -n | unmunge", shell=True, capture_output=True, text=True)
    return p.returncode == 0


try:
    if not munge_works():
        os.makedirs("/run/munge", exist_ok=True)
        shutil.chown("/run/munge", "munge", "munge")
        subprocess.run(["runuser", "-u", "munge", "--", "/usr/sbin/munged"], check=True)
        pid = int(open("/run/munge/munged.pid").read())
        started.append(("munged", pid))
        for _ in range(50):
            if munge_works():
                break
            time.sleep(0.1)
    c.check(munge_works(), "munge authenticates")

    host = socket.gethostname().split(".")[0]
    node = subprocess.run(["slurmd", "-C"], capture_output=True, text=True).stdout.splitlines()[0]
    node = node.replace("NodeName=" + node.split()[0].split("=")[1], "NodeName=" + host)
    for sub in ("state", "spool", "log"):
        os.makedirs(os.path.join(d, sub))
    conf = os.path.join(d, "slurm.conf")
    with open(conf, "w") as f:
        f.write(f"""ClusterName=sabotest
SlurmctldHost={host}
SlurmctldPort=16817
SlurmdPort=16818
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
SlurmUser=root
StateSaveLocation={d}/state
SlurmdSpoolDir={d}/spool
SlurmctldPidFile={d}/slurmctld.pid
SlurmdPidFile={d}/slurmd.pid
SlurmctldLogFile={d}/log/slurmctld.log
SlurmdLogFile={d}/log/slurmd.log
JobCompType=jobcomp/filetxt
JobCompLoc={d}/log/jobcomp.txt
MpiDefault=none
{node} State=UNKNOWN
PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP
""")
    env = dict(os.environ, SLURM_CONF=conf)
    for daemon in ("slurmctld", "slurmd"):
        started.append((daemon, subprocess.Popen([daemon, "-D", "-f", conf], env=env,
                                                 stdout=subprocess.DEVNULL,
                                                 stderr=open(os.path.join(d, "log", daemon + ".err"), "w"))))
    state = ""
    for _ in range(120):
        state = subprocess.run(["sinfo", "-h", "-o", "%t"], env=env, capture_output=True,
                               text=True).stdout.strip()
        if state == "idle":
            break
        time.sleep(0.25)
    c.check(state == "idle", f"a one-node cluster: node {host} {state or 'not up'}")

    def sweep(args, out, slurm):
        extra = ["--launcher", "slurm"] if slurm else []
        return subprocess.run([SABO, "sweep", case("bonded_column", "cantilever.toml"),
                               "--param", "bonds.alpha", "--criterion",
                               "intact_bond_fraction < 0.9", "--threads", "1", "--out", out]
                              + args + extra, env=env, capture_output=True, text=True)

    def table(out):
        rows = list(csv.DictReader(open(os.path.join(out, "sweep.csv"))))
        return [(r["run"], r["value"], r["metric"], r["criterion"], r["status"],
                 os.path.basename(r["out"])) for r in rows]

    def metrics(out):
        return [json.load(open(os.path.join(out, n, "run.json")))["metrics"]
                for n in sorted(os.listdir(out)) if n.startswith("run_")]

    for what, args in (("three values", ["--values", "0.3,0.5,1.0"]),
                       ("bisection", ["--bisect", "0.3:1.0", "--tol", "0.1"])):
        local, remote = os.path.join(d, what[0] + "_local"), os.path.join(d, what[0] + "_slurm")
        p = sweep(args, local, False)
        q = sweep(args, remote, True)
        if q.returncode != 0:
            print(q.stderr[-2000:])
        jobs = q.stderr.count("Slurm job ")
        c.check(p.returncode == 0 and q.returncode == 0 and table(local) == table(remote) and
                metrics(local) == metrics(remote) and jobs >= 1,
                f"{what}: {len(table(remote))} runs in {jobs} sbatch array job(s), sweep.csv and "
                f"every run.json's metrics as run locally")

    q = sweep(["--values", "0.3,-5", "--set", "case.end_time=0.02", "--retries", "1"],
              os.path.join(d, "failing"), True)
    log = os.path.join(d, "failing", "run_001", "sweep_run.log")
    c.check(q.returncode != 0 and "run 1 (bonds.alpha = -5) failed under Slurm (JobState FAILED"
            in q.stderr and log in q.stderr and os.path.exists(log),
            f"a failing task: {q.stderr.strip().splitlines()[-1][:200]}")
    c.check("retrying 1 run under Slurm" in q.stderr and q.stderr.count("Slurm job ") == 2,
            f"--retries 1: the failed task submitted once more ({q.stderr.count('Slurm job ')} jobs)")

    dry = os.path.join(d, "dry")
    q = sweep(["--values", "0.3,0.5,1.0", "--dry-run", "--sbatch", "--time=00:05:00"], dry, True)
    c.check(q.returncode == 0 and "#SBATCH --array=0-2" in q.stdout and "--time=00:05:00" in q.stdout
            and "bonds.alpha=0.5" in q.stdout and not os.path.exists(dry),
            "--dry-run prints the job script and the sbatch command, and writes nothing")
finally:
    for name, h in reversed(started):
        if isinstance(h, int):
            try:
                os.kill(h, 15)
            except ProcessLookupError:
                pass
        else:
            h.terminate()
            try:
                h.wait(timeout=20)
            except subprocess.TimeoutExpired:
                h.kill()
c.done()
