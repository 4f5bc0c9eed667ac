"""Neighbour lists with a skin (case.neighbor_list = "verlet", neighbor/verlet_list.hpp).

- The same flow as the cells' search: the dam break to t = 0.4 s (752 steps), its front and
  upstream level within 1e-4 (relative) of the run that searches the cells. Both runs sum the
  same pairs, in other orders: float round-off of about 1e-7 a sum, which the flow carries to
  about 2e-6 by 0.4 s (measured: the front 1.0729778 against 1.0729762 m); 1e-4 leaves room
  for that and nothing for a physics difference. (That the lists hold every pair within the
  radius, also after the particles moved without a rebuild, tests/unit/test_verlet_list.cpp
  checks pair by pair.) Between rebuilds the cells are refreshed instead of binned; the same
  holds with mDBC walls, whose ghosts search those cells (to t = 0.3 s).
- Bitwise the same for any thread count and both executors: the debris column with implicit
  viscosity (the fused strain-rate and force pass, the viscous rows), 150 steps, on 1, 2 and 3
  threads and staged; a rigid block in an HBP fluid (the fluid force on the block through the
  lists, the reaction of sph.forces), 1 thread against 2 staged.
- A rebuild at each re-sort and whenever a particle has moved more than half the skin: a skin
  of 0.01 radius rebuilds at nearly every step (run.json's neighbor_list.rebuilds).
- Resumed from a checkpoint written between rebuilds (step 308): the list is rebuilt from the
  positions of its last build, and the run ends with the uninterrupted run's bits. A checkpoint
  of a run that searched the cells resumes with the lists.
- A periodic slab (entries found as images carry their shift): the same flow as the cells.

Break tried: the list's build reach without the skin (radius alone) makes the unit test's
moved particles miss 6,426 pairs; here the resumed run rebuilt from the current positions
(instead of those of the last build) differs from the uninterrupted run's final snapshot in
position, velocity, density and pressure."""
import glob

import h5py
import numpy as np

from common import Checks, case, out_dir, run, run_json

c = Checks()
verlet = ["--set", "case.neighbor_list=verlet"]


def probes(d):
    import csv
    with open(d + "/probes.csv") as f:
        return list(csv.DictReader(f))


def snapshots(d):
    return sorted(glob.glob(d + "/particles_*.h5"))


def same_bits(a, b):
    fa, fb = snapshots(a), snapshots(b)
    if len(fa) != len(fb) or len(fa) < 2:
        return False
    for x, y in zip(fa, fb):
        with h5py.File(x) as p, h5py.File(y) as q:
            if p.attrs["time"] != q.attrs["time"] or set(p) != set(q):
                return False
            if any(p[k][()].tobytes() != q[k][()].tobytes() for k in p):
                return False
    return True


# The same flow as the cells.
dam = ["run", case("dambreak"), "--end-time", "0.4", "--quiet", "--threads", "2"]
cells_d, list_d = out_dir("nl_dam_cells"), out_dir("nl_dam_verlet")
run(dam + ["--out", cells_d])
run(dam + verlet + ["--out", list_d])
rc, rl = probes(cells_d)[-1], probes(list_d)[-1]
for key in ("front_front_m", "h_upstream_height_m"):
    a, b = float(rc[key]), float(rl[key])
    c.check(abs(a - b) <= 1e-4 * abs(a), f"dam break at t = {rl['time_s']} s: {key} {b:.7f} "
                                         f"with the lists, {a:.7f} with the cells")
j = run_json(list_d)
nl = j.get("neighbor_list", {})
c.check(nl.get("mode") == "verlet" and nl.get("rebuilds", 0) >= j["steps"] // 10,
        f"the lists were used and rebuilt {nl.get('rebuilds')} times in {j['steps']} steps "
        "(at least at every re-sort)")
# Between rebuilds the cells are refreshed, not binned: every half-step but those of a rebuild
# and the one after each re-sort.
c.check(nl.get("cell_refreshes", 0) + nl.get("rebuilds", 0) >= 2 * j["steps"] - j["steps"] // 10 - 2,
        f"{nl.get('cell_refreshes')} of {2 * j['steps']} half-steps refreshed the cells")
# With mDBC walls (their ghosts' search through the refreshed cells): the same flow too.
mc, ml = out_dir("nl_mdbc_cells"), out_dir("nl_mdbc_verlet")
run(dam[:3] + ["0.3"] + dam[4:] + ["--set", "boundary.condition=mdbc", "--out", mc])
run(dam[:3] + ["0.3"] + dam[4:] + ["--set", "boundary.condition=mdbc", "--out", ml] + verlet)
rc, rl = probes(mc)[-1], probes(ml)[-1]
for key in ("front_front_m", "h_upstream_height_m"):
    a, b = float(rc[key]), float(rl[key])
    c.check(abs(a - b) <= 1e-4 * abs(a), f"mDBC dam break at t = {rl['time_s']} s: {key} {b:.7f} "
                                         f"with the lists, {a:.7f} with the cells")
c.check("neighbor_list" not in run_json(cells_d), "the cells' run reports no lists")

# Determinism.
debris = ["run", case("debris_collapse"), "--steps", "150", "--quiet", "--set", "sph.dp=0.04",
          "--set", "case.output_interval=0.005", "--set", "fluid.rheology.viscous=implicit"]
runs = {}
for label, extra in (("t1", ["--threads", "1"]), ("t2", ["--threads", "2"]),
                     ("t3", ["--threads", "3"]), ("staged", ["--threads", "2", "--executor", "staged"])):
    runs[label] = out_dir("nl_debris_" + label)
    run(debris + verlet + extra + ["--out", runs[label]])
for other in ("t2", "t3", "staged"):
    c.check(same_bits(runs["t1"], runs[other]),
            f"debris column with the lists: {other} gives the bits of 1 thread "
            f"({len(snapshots(runs['t1']))} snapshots)")
blocks = ["run", case("floating_block", "closed_tank.toml"), "--quiet", "--steps", "100",
          "--set", "sph.gravity=[0.0,0.0,-9.81]", "--set", "case.output_interval=0.005",
          "--set", "structure[0].min=[0.2,0.0,0.01]", "--set", "structure[0].max=[0.3,0.08,0.11]",
          "--set", 'case.modules=["sph","boundary","hbp","symplectic","blocks","cfl"]',
          "--set", "fluid.rheology.model=hbp", "--set", "fluid.rheology.K=0.01",
          "--set", "fluid.rheology.tau_y=5.0", "--set", "fluid.rheology.m=10.0",
          "--set", "fluid.rheology.viscous=implicit"] + verlet
b1, b2 = out_dir("nl_block_t1"), out_dir("nl_block_staged")
run(blocks + ["--threads", "1", "--out", b1])
run(blocks + ["--threads", "2", "--executor", "staged", "--out", b2])
c.check(same_bits(b1, b2) and open(b1 + "/blocks.csv").read() == open(b2 + "/blocks.csv").read(),
        "block in an HBP fluid with the lists: 1 thread and 2 staged give the same bits")

# Rebuilds on displacement.
tight = out_dir("nl_debris_tight")
run(debris + verlet + ["--set", "case.neighbor_skin=0.01", "--threads", "2", "--out", tight])
rb = run_json(tight)["neighbor_list"]["rebuilds"]
rb0 = run_json(runs["t2"])["neighbor_list"]["rebuilds"]
c.check(rb > 2 * rb0, f"a skin of 0.01 radius: {rb} rebuilds in 150 steps, {rb0} with the "
                      "default 0.1: particles moved more than half the skin")
# A re-sort (due every 10 steps) waits for a step whose start rebuilds the list, at most one
# more interval: at least 150 / 20 of them, each followed by a rebuild, and fewer rebuilds than
# with a re-sort every 10 steps regardless (the rule before, tried: 15 re-sorts, 15 rebuilds).
sorts = run_json(runs["t2"])["profile"]["engine.sort"]["calls"]
c.check(7 <= sorts < 15 and sorts <= rb0 < 15,
        f"the lists' re-sorts wait for their rebuilds: {sorts} re-sorts and {rb0} rebuilds in "
        "150 steps (a re-sort every 10 steps: 15 and 15)")

# Resume between rebuilds: the dam break, 400 steps at once against 308 + --resume 92, with a
# skin of 0.3 radius and a re-sort every 50 steps, so that the list of step 300 is still in use
# at 308 while particles have crossed cells since (a list built from the positions of step 308
# gives other bits: the break below).
dam_steps = ["run", case("dambreak"), "--quiet", "--threads", "2", "--set",
             "case.output_interval=0.05", "--set", "case.neighbor_skin=0.3", "--set",
             "case.sort_interval=50"] + verlet
whole, part = out_dir("nl_dam_whole"), out_dir("nl_dam_part")
run(dam_steps + ["--steps", "400", "--out", whole])
run(dam_steps + ["--steps", "308", "--out", part])
run(["run", case("dambreak"), "--resume", part + "/checkpoint.h5", "--steps", "92"] + dam_steps[2:])
with h5py.File(snapshots(whole)[-1]) as a, h5py.File(snapshots(part)[-1]) as b:
    same = a.attrs["time"] == b.attrs["time"] and all(
        a[k][()].tobytes() == b[k][()].tobytes() for k in a)
rw, rp = (run_json(d)["neighbor_list"]["rebuilds"] for d in (whole, part))
c.check(same and rw == rp, f"stopped at step 308 and resumed: the final snapshot has the "
                           f"uninterrupted run's bits; {rp} rebuilds against {rw}")
# A checkpoint of the cells' search resumed with the lists.
cells_half = out_dir("nl_debris_cells_half")
run(debris[:3] + ["75"] + debris[4:] + ["--threads", "2", "--out", cells_half])
p = run(["run", case("debris_collapse"), "--resume", cells_half + "/checkpoint.h5", "--steps",
         "20", "--quiet", "--threads", "2"] + debris[5:] + verlet, check=False)
c.check(p.returncode == 0 and run_json(cells_half)["neighbor_list"]["rebuilds"] >= 2,
        "a checkpoint of the cells' search resumes with the lists")

# A periodic slab (the column collapse, periodic in y, four particles thick: images of one
# particle within reach): the same flow as the cells' search, its front within 1e-4.
slab = ["run", case("column_collapse"), "--steps", "400", "--quiet", "--threads", "2"]
sc, sl = out_dir("nl_slab_cells"), out_dir("nl_slab_verlet")
run(slab + ["--out", sc])
run(slab + verlet + ["--out", sl])


def front(d):
    with h5py.File(snapshots(d)[-1]) as f:
        kind = f["kind"][:]
        return float(f["position"][kind == 0][:, 0].max())


a, b = front(sc), front(sl)
c.check(abs(a - b) <= 1e-4 * a, f"periodic slab after 400 steps: front {b:.6f} m with the lists, "
                                f"{a:.6f} m with the cells")
c.done()
