"""Bad input: each error gives one message naming the key/line/file, a non-zero exit, and
nothing is written."""
import os
import re

from common import Checks, OUT, case, run

c = Checks()
base = open(case("still_tank")).read()
tmp = os.path.join(OUT, "bad_input")
os.makedirs(tmp, exist_ok=True)


def attempt(label, text, expect, extra=()):
    path = os.path.join(tmp, label + ".toml")
    if text is not None:
        with open(path, "w") as f:
            f.write(text)
    out = os.path.join(tmp, label + "_out")
    p = run(["run", path, "--out", out, "--quiet"] + list(extra), check=False)
    lines = [l for l in p.stderr.strip().splitlines() if l]
    ok = (p.returncode != 0 and len(lines) == 1 and re.search(expect, lines[0]) is not None
          and not os.path.exists(out))
    c.check(ok, f"{label}: exit {p.returncode}, message {lines!r}")


attempt("unknown_key", base.replace("alpha_h = 0.1", "alpha_hh = 0.1"), r"unknown_key\.toml:\d+: unknown key 'sph\.alpha_hh'")
attempt("wrong_type", base.replace("dp = 0.02", 'dp = "fine"'), r"wrong_type\.toml:\d+: key 'sph\.dp' must be a number")
attempt("missing_file", None, r"missing_file\.toml: cannot open")
attempt("fill_outside", base.replace("max = [0.2, 0.2, 0.3]", "max = [0.2, 0.2, 0.9]"),
        r"fill_outside\.toml:\d+: fill 'fluid\.box\[0\]' lies outside the domain")
attempt("negative_dp", base.replace("dp = 0.02", "dp = -0.02"), r"negative_dp\.toml:\d+: key 'sph\.dp' must be > 0")
attempt("bad_set", base, r"unknown key 'sph\.nonsense'", ["--set", "sph.nonsense=1"])
attempt("syntax", base.replace("[domain]", "[domain"), r"syntax\.toml:\d+:\d+: ")
# Rheology: the ideal yield-stress laws are unbounded at rest, a Coulomb base needs its
# coefficient, and a key the law does not use is unknown.
rheo = base.replace("[[fluid.box]]", "[fluid.rheology]\nmodel = \"bingham\"\nK = 1.0\ntau_y = 10.0\n\n[[fluid.box]]")
attempt("bingham_no_cap", rheo, r"bingham_no_cap\.toml:\d+: key 'fluid\.rheology\.eta_max' is required by the ideal 'bingham' law")
attempt("coulomb_no_mu", rheo.replace("tau_y = 10.0", "tau_y = 10.0\neta_max = 50.0"),
        r"coulomb_no_mu\.toml:\d+: key 'boundary\.mu_base' .*required", ["--set", "boundary.basal=coulomb"])
attempt("newtonian_with_m", rheo.replace('"bingham"', '"newtonian"').replace("tau_y = 10.0", "m = 10.0"),
        r"newtonian_with_m\.toml:\d+: unknown key 'fluid\.rheology\.m'")
# Structures (blocks): material range, geometry outside the domain or overlapping walls or
# each other, a split finer than the particles.
blk = open(case("floating_block")).read()
attempt("structure_nu", blk.replace("nu = 0.3", "nu = 0.7"), r"structure_nu\.toml:\d+: key 'structure\[0\]\.nu' must be in \[0, 0\.5\)")
attempt("structure_outside", blk.replace("max = [0.4, 0.08, 0.42]", "max = [0.4, 0.08, 0.6]"),
        r"structure_outside\.toml:\d+: key 'structure\[0\]\.max' lies outside the domain on axis z")
attempt("structure_in_wall", blk.replace("min = [0.2, 0.0, 0.22]", "min = [0.2, 0.0, -0.01]"),
        r"structure_in_wall\.toml: structure 'float' overlaps a wall")
attempt("structures_overlap", blk + blk[blk.index("[[structure]]"):blk.index("[[probe]]")].replace(
    '"float"', '"other"').replace("min = [0.2, 0.0, 0.22]", "min = [0.3, 0.0, 0.3]"),
        r"structures_overlap\.toml: structure '(float|other)' overlaps structure '(float|other)'")
attempt("structure_split", blk.replace("nu = 0.3", "nu = 0.3\nsplit = [20, 1, 1]"),
        r"structure_split\.toml: structure 'float' is 10 particles along x, fewer than its split 20")
# Loads and bonds: a load on a structure that does not exist or a block outside the split grid,
# bonds without the blocks module, alpha out of range, a missing strength.
bc = open(case("bonded_column")).read()
attempt("load_structure", bc + '[[load]]\nstructure = "pier"\nforce = [1.0, 0.0, 0.0]\n',
        r"load_structure\.toml:\d+: key 'load\[0\]\.structure' no \[\[structure\]\] is named 'pier'")
attempt("load_block", bc + '[[load]]\nstructure = "column"\nblock = [0, 0, 3]\nforce = [1.0, 0.0, 0.0]\n',
        r"load_block\.toml:\d+: key 'load\[0\]\.block' must be 3 integers")
attempt("bonds_no_blocks", bc.replace('"blocks", "bonds"', '"bonds"'),
        r"bonds_no_blocks\.toml:\d+: key 'case\.modules' module 'bonds' needs module 'blocks'")
attempt("bonds_alpha", bc.replace("alpha = 0.4", "alpha = 1.5"),
        r"bonds_alpha\.toml:\d+: key 'bonds\.alpha' must be in \[0, 1\]")
attempt("bonds_no_strength", bc.replace("sigma_t0 = 5e3\n", ""),
        r"bonds_no_strength\.toml:\d+: key 'bonds\.sigma_t0' ")
attempt("bonds_structures", bc.replace("to_foundation = true", 'to_foundation = true\nstructures = ["pier"]'),
        r"bonds_structures\.toml:\d+: bonds\.structures names 'pier', which is no \[\[structure\]\]")
c.done()
