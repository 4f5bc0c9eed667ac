"""Crash-safe output (issue 8).

- SIGKILL at random moments of a run that writes a snapshot and a checkpoint every few steps,
  24 times: every snapshot and checkpoint left under its final name reads whole (every dataset,
  checksums verified), particles.xdmf names only such snapshots, and the checkpoint resumes.
- Checkpoints by wall time (case.checkpoint_wall_interval): one exists before the run ends.
- A full disk: the run writes into a 3 MB tmpfs (mounted by the test in a private mount
  namespace), stops with an error that says the write failed, and every file it finished reads
  whole. Where no file system can be mounted, a file-size limit (RLIMIT_FSIZE, the same failed
  write) stands in for it, as the output says."""
import os
import random
import re
import resource
import shutil
import signal
import subprocess
import time

import h5py

from common import OUT, SABO, Checks, case, out_dir, run

c = Checks()
CANT = case("bonded_column", "cantilever.toml")
# A snapshot about every 7 steps and a checkpoint about every 14 (dt 6.9e-5 s).
FREQUENT = ["--set", "case.output_interval=0.0005", "--set", "case.checkpoint_interval=0.001"]


def read_whole(path):
    """Reads every dataset of an HDF5 file (HDF5 verifies each chunk's checksum); '' or why not."""
    try:
        with h5py.File(path, "r") as h:
            def visit(name, obj):
                if isinstance(obj, h5py.Dataset):
                    obj[()]
            h.visititems(visit)
        return ""
    except Exception as e:  # noqa: BLE001 - any failure to read is the finding
        return f"{os.path.basename(path)}: {e}"


def check_folder(d):
    """Problems with the finished files of run folder d."""
    bad = []
    if not os.path.isdir(d):
        return bad  # killed in its set-up, before it made its folder: nothing to be unsound
    names = os.listdir(d)
    for n in names:
        if n.endswith(".h5"):
            why = read_whole(os.path.join(d, n))
            if why:
                bad.append(why)
    if "particles.xdmf" in names:
        listed = re.findall(r">(particles_\d+\.h5):/position<", open(os.path.join(d, "particles.xdmf")).read())
        bad += [f"particles.xdmf names missing {f}" for f in listed if f not in names]
    return bad


rng = random.Random(8)
d = out_dir("crash_kill")
problems, kills, resumed = [], 0, 0
for k in range(24):
    shutil.rmtree(d, ignore_errors=True)
    p = subprocess.Popen([SABO, "run", CANT, "--out", d, "--quiet", "--threads", "1"] + FREQUENT,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # The run writes its first files after about 0.1 s of set-up; kill between 0.15 and 0.9 s.
    time.sleep(rng.uniform(0.15, 0.9))
    if p.poll() is None:
        p.send_signal(signal.SIGKILL)
        kills += 1
    p.wait()
    problems += [f"try {k}: {b}" for b in check_folder(d)]
    ck = os.path.join(d, "checkpoint.h5")
    if os.path.exists(ck):
        q = run(["run", CANT, "--resume", ck, "--quiet", "--steps", "3"] + FREQUENT, check=False)
        if q.returncode == 0:
            resumed += 1
        else:
            problems.append(f"try {k}: resume failed: {q.stderr.strip()[-300:]}")
c.check(kills >= 20, f"{kills} runs killed with SIGKILL mid-run (>= 20)")
c.check(not problems, f"after every kill all finished files read whole and the xdmf is sound"
                      f"{': ' + '; '.join(problems[:5]) if problems else ''}")
c.check(resumed >= 20, f"{resumed} of the killed runs resumed from their last checkpoint")


# --- checkpoints by wall time -------------------------------------------------------------------
# case.checkpoint_wall_interval = 0.2 s and no simulated-time interval: killed after 1.5 s, the
# run has left a checkpoint from the middle of the run.
d = out_dir("crash_wall")
p = subprocess.Popen([SABO, "run", CANT, "--out", d, "--quiet", "--threads", "1",
                      "--set", "case.checkpoint_wall_interval=0.2"],
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
time.sleep(1.5)
killed = p.poll() is None
p.kill()
p.wait()
ck = os.path.join(d, "checkpoint.h5")
t_ck = None
if os.path.exists(ck) and not read_whole(ck):
    with h5py.File(ck) as h:
        t_ck = float(h.attrs["time"])
c.check(killed and t_ck is not None and 0 < t_ck < 0.3,
        f"every 0.2 s of wall time: killed at 1.5 s, the checkpoint is at t = {t_ck} s of 0.3")


# --- a full disk ------------------------------------------------------------------------------
def in_small_fs(cmd, size_mb, mnt):
    """Runs cmd (a list) with a size_mb tmpfs mounted at mnt in a private mount namespace;
    returns (CompletedProcess, True), or (None, False) where no such mount can be made."""
    os.makedirs(mnt, exist_ok=True)
    script = f'mount -t tmpfs -o size={size_mb}m tmpfs "{mnt}" || exit 97; "$@"; rc=$?; ' \
             f'cp -a "{mnt}/." "{mnt}.copy/"; exit $rc'
    os.makedirs(mnt + ".copy", exist_ok=True)
    for pre in (["unshare", "--mount"], ["unshare", "--user", "--map-root-user", "--mount"]):
        if not shutil.which(pre[0]):
            break
        p = subprocess.run(pre + ["sh", "-c", script, "sh"] + cmd, capture_output=True, text=True)
        if p.returncode != 97:
            return p, True
    return None, False


base = os.path.join(OUT, "crash_full")
shutil.rmtree(base, ignore_errors=True)
shutil.rmtree(base + ".copy", ignore_errors=True)
mnt_out = os.path.join(base, "run")
# About 0.3 MB a snapshot plus a checkpoint of 0.2 MB: 3 MB fill up at about the tenth snapshot.
cmd = [SABO, "run", CANT, "--out", mnt_out, "--quiet"] + FREQUENT
p, mounted = in_small_fs(cmd, 3, base)
if mounted:
    left = os.path.join(base + ".copy", "run")
    how = "a 3 MB tmpfs"
else:
    # The same failed write without a mount: a file-size limit (writes past it fail, EFBIG).
    left = out_dir("crash_full_fsize")
    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (150_000, 150_000))
    p = subprocess.run([SABO, "run", CANT, "--out", left, "--quiet"] + FREQUENT,
                       capture_output=True, text=True, preexec_fn=limit)
    how = "no mount possible here: a 150 kB file-size limit"
err = p.stderr.strip().splitlines()[-1] if p.stderr.strip() else ""
c.check(p.returncode != 0 and "sabo: error:" in err and ("disk full" in err or "failed" in err),
        f"{how}: the run stops with an error ({err})")
bad = check_folder(left) if os.path.isdir(left) else ["no output folder"]
snaps = [n for n in os.listdir(left) if re.fullmatch(r"particles_\d+\.h5", n)] if os.path.isdir(left) else []
c.check(not bad and len(snaps) >= 2,
        f"{how}: the {len(snaps)} snapshots and the checkpoint it finished read whole{': ' + '; '.join(bad[:4]) if bad else ''}")
c.done()
