"""Checkpoint and restart (DESIGN.md "Determinism"): a run stopped and resumed gives the
uninterrupted run's results bit for bit.

- The bonded cantilever (blocks, bonds, a growing load; its first bond breaks at t = 0.21 s):
  4,322 steps at once against 2,500 steps (t = 0.17 s, before any break) + --resume to the end.
  Final snapshot, bonds.h5 and every CSV series identical.
- The coarse pier (HBP debris, blocks with the DEM sub-cycle, bonds, probes), 2 threads: 60
  steps against 30 + --resume 30; their checkpoints at step 60 are the same bytes (every
  dataset but the snapshot list).
- SIGINT in the middle of the cantilever: exit 130, a readable checkpoint; resuming from it
  finishes with the uninterrupted run's final snapshot.
- A damaged checkpoint (one byte of a field changed, or the file truncated) is refused with a
  clear message, as is a resume with another case."""
import os
import re
import shutil
import signal
import subprocess
import time

import h5py
import numpy as np

from common import SABO, Checks, case, out_dir, run, run_json

c = Checks()
CANT = case("bonded_column", "cantilever.toml")


def snapshots(d):
    """(time, file) of the snapshots the run's particles.xdmf lists."""
    x = open(os.path.join(d, "particles.xdmf")).read()
    times = [float(t) for t in re.findall(r'<Time Value="([^"]+)"', x)]
    files = re.findall(r'<Grid Name="(particles_\d+\.h5)"', x)
    return list(zip(times, files))


def h5_equal(a, b):
    """Names of the datasets that differ between two HDF5 files (all compared bit for bit)."""
    with h5py.File(a) as fa, h5py.File(b) as fb:
        if fa.attrs.get("time") != fb.attrs.get("time"):
            return ["attribute time"]
        if set(fa) != set(fb):
            return [f"datasets {sorted(set(fa) ^ set(fb))}"]
        return [k for k in fa if fa[k].shape != fb[k].shape or
                fa[k].dtype != fb[k].dtype or fa[k][()].tobytes() != fb[k][()].tobytes()]


def same_results(ref, d, what):
    """The final snapshot (same time), bonds.h5 and CSV series of run d equal those of ref."""
    (t_ref, f_ref), (t_d, f_d) = snapshots(ref)[-1], snapshots(d)[-1]
    diff = h5_equal(os.path.join(ref, f_ref), os.path.join(d, f_d)) if t_ref == t_d else ["time"]
    c.check(not diff, f"{what}: final snapshot at t = {t_d:.6f} s identical to the "
                      f"uninterrupted run's (t = {t_ref:.6f} s){' - differ: ' + str(diff) if diff else ''}")
    for f in sorted(os.listdir(ref)):
        if f.endswith(".csv") or f == "bonds.h5":
            a, b = os.path.join(ref, f), os.path.join(d, f)
            if f.endswith(".csv"):
                ok = os.path.exists(b) and open(a).read() == open(b).read()
            else:
                ok = os.path.exists(b) and not h5_equal(a, b)
            c.check(ok, f"{what}: {f} identical")
    m_ref, m_d = run_json(ref)["metrics"], run_json(d)["metrics"]
    c.check(m_ref == m_d, f"{what}: run.json metrics identical")
    # The uninterrupted run's snapshots are all there (the stop adds one at its time).
    times_d = {t for t, _ in snapshots(d)}
    c.check(all(t in times_d for t, _ in snapshots(ref)),
            f"{what}: every snapshot time of the uninterrupted run is in the resumed run's .xdmf")


# --- the cantilever: bonds break after the resume point ------------------------------------
full = out_dir("restart_cantilever_full")
run(["run", CANT, "--out", full, "--quiet"])
r_full = run_json(full)
half = out_dir("restart_cantilever_half")
run(["run", CANT, "--out", half, "--quiet", "--steps", "2500"])
r_half = run_json(half)
c.check(r_half["steps"] == 2500 and r_half["metrics"].get("first_break_time") is None,
        f"first part: {r_half['steps']} steps to t = {r_half['simulated_time']:.4f} s, no bond broken yet")
p = run(["run", CANT, "--resume", os.path.join(half, "checkpoint.h5"), "--quiet"])
r_res = run_json(half)
c.check("resumed from" in p.stdout + p.stderr, "the resumed run says where it resumed from")
c.check(r_res["status"] == "completed" and r_res["steps"] == r_full["steps"],
        f"resumed run completed at step {r_res['steps']} (uninterrupted: {r_full['steps']})")
fb_full, fb_res = r_full["metrics"]["first_break_time"], r_res["metrics"].get("first_break_time")
c.check(fb_res == fb_full and fb_full > r_half["simulated_time"],
        f"first bond break at t = {fb_res} s in the resumed part, as uninterrupted ({fb_full} s)")
same_results(full, half, "cantilever 2500 + resume")

# --- the coarse pier: fluid, HBP, DEM sub-cycle, probes; 2 threads --------------------------
PIER = case("pier", "coarse.toml")
pf = out_dir("restart_pier_full")
run(["run", PIER, "--out", pf, "--quiet", "--threads", "2", "--steps", "60"])
ph = out_dir("restart_pier_half")
run(["run", PIER, "--out", ph, "--quiet", "--threads", "2", "--steps", "30"])
run(["run", PIER, "--resume", os.path.join(ph, "checkpoint.h5"), "--quiet", "--threads", "2",
     "--steps", "30"])
same_results(pf, ph, "pier 30 + resume 30")


def h5_equal_all(a, b):
    """Names of the datasets, at any depth, that differ bit for bit between two HDF5 files."""
    with h5py.File(a) as fa, h5py.File(b) as fb:
        na, nb = [], []
        fa.visititems(lambda n, o: na.append(n) if isinstance(o, h5py.Dataset) else None)
        fb.visititems(lambda n, o: nb.append(n) if isinstance(o, h5py.Dataset) else None)
        if set(na) != set(nb):
            return [f"datasets {sorted(set(na) ^ set(nb))}"]
        return [n for n in na if fa[n][()].tobytes() != fb[n][()].tobytes()]


# The checkpoints both runs write at step 60 hold the same bytes in every dataset but the
# snapshot list (the cut run wrote a final snapshot at step 30 that the other did not): the
# state does not depend on where a run was cut, nor on what the memory held. Structs are written
# as bytes; the blocks' contact tables had padding that carried garbage, and then this failed
# (candidates, springs and saved_springs differed).
diff = [n for n in h5_equal_all(os.path.join(pf, "checkpoint.h5"), os.path.join(ph, "checkpoint.h5"))
        if not n.startswith("state/engine/snapshot")]
c.check(not diff, f"pier: the checkpoints at step 60 are the same bytes"
                  f"{' - differ: ' + str(diff) if diff else ''}")

# --- SIGINT in the middle of a run ----------------------------------------------------------
si = out_dir("restart_sigint")
q = subprocess.Popen([SABO, "run", CANT, "--out", si, "--quiet"], stdout=subprocess.PIPE,
                     stderr=subprocess.PIPE, text=True)
deadline = time.time() + 120
while time.time() < deadline and q.poll() is None and \
        not os.path.exists(os.path.join(si, "particles_00002.h5")):
    time.sleep(0.02)
q.send_signal(signal.SIGINT)
q.communicate(timeout=120)
r_si = run_json(si)
c.check(q.returncode == 130 and r_si["status"] == "interrupted",
        f"SIGINT: exit {q.returncode} (130), status {r_si['status']} at t = {r_si['simulated_time']:.4f} s")
ck = os.path.join(si, "checkpoint.h5")
with h5py.File(ck) as h:
    t_ck = float(h.attrs["time"])
    n_ck = h["fields/position"].shape[0]
c.check(abs(t_ck - r_si["simulated_time"]) < 1e-12 and n_ck > 0,
        f"the checkpoint is readable: t = {t_ck:.4f} s, {n_ck} particles")
c.check(not any(n.endswith(".tmp") for n in os.listdir(si)), "no .tmp file left behind")
damaged = os.path.join(si, "damaged.h5")
shutil.copy(ck, damaged)
run(["run", CANT, "--resume", ck, "--quiet"])
c.check(run_json(si)["status"] == "completed", "resumed after SIGINT: completed")
same_results(full, si, "SIGINT + resume")

# --- damaged checkpoints and another case ---------------------------------------------------
with h5py.File(damaged) as h:
    ds = h["fields/position"]
    info = ds.id.get_chunk_info(0)
    offset = info.byte_offset + info.size // 2
with open(damaged, "r+b") as f:
    f.seek(offset)
    b = f.read(1)
    f.seek(offset)
    f.write(bytes([b[0] ^ 0x10]))
p = run(["run", CANT, "--resume", damaged, "--out", out_dir("restart_damaged"), "--quiet"],
        check=False)
err = p.stderr.strip().splitlines()[-1] if p.stderr.strip() else ""
c.check(p.returncode != 0 and "/fields/position" in err and "checksum" in err,
        f"one changed byte in /fields/position: refused ({err})")
trunc = os.path.join(si, "truncated.h5")
with open(ck, "rb") as f:
    data_ = f.read()
with open(trunc, "wb") as f:
    f.write(data_[: len(data_) // 2])
p = run(["run", CANT, "--resume", trunc, "--out", out_dir("restart_truncated"), "--quiet"],
        check=False)
err = p.stderr.strip().splitlines()[-1] if p.stderr.strip() else ""
c.check(p.returncode != 0 and "truncated.h5" in err, f"a truncated checkpoint: refused ({err})")
p = run(["run", CANT, "--resume", ck, "--out", out_dir("restart_other"), "--quiet",
         "--set", "bonds.alpha=0.5"], check=False)
err = p.stderr.strip()
c.check(p.returncode != 0 and "bonds.alpha = 0.5" in err,
        "a resume with another case (bonds.alpha changed): refused, naming the key")
c.done()
