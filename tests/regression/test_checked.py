"""The checked build (SABO_CHECKED=ON: every access a node body makes to a field, a global or a
shared structure held to the node's declarations, and any access around its context refused
during a step; with AddressSanitizer and UBSan) runs real time steps:

- every built-in case for a few dozen steps (the dam break, the debris collapse, the floating
  block, the bonded column with and without the DEM sub-cycle, the coarse pier, the coarse valley
  over a reduced domain, the column collapse, the Poiseuille channel with implicit viscosity):
  no check fires, no sanitizer report, and the dam break's particles after its steps are the
  release build's to the bit (the checks observe; they change nothing);
- the access-fault plugin (tests/plugin/access_fault_plugin.cpp) in each of its four modes, a
  node that writes a field it declared only read, reads a structure it did not declare, reads
  a field from the store around its context, and reads the cell list around its context: each
  run is stopped in its first step with a message naming the node and the resource.

Breaks seen: the first run of this test found blocks.sum reading struct:blocks.bodies (each
body's slot range) without declaring it, and failed the floating block, bonded column, pier and
valley runs with "node 'blocks.sum' reads 'struct:blocks.bodies' without declaring it"; the
declaration fixed them. The DEM sub-cycle's kept contact candidates are compared with a
fresh search at each half-step that keeps them: with the default search_travel 0.1 dp the
coarse valley stopped at step 12 (a dam-terrain pair had come within sqrt(3) dp since the
search: the default became 0.02 dp and the check requires what the travel guarantees), and
without the re-sort test in search_due the bonded column and the coarse valley stopped at
step 10 ("a kept contact candidate ... names its partner ... by index ..., which is now
particle ..."). Without the checks (the release build) the plugin's four bodies run
to the end unnoticed: tests/unit/test_graph.cpp runs the same four faults in both builds and
requires exactly that."""
import os
import re

import h5py
import numpy as np

from common import Checks, SABO, case, out_dir, run_json
import subprocess

c = Checks()
BIN = os.environ.get("SABO_CHECKED_BIN", "")
FAULT = os.environ.get("SABO_ACCESS_FAULT_PLUGIN", "")
if not BIN or not FAULT:
    c.check(False, "SABO_CHECKED_BIN and SABO_ACCESS_FAULT_PLUGIN are not set (ctest sets them)")
    c.done()
SANITIZER = re.compile(r"ERROR: AddressSanitizer|runtime error:|ERROR: LeakSanitizer")


def sabo(binary, args):
    return subprocess.run([binary] + list(args), capture_output=True, text=True)


# Each case a few dozen steps, small enough that the instrumented build takes seconds.
CASES = [
    ("dambreak", [case("dambreak"), "--steps", "40", "--set", "sph.dp=0.03"]),
    ("debris", [case("debris_collapse"), "--steps", "30", "--set", "sph.dp=0.04",
                "--set", "boundary.basal=coulomb", "--set", "boundary.mu_base=0.4"]),
    ("debris_stress_implicit", [case("debris_collapse"), "--steps", "30", "--set", "sph.dp=0.04",
                                "--set", "fluid.rheology.viscous=implicit"]),
    ("floating_block", [case("floating_block"), "--steps", "30"]),
    ("bonded_column", [case("bonded_column"), "--steps", "30",
                       "--set", "structure[0].min=[0.34,0.1,0.0]",
                       "--set", "structure[0].max=[0.44,0.2,0.3]"]),
    ("bonded_subcycle", [case("bonded_column"), "--steps", "30",
                         "--set", "structure[0].min=[0.34,0.1,0.0]",
                         "--set", "structure[0].max=[0.44,0.2,0.3]",
                         "--set", "blocks.subcycle=true"]),
    ("pier_coarse", [case("pier", "coarse.toml"), "--steps", "30"]),
    ("valley_coarse", [case("valley", "coarse.toml"), "--steps", "20"]),
    # The neighbour lists (as the full valley runs): their rebuilds, refreshed cells and the
    # passes over them, with the blocks' contacts and the bonds on the refreshed cells.
    ("valley_coarse_verlet", [case("valley", "coarse.toml"), "--steps", "20",
                              "--set", "case.neighbor_list=verlet"]),
    ("column_collapse", [case("column_collapse"), "--steps", "20"]),
    ("poiseuille_implicit", [case("poiseuille", "coarse.toml"), "--steps", "30",
                             "--set", "fluid.rheology.viscous=implicit"]),
]
for name, args in CASES:
    d = out_dir("checked_" + name)
    p = sabo(BIN, ["run"] + args + ["--out", d, "--quiet", "--threads", "2"])
    report = SANITIZER.search(p.stderr)
    steps = run_json(d).get("steps") if os.path.exists(os.path.join(d, "run.json")) else None
    want = int(args[args.index("--steps") + 1])
    c.check(p.returncode == 0 and not report and steps == want,
            f"{name}: {steps} steps in the checked build, exit {p.returncode}"
            + (f", {p.stderr.strip().splitlines()[-1][:300]}" if p.returncode else "")
            + (" (a sanitizer report)" if report else ""))

# The checks observe and change nothing: the release build's dam break, bit for bit.
ref = out_dir("checked_dambreak_release")
p = sabo(SABO, ["run"] + CASES[0][1] + ["--out", ref, "--quiet", "--threads", "2"])
last = sorted(f for f in os.listdir(ref) if f.startswith("particles_"))[-1]
with h5py.File(os.path.join(ref, last)) as a, \
        h5py.File(os.path.join(os.path.join(os.environ.get("SABO_TEST_OUT", "/tmp/sabo-test-out"),
                                            "checked_dambreak"), last)) as b:
    same = all(np.array_equal(a[k][()], b[k][()]) for k in ("position", "velocity", "density"))
c.check(p.returncode == 0 and same,
        f"dam break: {last} of the checked build is the release build's, bit for bit")

# --- the access-fault plugin ----------------------------------------------------------------
WANT = {
    "write_field": r"node 'access_fault\.poke' writes field 'velocity' without declaring it",
    "read_struct": r"node 'access_fault\.poke' reads 'struct:cell_list' without declaring it",
    "store": r"node 'access_fault\.poke': field 'position' accessed directly during a step",
    "handle": r"node 'access_fault\.poke': the cell list accessed directly during a step",
}
base = open(case("still_tank")).read().replace(
    "[case]", '[case]\nmodules = ["sph", "boundary", "hbp", "symplectic", "cfl", "probes", "access_fault"]', 1)
for mode, want in WANT.items():
    d = out_dir("checked_fault_" + mode)
    path = d + "_case.toml"
    open(path, "w").write(base + f'\n[access_fault]\nmode = "{mode}"\n')
    p = sabo(BIN, ["--plugin", FAULT, "run", path, "--out", d, "--quiet", "--steps", "5"])
    err = p.stderr.strip().splitlines()[-1] if p.stderr.strip() else ""
    r = run_json(d) if os.path.exists(os.path.join(d, "run.json")) else {}
    c.check(p.returncode == 1 and re.search(want, err) is not None and r.get("status") == "failed"
            and r.get("steps") == 0,
            f"{mode}: stopped in step 0 naming the node and the resource ({err[:200]})")
c.done()
