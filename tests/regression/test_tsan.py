"""ThreadSanitizer: the determinism cases on the graph executor (nodes that overlap wherever their
declarations allow, and parallel loops inside them) with 2 and 4 threads in the TSan build
(SABO_TSAN=ON, linked to a oneTBB built with TSan: scripts/tsan_tbb.sh), without one report;
and the two thread counts give the same bits, as in the release build.

The cases: the dam break (the SPH passes, fused), the debris column with implicit viscosity
(the HBP passes and the conjugate-gradient solve), the same with the neighbour lists, and the bonded column struck by water with the
DEM sub-cycle (blocks, contacts, bonds and their hooks in blocks.integrate) — each a few steps,
as TSan runs about 10 times slower.

Deliberate break tried: a plain `race_ += 1.0` on a module member from symplectic.predictor's
parallel loop over the particles makes TSan report a data race in every case here (exit 66), and
the test fail. (The same `+=` in blocks.sum's loop over the bonded column's few bodies went
unreported: TSan sees only races that happen, and one thread ran all those tasks.)"""
import os
import re
import subprocess

import h5py
import numpy as np

from common import Checks, case, out_dir, run_json

c = Checks()
BIN = os.environ.get("SABO_TSAN_BIN", "")
if not BIN:
    c.check(False, "SABO_TSAN_BIN is not set (ctest sets it)")
    c.done()
ENV = dict(os.environ, TSAN_OPTIONS="halt_on_error=0 second_deadlock_stack=1")

CASES = [
    ("dambreak", [case("dambreak"), "--steps", "12", "--set", "sph.dp=0.04"]),
    ("debris_implicit", [case("debris_collapse"), "--steps", "12", "--set", "sph.dp=0.05",
                         "--set", "fluid.rheology.viscous=implicit"]),
    # The neighbour lists: their rebuild (per-thread buffers) at the first step and the re-sort
    # of step 10, and the passes over them.
    ("debris_verlet", [case("debris_collapse"), "--steps", "12", "--set", "sph.dp=0.05",
                       "--set", "fluid.rheology.viscous=implicit",
                       "--set", "case.neighbor_list=verlet"]),
    ("bonds_subcycle", [case("bonded_column"), "--steps", "12",
                        "--set", "structure[0].min=[0.34,0.1,0.0]",
                        "--set", "structure[0].max=[0.44,0.2,0.3]",
                        "--set", "blocks.subcycle=true"]),
]


def last_snapshot(d):
    return os.path.join(d, sorted(f for f in os.listdir(d) if f.startswith("particles_"))[-1])


for name, args in CASES:
    dirs = []
    for t in (2, 4):
        d = out_dir(f"tsan_{name}_t{t}")
        p = subprocess.run([BIN, "run"] + args + ["--out", d, "--quiet", "--threads", str(t),
                                                  "--executor", "graph",
                                                  "--set", "case.output_interval=1e-4"],
                           capture_output=True, text=True, env=ENV)
        races = len(re.findall(r"WARNING: ThreadSanitizer", p.stderr))
        first = re.search(r"WARNING: ThreadSanitizer: [^\n]*\n(?:[^\n]*\n){0,6}", p.stderr)
        c.check(p.returncode == 0 and races == 0,
                f"{name}, {t} threads: exit {p.returncode}, {races} ThreadSanitizer reports"
                + (f"; the first:\n{first.group(0)}" if first else ""))
        dirs.append(d)
    with h5py.File(last_snapshot(dirs[0])) as a, h5py.File(last_snapshot(dirs[1])) as b:
        same = all(np.array_equal(a[k][()], b[k][()]) for k in ("position", "velocity", "density"))
    c.check(same, f"{name}: 2 and 4 threads give the same bits in the TSan build")
c.done()
