"""Determinism: dambreak for 200 steps gives bitwise-identical snapshots with 1, 2, 3, 4 and 7
threads,
and with the graph and the staged executor; so does the debris column with the hbp module
(pressure-dependent yield stress, Coulomb base; Morris and stress-divergence forms; implicit
viscosity, also on 3 threads), and a rigid block in water (fluid force, contacts with the floor,
with and without an HBP fluid, explicit and implicit), bonded
blocks without fluid through their first breaks (the cantilever) and with water striking them,
both also with the DEM sub-cycle. Snapshots written from the store (case.output_overlap =
false) are the same as the copies written beside the steps, and pair nodes run each alone
(case.fuse_pairs = false) give the same bits as sharing one neighbour search.
The blocks' and bonds' own series (blocks.csv, bonds.csv, bonds.h5) and the probes' (probes.csv:
the dam break's level, top, front and pressure probes, found through the cell list and re-binned
at each sample) must match too. Break tried for probes.csv: the probes' values put in the row
in the order the threads finished them: 1 and 3 threads differ from the first row on. (Its 9
digits do not show a sum's round-off: the level's sums cut into chunks by the thread count
leave it unchanged; the probes' sums are tested to the bit in tests/unit/test_probes.cpp.)

Break tried for the thread counts: binning the cell list's particles with one atomic counter
per cell (the classic parallel counting sort, whose order inside a cell follows the schedule)
instead of each chunk's fixed offsets makes 1 thread differ from 2, 3, 4 and 7 threads, and from
the staged executor, in the dam break and the bonded columns (snapshots, probes.csv, blocks.csv,
bonds.csv). A thread-count-dependent tree for the conjugate gradient's dot products did not
show: its double sums end cast to float."""
import os

import h5py
import numpy as np

from common import Checks, case, out_dir, run

c = Checks()
# dp 0.03 (the default) keeps the three runs short; determinism does not depend on resolution.
dambreak = ["run", case("dambreak"), "--steps", "200", "--quiet", "--set", "sph.dp=0.03",
            "--set", "case.output_interval=0.02"]
# The debris column at dp 0.04 for 150 steps: the cap, the yield stress and the Coulomb base
# all act from the first steps (the column starts to slump at once).
debris = ["run", case("debris_collapse"), "--steps", "150", "--quiet", "--set", "sph.dp=0.04",
          "--set", "case.output_interval=0.005", "--set", "boundary.basal=coulomb",
          "--set", "boundary.mu_base=0.4"]
stress = ["--set", "fluid.rheology.form=stress"]
# Implicit viscosity: the column with a no-slip base (the solve refuses the Coulomb one); its
# CG's sums run in fixed chunks, so 3 threads (oversubscribed here) give the same bits too.
debris_implicit = ["run", case("debris_collapse"), "--steps", "150", "--quiet",
                   "--set", "sph.dp=0.04", "--set", "case.output_interval=0.005",
                   "--set", "fluid.rheology.viscous=implicit"]
# Blocks: the closed tank with gravity and the block started 1 cm above the floor, 300 steps:
# it sinks through the water and strikes the floor (contacts) at about 0.05 s. With an HBP fluid
# for 100 steps: the viscous reaction on the block.
blocks_base = ["run", case("floating_block", "closed_tank.toml"), "--quiet",
               "--set", "sph.gravity=[0.0,0.0,-9.81]", "--set", "case.output_interval=0.005",
               "--set", "structure[0].min=[0.2,0.0,0.01]",
               "--set", "structure[0].max=[0.3,0.08,0.11]"]
blocks = blocks_base + ["--steps", "300"]
blocks_hbp = blocks_base + ["--steps", "100", "--set",
                       'case.modules=["sph","boundary","hbp","symplectic","blocks","cfl"]',
                       "--set", "fluid.rheology.model=hbp", "--set", "fluid.rheology.K=0.01",
                       "--set", "fluid.rheology.tau_y=5.0", "--set", "fluid.rheology.m=10.0"]
# With implicit viscosity: the block's viscous reaction from the solved velocity.
blocks_hbp_implicit = blocks_hbp + ["--set", "fluid.rheology.viscous=implicit"]
# Bonds: the cantilever column to past its first breaks at about 0.21 s (6,000 steps of a few
# hundred particles); the bonded column moved next to the water so the surge strikes it within
# the 300 steps.
bonds = ["run", case("bonded_column", "cantilever.toml"), "--quiet"]
bonds_fluid = ["run", case("bonded_column"), "--quiet", "--steps", "300",
               "--set", "case.output_interval=0.005",
               "--set", "structure[0].min=[0.34,0.1,0.0]", "--set", "structure[0].max=[0.44,0.2,0.3]"]
# The DEM sub-cycle (blocks.subcycle): the same two cases with the blocks in sub-steps.
subcycle = ["--set", "blocks.subcycle=true"]
# case.output_overlap = false: every snapshot written from the particles while the step waits;
# the same files as the copies written beside the steps.
direct = ["--set", "case.output_overlap=false"]
# Each pair node alone (case.fuse_pairs = false) against hbp.strain_rate and sph.forces sharing
# one neighbour search: the same bits.
nofuse = ["--set", "case.fuse_pairs=false"]
runs = {}
for label, args, extra in (
        ("t1_graph", dambreak, ["--threads", "1"]), ("t2_graph", dambreak, ["--threads", "2"]),
        ("t2_staged", dambreak, ["--threads", "2", "--executor", "staged"]),
        # More threads than this machine's cores (oversubscribed is fine for determinism):
        # other partitions of every parallel loop and other interleavings of the graph's nodes.
        ("t3_graph", dambreak, ["--threads", "3"]), ("t4_graph", dambreak, ["--threads", "4"]),
        ("t7_graph", dambreak, ["--threads", "7"]),
        # Snapshots written from the store (no copy) against the copied ones of t1_graph.
        ("t1_direct", dambreak + direct, ["--threads", "1"]),
        ("hbp_t1_graph", debris, ["--threads", "1"]), ("hbp_t2_graph", debris, ["--threads", "2"]),
        ("hbp_t2_staged", debris, ["--threads", "2", "--executor", "staged"]),
        ("hbp_t2_nofuse", debris + nofuse, ["--threads", "2"]),
        ("hbps_t1_graph", debris + stress, ["--threads", "1"]),
        ("hbps_t2_graph", debris + stress, ["--threads", "2"]),
        ("hbpi_t1_graph", debris_implicit, ["--threads", "1"]),
        ("hbpi_t3_graph", debris_implicit, ["--threads", "3"]),
        ("hbpi_t7_graph", debris_implicit, ["--threads", "7"]),
        ("hbpi_t2_staged", debris_implicit, ["--threads", "2", "--executor", "staged"]),
        ("hbpi_t1_nofuse", debris_implicit + nofuse, ["--threads", "1"]),
        ("blkhi_t1_graph", blocks_hbp_implicit, ["--threads", "1"]),
        ("blkhi_t2_staged", blocks_hbp_implicit, ["--threads", "2", "--executor", "staged"]),
        ("blkhi_t2_nofuse", blocks_hbp_implicit + nofuse, ["--threads", "2"]),
        ("blk_t1_graph", blocks, ["--threads", "1"]), ("blk_t2_graph", blocks, ["--threads", "2"]),
        ("blk_t2_staged", blocks, ["--threads", "2", "--executor", "staged"]),
        ("blk_t1_direct", blocks + direct, ["--threads", "1"]),
        ("blk_t4_graph", blocks, ["--threads", "4"]),
        ("blkh_t1_graph", blocks_hbp, ["--threads", "1"]),
        ("blkh_t2_graph", blocks_hbp, ["--threads", "2"]),
        ("bnd_t1_graph", bonds, ["--threads", "1"]), ("bnd_t2_graph", bonds, ["--threads", "2"]),
        ("bnd_t2_staged", bonds, ["--threads", "2", "--executor", "staged"]),
        ("bndf_t1_graph", bonds_fluid, ["--threads", "1"]),
        ("bndf_t2_graph", bonds_fluid, ["--threads", "2"]),
        ("bndf_t2_staged", bonds_fluid, ["--threads", "2", "--executor", "staged"]),
        ("bnd_sc_t1_graph", bonds + subcycle, ["--threads", "1"]),
        ("bnd_sc_t2_graph", bonds + subcycle, ["--threads", "2"]),
        ("bndf_sc_t1_graph", bonds_fluid + subcycle, ["--threads", "1"]),
        ("bndf_sc_t2_staged", bonds_fluid + subcycle, ["--threads", "2", "--executor", "staged"]),
        ("bndf_sc_t7_graph", bonds_fluid + subcycle, ["--threads", "7"])):
    d = out_dir("determinism_" + label)
    run(args + ["--out", d] + extra)
    runs[label] = d


def snapshot(d, k):
    with h5py.File(f"{d}/particles_{k:05d}.h5") as f:
        return {name: f[name][:] for name in f}, float(f.attrs["time"])


import glob
import json
# The fused runs did fuse (one profile entry for the shared search) and the others did not, or
# the comparisons above would compare a code path with itself.
for fused, alone in (("hbp_t1_graph", "hbp_t2_nofuse"), ("hbpi_t1_graph", "hbpi_t1_nofuse"),
                     ("blkhi_t1_graph", "blkhi_t2_nofuse")):
    with open(runs[fused] + "/run.json") as f:
        pf = json.load(f)["profile"]
    with open(runs[alone] + "/run.json") as f:
        pa = json.load(f)["profile"]
    c.check("hbp.strain_rate+sph.forces" in pf and "sph.forces" not in pf,
            f"{fused}: hbp.strain_rate and sph.forces share one node")
    c.check("hbp.strain_rate" in pa and "sph.forces" in pa, f"{alone}: two nodes")
for base, others in (("t1_graph", ("t2_graph", "t2_staged", "t1_direct", "t3_graph", "t4_graph",
                                  "t7_graph")),
                     ("hbp_t1_graph", ("hbp_t2_graph", "hbp_t2_staged", "hbp_t2_nofuse")),
                     ("hbps_t1_graph", ("hbps_t2_graph",)),
                     ("hbpi_t1_graph", ("hbpi_t3_graph", "hbpi_t7_graph", "hbpi_t2_staged",
                                       "hbpi_t1_nofuse")),
                     ("blkhi_t1_graph", ("blkhi_t2_staged", "blkhi_t2_nofuse")),
                     ("blk_t1_graph", ("blk_t2_graph", "blk_t2_staged", "blk_t1_direct", "blk_t4_graph")),
                     ("blkh_t1_graph", ("blkh_t2_graph",)),
                     ("bnd_t1_graph", ("bnd_t2_graph", "bnd_t2_staged")),
                     ("bndf_t1_graph", ("bndf_t2_graph", "bndf_t2_staged")),
                     ("bnd_sc_t1_graph", ("bnd_sc_t2_graph",)),
                     ("bndf_sc_t1_graph", ("bndf_sc_t2_staged", "bndf_sc_t7_graph"))):
    n = len(glob.glob(runs[base] + "/particles_*.h5"))
    c.check(n >= 3, f"{base}: {n} snapshots to compare")
    for other in others:
        same = True
        for k in range(n):
            a, ta = snapshot(runs[base], k)
            b, tb = snapshot(runs[other], k)
            same &= ta == tb and a.keys() == b.keys() and all(
                a[x].dtype == b[x].dtype and np.array_equal(a[x].view(np.uint8), b[x].view(np.uint8))
                for x in a)
        c.check(same, f"{base} and {other}: all {n} snapshots bitwise identical")
        for series in ("blocks.csv", "bonds.csv", "probes.csv"):
            if os.path.exists(runs[base] + "/" + series):
                with open(runs[base] + "/" + series) as fa, open(runs[other] + "/" + series) as fb:
                    c.check(fa.read() == fb.read(), f"{base} and {other}: {series} identical")
        if os.path.exists(runs[base] + "/bonds.h5"):
            with h5py.File(runs[base] + "/bonds.h5") as fa, h5py.File(runs[other] + "/bonds.h5") as fb:
                nbroken = fa["time"].shape[0]
                # The cantilever must pass through its breaks for the comparison to cover them.
                c.check(fa.keys() == fb.keys() and all(np.array_equal(fa[k][:], fb[k][:]) for k in fa)
                        and (nbroken > 0 or not base.startswith("bnd_")),
                        f"{base} and {other}: bonds.h5 identical ({nbroken} broken bonds)")
c.done()
