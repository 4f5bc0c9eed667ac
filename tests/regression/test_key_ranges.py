"""Every number a case file gives is typed and range-checked: a value outside its key's range
(NaN and infinity included) stops `sabo run` with one error message (after any log lines)
that names the file, the key's own line, the key, its range and the value, and nothing is
written.

The audit is complete by construction twice over: Section::number and Section::integer cannot
be called without a Range (engine/io/config.hpp), and this test finds every key the engine
and the modules read as a number in their sources and fails for one it has no bad value for.
"""
import os
import re
import shutil

from common import Checks, OUT, ROOT, case, run

c = Checks()
tmp = os.path.join(OUT, "key_ranges")
os.makedirs(tmp, exist_ok=True)

tank = open(case("still_tank")).read()
rheo = (tank + '\n[fluid.rheology]\nmodel = "hbp"\nK = 1.0\nm = 100.0\n'
        '\n[boundary]\nbasal = "coulomb"\nmu_base = 0.3\n')
# The implicit viscous solve's keys (it refuses the Coulomb base).
rheo_implicit = tank + '\n[fluid.rheology]\nmodel = "hbp"\nK = 1.0\nm = 100.0\nviscous = "implicit"\n'
bonded = open(case("bonded_column")).read()
cantilever = open(os.path.join(ROOT, "cases", "bonded_column", "cantilever.toml")).read()
dambreak = open(case("dambreak")).read()
mdbc = open(case("still_tank", "mdbc.toml")).read()  # [boundary] condition = "mdbc"
valley = open(os.path.join(ROOT, "cases", "valley", "coarse.toml")).read()
# The neighbour lists' key (read with case.neighbor_list = "verlet" only).
tank_lists = tank.replace("[case]\n", '[case]\nneighbor_list = "verlet"\n', 1)
shutil.copy(os.path.join(ROOT, "cases", "valley", "valley.asc"), tmp)  # the terrain it reads
# The dam break with its obstacle as a mesh (a box as an ASCII STL, in tmp beside the case).
with open(os.path.join(tmp, "obstacle.stl"), "w") as f:
    lo, hi = (0.9, 0.24, 0.0), (1.02, 0.36, 0.45)
    corner = lambda i: tuple(hi[a] if i >> a & 1 else lo[a] for a in range(3))
    f.write("solid box\n")
    for q in [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]:
        for t in ((q[0], q[1], q[2]), (q[0], q[2], q[3])):
            f.write("facet normal 0 0 0\nouter loop\n" + "".join(
                "vertex %r %r %r\n" % corner(v) for v in t) + "endloop\nendfacet\n")
    f.write("endsolid box\n")
dbmesh = re.sub(r"\[\[boundary\.box\]\]\nmin = .*\nmax = .*\nlayers = 2\n",
                '[[boundary.mesh]]\nfile = "obstacle.stl"\n', dambreak)


def put(text, header, key, value):
    """The case text with `key = value` as the first line of the first table `header` (an
    existing `key` there removed), and that line's number (1-based)."""
    lines = text.splitlines()
    if header not in [l.strip() for l in lines]:
        lines += ["", header]
    h = [l.strip() for l in lines].index(header)
    end = next((i for i in range(h + 1, len(lines)) if lines[i].lstrip().startswith("[")),
               len(lines))
    body = [l for l in lines[h + 1:end] if not re.match(rf"\s*{re.escape(key)}\s*=", l)]
    lines = lines[:h + 1] + [f"{key} = {value}"] + body + lines[end:]
    return "\n".join(lines) + "\n", h + 2


def got(value):
    """How the message prints the offending value (C's %.6g): an array's first non-finite
    component, or the number itself."""
    parts = [float(v) for v in value.strip("[]").split(",")]
    bad = [v for v in parts if v != v or abs(v) == float("inf")]
    return "%.6g" % (bad[0] if bad else parts[0])


def table_key(header, key):
    """'[[structure]]', 'E' -> 'structure[0].E'; '[sph]', 'dp' -> 'sph.dp'."""
    name = header.strip("[]")
    return f"{name}[0].{key}" if header.startswith("[[") else f"{name}.{key}"


# (base text, table, key, bad value, what the message must say it must be)
BAD = [
    (tank, "[case]", "end_time", "0.0", "> 0"),
    (tank, "[case]", "output_interval", "-0.1", "> 0"),
    (tank, "[case]", "sample_interval", "0", "> 0"),
    (tank, "[case]", "checkpoint_interval", "-1.0", ">= 0"),
    (tank, "[case]", "checkpoint_wall_interval", "nan", "finite"),
    (tank, "[case]", "sort_interval", "0", ">= 1"),
    (tank, "[case]", "max_particles", "-5", ">= 0"),
    (tank, "[case]", "max_excluded_fraction", "1.5", "in [0, 1]"),
    (tank_lists, "[case]", "neighbor_skin", "1.5", "in (0, 1]"),
    (tank, "[sph]", "dp", "inf", "finite"),
    (tank, "[sph]", "coefh", "10.0", "in [0.5, 4]"),
    (tank, "[sph]", "gamma", "0.5", "in [1, 10]"),
    (tank, "[sph]", "alpha_h", "-0.1", "in [0, 10]"),
    (tank, "[sph]", "beta_h", "20.0", "in [0, 10]"),
    (tank, "[sph]", "delta", "2.0", "in [0, 1]"),
    (tank, "[sph]", "rho_min_ratio", "1.0", "in (0, 1)"),
    (tank, "[sph]", "rho_max_ratio", "0.9", "> 1"),
    (tank, "[sph]", "v_est", "-1.0", ">= 0"),
    (tank, "[sph]", "coefsound", "0.0", "> 0"),
    (tank, "[sph]", "c0", "-3.0", "> 0"),
    (tank, "[sph]", "cfl", "1.5", "in (0, 1]"),
    (tank, "[sph]", "dt_floor_ratio", "1.0", "in [0, 1)"),
    (tank, "[sph]", "dt_fixed", "-1e-4", ">= 0"),
    (tank, "[fluid]", "rho0", "0.0", "> 0"),
    (rheo, "[fluid.rheology]", "K", "-1.0", ">= 0"),
    (rheo, "[fluid.rheology]", "n", "0.0", "in (0, 5]"),
    (rheo, "[fluid.rheology]", "m", "0.0", "> 0"),
    (rheo, "[fluid.rheology]", "tau_y", "-1.0", ">= 0"),
    (rheo, "[fluid.rheology]", "coh", "-1.0", ">= 0"),
    (rheo, "[fluid.rheology]", "phi_deg", "90.0", "in [0, 90)"),
    (rheo, "[fluid.rheology]", "lambda_p", "2.0", "in [0, 1]"),
    (rheo, "[fluid.rheology]", "eta_max", "0.0", "> 0"),
    (rheo_implicit, "[fluid.rheology]", "tolerance", "1.0", "in (0, 1)"),
    (rheo_implicit, "[fluid.rheology]", "max_iterations", "0", "in [1, 1e+06]"),
    (rheo, "[boundary]", "mu_base", "-0.1", ">= 0"),
    (mdbc, "[boundary]", "mdbc_det_min", "0.0", "in (0, 1]"),
    (dambreak, "[boundary]", "layers", "0", "in [1, 20]"),
    (tank, "[[boundary.tank]]", "layers", "25", "in [1, 20]"),
    (dambreak, "[[boundary.box]]", "layers", "-1", "in [0, 20]"),
    (valley, "[[boundary.terrain]]", "layers", "0", "in [1, 20]"),
    (dbmesh, "[[boundary.mesh]]", "scale", "0.0", "> 0"),
    (dbmesh, "[[boundary.mesh]]", "layers", "21", "in [0, 20]"),
    (valley, "[blocks]", "search_travel", "0.2", "in [0, 0.116"),
    (bonded, "[bonds]", "kn", "-1.0", "> 0"),
    (bonded, "[bonds]", "ks", "0.0", "> 0"),
    (bonded, "[[structure]]", "density", "0.0", "> 0"),
    (bonded, "[[structure]]", "E", "-1.0", "> 0"),
    (bonded, "[[structure]]", "nu", "0.5", "in [0, 0.5)"),
    (bonded, "[[structure]]", "restitution", "0.0", "in (0, 1]"),
    (bonded, "[[structure]]", "floor_restitution", "1.5", "in (0, 1]"),
    (bonded, "[[structure]]", "friction", "-1.0", ">= 0"),
    (bonded, "[[structure]]", "floor_friction", "-0.5", ">= 0"),
    (bonded, "[[structure]]", "load_start", "-1.0", ">= 0"),
    (cantilever, "[[load]]", "start", "-1.0", ">= 0"),
    (bonded, "[bonds]", "alpha", "1.5", "in [0, 1]"),
    (bonded, "[bonds]", "stiffness_factor", "0.0", "> 0"),
    (bonded, "[bonds]", "shear_ratio", "0.0", "> 0"),
    (bonded, "[bonds]", "sigma_t0", "0.0", "> 0"),
    (bonded, "[bonds]", "c0", "-1.0", ">= 0"),
    (bonded, "[bonds]", "phi_b_deg", "95.0", "in [0, 90)"),
    (bonded, "[bonds]", "u_ult", "0.0", "> 0"),
    (bonded, "[bonds]", "damping", "-1.0", ">= 0"),
    # Arrays of three numbers: every component finite (and in range where one is given).
    (tank, "[domain]", "min", "[-0.1, nan, -0.1]", "with every component finite"),
    (bonded, "[[structure]]", "velocity", "[0.0, inf, 0.0]", "with every component finite"),
]
# Probes: a new [[probe]] of the kind at the end of a case (the case's own come first).
PROBES = [
    ('type = "profile"\nfrom = 0.0\nto = 0.2\nbins = 0', "bins", "in [1, 100000]"),
    ('type = "profile"\nfrom = -inf\nto = 0.2\nbins = 4', "from", "finite"),
    ('type = "profile"\nfrom = 0.0\nto = inf\nbins = 4', "to", "finite"),
    ('type = "front"\nfloor = nan', "floor", "finite"),
    ('type = "front"\ncontact = 0.0', "contact", "> 0"),
]

def rejected(label, text, expect_msg, value=None):
    """Writes the case, runs it and checks: a non-zero exit, one error line (after any log
    lines) that starts with expect_msg (and ends with the value as printed), nothing written."""
    path = os.path.join(tmp, label + ".toml")
    with open(path, "w") as f:
        f.write(text)
    out = os.path.join(tmp, label + "_out")
    p = run(["run", path, "--out", out, "--quiet"], check=False)
    lines = [l for l in p.stderr.strip().splitlines() if l and not l.startswith("[")]  # no log
    message = lines[0] if lines else ""
    ok = (p.returncode != 0 and len(lines) == 1
          and message.startswith(f"sabo: error: {path}:{expect_msg}")
          and (value is None or message.endswith(", got " + got(value)))
          and not os.path.exists(out))
    c.check(ok, f"{label}: exit {p.returncode}, {message!r}")


tested = set()
for n, (base, header, key, value, expect) in enumerate(BAD):
    text, line = put(base, header, key, value)
    must = (expect[len("with "):].replace("every", "have every") if expect.startswith("with ")
            else "be " + expect)
    rejected(f"range_{n}_{key}", text, f"{line}: key '{table_key(header, key)}' must {must}", value)
    tested.add(key)

nprobes = len(re.findall(r"^\[\[probe\]\]", tank, flags=re.M))
for n, (body, key, expect) in enumerate(PROBES):
    text = tank + f'\n[[probe]]\nname = "extra"\n{body}\n'
    line = max(i for i, l in enumerate(text.splitlines()) if l.startswith(key + " ")) + 1
    rejected(f"probe_{n}_{key}", text, f"{line}: key 'probe[{nprobes}].{key}' must be {expect}")
    tested.add(key)

# Every number key in the sources has a bad value above.
keys = set()
for folder in ("engine", "modules"):
    for dirpath, _, files in os.walk(os.path.join(ROOT, folder)):
        for name in files:
            if name.endswith((".cpp", ".hpp")):
                src = open(os.path.join(dirpath, name)).read()
                keys |= set(re.findall(r"\.(?:number|integer)\(\s*\"(\w+)\"", src))
c.check(len(keys) > 40, f"{len(keys)} number keys found in engine/ and modules/")
missing = sorted(keys - tested)
c.check(not missing, f"every number key has a range test (untested: {missing})")
c.done()
