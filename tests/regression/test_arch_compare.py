"""The SIMD (x86-64-v3, AVX2) and the portable build give the same bits: the dam break with
coefh = 1.5 (2h = 5.2 dp: about 590 neighbours inside the fluid, so a particle's fluid part
outgrows one NeighborBatch piece of 512 and is handed over in two) for 40 steps, every snapshot
compared byte for byte. The two builds share no instruction in the pair loops (AVX2 candidate
test and vectorised kernels against the scalar loops), but the same IEEE operations in the same
order (-ffp-contract=off, lane sums in a fixed order, pieces cut at the same entries).
356 of its 2,860 fluid particles have more than 504 fluid neighbours at the start.
Break tried: the portable build's scalar candidate test handing a part over at 512 entries
instead of where the SIMD one does (after 504, at a vector's start; the rule before issue 21)
made every snapshot after the first differ: this failed. The same comparison runs with the
neighbour lists (case.neighbor_list = "verlet")."""
import glob
import json
import os
import subprocess

import h5py

from common import Checks, case, out_dir, run

c = Checks()
PORTABLE = os.environ["SABO_PORTABLE"]
args = ["run", case("dambreak"), "--steps", "40", "--quiet", "--threads", "2",
        "--set", "sph.dp=0.03", "--set", "sph.coefh=1.5", "--set", "case.output_interval=0.002"]
# The neighbour lists too (case.neighbor_list = "verlet": AVX2 gathers of the positions
# against the scalar loop over a row).
for label, extra in (("cells", []), ("verlet", ["--set", "case.neighbor_list=verlet"])):
    simd, port = out_dir("arch_simd_" + label), out_dir("arch_portable_" + label)
    run(args + extra + ["--out", simd])
    p = subprocess.run([PORTABLE] + args + extra + ["--out", port], capture_output=True, text=True)
    c.check(p.returncode == 0, f"the portable build's run (exit {p.returncode}){p.stderr[-500:]}")

    files = sorted(os.path.basename(f) for f in glob.glob(os.path.join(simd, "particles_*.h5")))
    c.check(len(files) >= 10, f"{label}: {len(files)} snapshots to compare")
    differ = []
    for f in files:
        with h5py.File(os.path.join(simd, f)) as a, h5py.File(os.path.join(port, f)) as b:
            if set(a) != set(b) or any(a[k][()].tobytes() != b[k][()].tobytes() for k in a):
                differ.append(f)
    c.check(not differ, f"{label}: x86-64-v3 and portable builds: all {len(files)} snapshots "
                        f"bitwise identical{' - differ: ' + str(differ) if differ else ''}")
# The portable run is the scalar build indeed (run.json's build).
with open(os.path.join(port, "run.json")) as fp:
    arch = json.load(fp)["build"]["arch"]
c.check(arch == "portable", f"the second run's build: arch {arch}")
c.done()
