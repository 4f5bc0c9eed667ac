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
# Implicit viscosity solves the Morris form without a Coulomb base; its keys belong to it.
newt = rheo.replace('"bingham"', '"newtonian"').replace("tau_y = 10.0\n", "")
attempt("implicit_stress", newt, r"key 'fluid\.rheology\.viscous' .*Morris form",
        ["--set", "fluid.rheology.viscous=implicit", "--set", "fluid.rheology.form=stress"])
attempt("implicit_coulomb", newt, r"key 'boundary\.basal' .*implicit",
        ["--set", "fluid.rheology.viscous=implicit", "--set", "boundary.basal=coulomb",
         "--set", "boundary.mu_base=0.3"])
attempt("explicit_tolerance", newt, r"unknown key 'fluid\.rheology\.tolerance'",
        ["--set", "fluid.rheology.tolerance=1e-5"])
# Structures (blocks): material range, geometry outside the domain or overlapping walls or
# each other, a split finer than the particles.
blk = open(case("floating_block")).read()
attempt("structure_nu", blk.replace("nu = 0.3", "nu = 0.7"), r"structure_nu\.toml:\d+: key 'structure\[0\]\.nu' must be in \[0, 0\.5\)")
attempt("structure_outside", blk.replace("max = [0.4, 0.08, 0.42]", "max = [0.4, 0.08, 0.6]"),
        r"structure_outside\.toml:\d+: key 'structure\[0\]\.max' lies outside the domain on axis z")
attempt("structure_in_wall", blk.replace("min = [0.2, 0.0, 0.22]", "min = [0.2, 0.0, -0.01]"),
        r"structure_in_wall\.toml:\d+: structure 'float' overlaps a wall")
attempt("structures_overlap", blk + blk[blk.index("[[structure]]"):blk.index("[[probe]]")].replace(
    '"float"', '"other"').replace("min = [0.2, 0.0, 0.22]", "min = [0.3, 0.0, 0.3]"),
        r"structures_overlap\.toml:\d+: structure 'other' overlaps structure 'float' \(.*structures_overlap\.toml:\d+\): their boxes share a volume")
attempt("structure_split", blk.replace("nu = 0.3", "nu = 0.3\nsplit = [20, 1, 1]"),
        r"structure_split\.toml:\d+: structure 'float' is 10 particles along x, fewer than its split 20")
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
# Geometry, checked before any particle is made (Module::check_geometry): a fill entirely in a
# wall, a structure sunk into one, a tank whose wall layers leave the domain, a terrain that
# covers none of the domain.
db = open(case("dambreak")).read()
attempt("fill_in_wall", db.replace("[boundary]", "[[fluid.box]]\nmin = [0.92, 0.26, 0.02]\n"
                                   "max = [1.0, 0.34, 0.3]\n\n[boundary]"),
        r"fill_in_wall\.toml:\d+: fill 'fluid\.box\[1\]' lies entirely in wall material "
        r"\(boundary\.box\[0\]\): it would make no fluid")
attempt("structure_sunk", blk.replace("min = [0.2, 0.0, 0.22]", "min = [0.2, 0.0, -0.05]"),
        r"structure_sunk\.toml:\d+: structure 'float': [\d.]+ % of it lies in wall material "
        r"\(boundary\.tank\[0\]\): move it clear, or set cut_by_walls = true")
attempt("tank_outside", base.replace("min = [-0.1, -0.1, -0.1]", "min = [-0.02, -0.1, -0.1]"),
        r"tank_outside\.toml:\d+: 'boundary\.tank\[0\]' puts wall particles outside the domain "
        r"on axis x: they reach -0.03 to 0.23 m, the domain is -0.02 to 0.3 m")
valley = open(os.path.join(os.path.dirname(case("valley")), "coarse.toml")).read()
asc = open(os.path.join(os.path.dirname(case("valley")), "valley.asc")).read()
with open(os.path.join(tmp, "valley.asc"), "w") as f:
    f.write(asc)
attempt("terrain_nowhere", valley.replace('file = "valley.asc"', 'file = "valley.asc"\nshift = [5000.0, 0.0, 0.0]'),
        r"terrain_nowhere\.toml:\d+: 'boundary\.terrain\[0\]' gives no ground anywhere in the "
        r"domain: its grid spans x 5000 to 6000")

# Probes: a height or top probe reads a vertical line, which a periodic z axis has no end of; a
# type the module does not know is named with the ones it does.
attempt("probe_periodic_z", base.replace("[domain]", "[domain]\nperiodic = [false, false, true]")
        .replace("dp = 0.02", "dp = 0.02\nc0 = 20.0"),
        r"probe_periodic_z\.toml:\d+: key 'probe\[1\]\.type' 'height' reads a vertical line, which "
        r"needs a closed z axis")
attempt("probe_type", base.replace('type = "height"', 'type = "level"'),
        r"probe_type\.toml:\d+: key 'probe\[1\]\.type' is 'level', expected one of: height, top, ")

# What set-up will trim, and holes in a terrain, are reported in the log before any particle
# is made (a NODATA hole is a warning naming where it is).
rows = asc.splitlines()
head = [r for r in rows if r[:1].isalpha()]
ncols, nrows = int(head[0].split()[1]), int(head[1].split()[1])
grid = [r.split() for r in rows[len(head):]]
# cells: columns 200-203 (x 500-510 m), rows 56-61 from the north (y -5 to 10 m)
for r in range(56, 62):
    for col in range(200, 204):
        grid[r][col] = "-9999"
with open(os.path.join(tmp, "holes.asc"), "w") as f:
    f.write("\n".join(head + [" ".join(r) for r in grid]) + "\n")
holes = os.path.join(tmp, "holes.toml")
with open(holes, "w") as f:
    f.write(valley.replace('file = "valley.asc"', 'file = "holes.asc"'))
p = run(["info", holes], check=False)
hole = re.search(r"terrain 'boundary\.terrain\[0\]' \(.*holes\.toml:\d+\): (\d+) of the domain's "
                 r"\d+ lattice columns fall on NODATA cells, within x ([\d.]+) to ([\d.]+), "
                 r"y (-?[\d.]+) to (-?[\d.]+) m", p.stderr)
c.check(p.returncode == 0 and hole is not None, f"a NODATA hole is reported: {p.stderr[-600:]!r}")
if hole:
    # Lattice columns next to a NODATA cell centre have no bilinear surface: the hole's
    # cells (centres x 501.25-508.75, y -3.75-8.75) widened by up to one cell (2.5 m).
    x0, x1, y0, y1 = (float(v) for v in hole.groups()[1:])
    c.check(498.75 <= x0 <= 501.25 and 508.75 <= x1 <= 511.25 and -6.25 <= y0 <= -3.75
            and 8.75 <= y1 <= 11.25, f"the hole lies at x {x0}-{x1}, y {y0}-{y1} m")
trim = re.search(r"fill 'fluid\.box\[0\]' \(.*holes\.toml:\d+\): ([\d.]+) % of it lies in wall "
                 r"material or within dp/2 of it \(boundary\.terrain\[0\]\)", p.stderr)
c.check(trim is not None, "the share of the debris box drawn into the ground is reported")
c.done()
