"""Bonded blocks without fluid (PHYSICS.md §5): break loads in tension, shear and shear under
compression against N_b dp^2 times the strength; alpha = 0 against unbonded blocks; a
cantilever column whose first-break load grows with alpha; a standing column; the elastic
stiffness of a bonded bar; a stiff linear bond held stable by the bond time-step limit; the
literal mode. Cases are written here (no fluid box, sph.c0 given)."""
import csv
import json
import math
import os
import re

import h5py
import numpy as np

from common import Checks, block, case, out_dir, run, run_json, series

c = Checks()
DP = 0.02
G = 9.81
E, NU = 1e8, 0.3
# Hertz constant of the bond (the contact's): k_n = 4/3 E* sqrt(dp/4), E* = E / (2 (1 - nu^2)).
KN = 4 / 3 * (E / (2 * (1 - NU ** 2))) * math.sqrt(DP / 4)
AREA = DP * DP
SIGMA_T0, C0 = 1e5, 5e4
NB = 25  # bonds across a 0.1 x 0.1 m face at dp = 0.02
DOMAIN = "min = [-0.3, -0.3, -0.6]\nmax = [1.0, 0.4, 0.7]"


def bond_case(name, structures, loads="", bonds="", gravity=(0.0, 0.0, 0.0), end=0.3,
              sample=0.001, floor=None, dp=DP, sph="", domain="", modules=("sph", "boundary", "symplectic", "blocks",
                                                  "bonds", "cfl"), material=None, check=True,
              extra=""):
    d = out_dir("bonds_" + name)
    os.makedirs(d, exist_ok=True)
    text = f'''[case]
name = "{name}"
end_time = {end}
output_interval = {end / 2}
sample_interval = {sample}
modules = [{", ".join('"' + m + '"' for m in modules)}]
[domain]
{domain or DOMAIN}
[sph]
dp = {dp}
c0 = 20.0
gravity = [{gravity[0]!r}, {gravity[1]!r}, {gravity[2]!r}]
{sph}'''
    if floor:  # (x0, x1, y0, y1) of a floor at z = 0
        text += f'''[boundary]
layers = 2
[[boundary.tank]]
min = [{floor[0]}, {floor[2]}, 0.0]
max = [{floor[1]}, {floor[3]}, 0.5]
walls = ["z-"]
'''
    if "bonds" in modules:
        # The Hertz law unless the test names one: the bounds below were derived for it.
        law = "" if "law =" in bonds else 'law = "hertz"\n'
        text += f"[bonds]\nsigma_t0 = {SIGMA_T0}\nc0 = {C0}\n" + law + bonds
    for s in structures:
        text += "[[structure]]\n" + (material or f"density = 2400.0\nE = {E}\nnu = {NU}\n") + s + "\n"
    text += loads + extra
    path = os.path.join(d, "case.toml")
    with open(path, "w") as f:
        f.write(text)
    p = run(["run", path, "--out", d, "--quiet"], check=check)
    return d if check else (d, p)


def load(block, rate=(0, 0, 0), force=(0, 0, 0), point=None, start=0.0, structure="s"):
    t = (f'[[load]]\nstructure = "{structure}"\nblock = [{block[0]}, {block[1]}, {block[2]}]\n'
         f"rate = [{rate[0]!r}, {rate[1]!r}, {rate[2]!r}]\nforce = [{force[0]!r}, {force[1]!r}, "
         f"{force[2]!r}]\nstart = {start}\n")
    if point:
        t += f"point = [{point[0]!r}, {point[1]!r}, {point[2]!r}]\n"
    return t


PAIR = 'name = "s"\nmin = [0.0, 0.0, 0.0]\nmax = [0.2, 0.1, 0.1]\nsplit = [2, 1, 1]\nfriction = 0.0\n'
FACE = (0.1, 0.05, 0.05)  # centre of the interface between the two blocks
FLOOR = (-0.1, 0.7, -0.04, 0.14)

# --- Pull-apart: opposite ramps on the two blocks; all 25 bonds break together at
# N_b alpha sigma_t0 dp^2 -------------------------------------------------------------------
for alpha in (0.4, 1.0):
    expect = NB * alpha * SIGMA_T0 * AREA
    rate = 5000.0
    d = bond_case(f"pull_{alpha}", [PAIR], load((0, 0, 0), (-rate, 0, 0)) + load((1, 0, 0), (rate, 0, 0)),
                  f"alpha = {alpha}\n", end=1.1 * expect / rate)
    m = run_json(d)["metrics"]
    got = rate * m["first_break_time"]
    nb = m["bonds"]["s"]["bonds"]
    c.check(nb == NB and m["broken_bonds"] == NB,
            f"pull alpha {alpha}: {nb} bonds across the face, {m['broken_bonds']} broken")
    # 2 %: the issue's band; the ramp is slow against the bonds' vibration (about 60 periods to
    # the break), so the quasi-static load differs from the bonds' force by ~0.3 %.
    c.check(abs(got / expect - 1) < 0.02,
            f"pull alpha {alpha}: break load {got:.1f} N vs N_b alpha sigma_t0 dp^2 = {expect:.1f} N "
            f"({100 * (got / expect - 1):+.2f} %, within 2 %)")
    # The interface report: one pair of blocks, separated when its last bond broke; its offset
    # is the blocks' relative motion since t = 0, which blocks.csv gives at the same end time
    # (the same doubles, to the rounding of two subtractions).
    faces = m["bonds"]["s"]["interfaces"]
    rows = [r for r in csv.DictReader(open(os.path.join(d, "blocks.csv")))]
    end = {int(r["block"]): r for r in rows if r["time_s"] == rows[-1]["time_s"]}
    start = {int(r["block"]): r for r in rows[:2]}
    rel = [float(end[1][k]) - float(end[0][k]) - (float(start[1][k]) - float(start[0][k]))
           for k in ("x_m", "y_m", "z_m")]
    moved = math.sqrt(sum(v * v for v in rel))
    c.check(len(faces) == 1 and faces[0]["blocks"] == [0, 1] and faces[0]["separated"] and
            faces[0]["broken_in_tension"] == NB and m["separated_interfaces"] == 1 and
            faces[0]["separation_time"] == m["first_separation_time"] and
            abs(faces[0]["offset"] - moved) <= 1e-12 + 1e-9 * moved,
            f"pull alpha {alpha}: blocks [0, 1] separated at {faces[0]['separation_time']:.4g} s, "
            f"offset {faces[0]['offset']:.6e} m = blocks.csv's {moved:.6e} m")
    with h5py.File(os.path.join(d, "bonds.h5")) as f:
        ok = (f["time"].shape == (NB,) and f["position"].shape == (NB, 3) and
              np.all(f["mode"][:] == 1) and np.allclose(f["position"][:, 0], 0.1, atol=0.01 * DP))
    c.check(ok, f"pull alpha {alpha}: bonds.h5 lists {NB} tension breaks on the face x = 0.1 m")

# --- Pure shear: opposite ramps across the face, applied on it (no moment); brittle
# (u_ult = 1e-4 dp) so the break follows the yield at once ----------------------------------
for alpha, rate in ((0.4, 1000.0), (1.0, 2500.0)):
    expect = NB * alpha * C0 * AREA
    d = bond_case(f"shear_{alpha}", [PAIR],
                  load((0, 0, 0), (0, 0, -rate), point=FACE) + load((1, 0, 0), (0, 0, rate), point=FACE),
                  f"alpha = {alpha}\nu_ult = {1e-4 * DP}\n", end=1.1 * expect / rate)
    m = run_json(d)["metrics"]
    got = rate * m["first_break_time"]
    with h5py.File(os.path.join(d, "bonds.h5")) as f:
        modes = set(f["mode"][:].tolist())
    # 2 %: slipping through u_ult under the growing excess load takes ~2 ms, in which the load
    # grows by ~0.6 %.
    c.check(abs(got / expect - 1) < 0.02 and modes == {2},
            f"shear alpha {alpha}: break load {got:.1f} N vs N_b alpha c0 dp^2 = {expect:.1f} N "
            f"({100 * (got / expect - 1):+.2f} %, within 2 %), break modes {sorted(modes)} (2 = shear)")

# --- The joint law (per area, the default): the same two blocks pulled apart and sheared at
# dp and dp/2 (25 and 100 bonds across the face) break at the same load, sigma_t0 A and c0 A
# of the face's area A = 0.01 m^2: each bond carries k A_b (k_n = E / L = 1e9 Pa/m here) and
# strengths times A_b, so the interface is the same joint at both dp (its vibration period
# pi sqrt(M / (k_n A)) too). Bounds: 2 % against the strength as above; 1 % between the two
# dp, which only the ramp's sampling by two time steps separates.
A_FACE = 0.01
joint = {}
for dp in (DP, DP / 2):
    pull = bond_case(f"joint_pull_{dp}", [PAIR], load((0, 0, 0), (-5000.0, 0, 0)) +
                     load((1, 0, 0), (5000.0, 0, 0)), 'alpha = 1.0\nlaw = "joint"\n',
                     end=1.1 * SIGMA_T0 * A_FACE / 5000.0, dp=dp)
    shear = bond_case(f"joint_shear_{dp}", [PAIR],
                      load((0, 0, 0), (0, 0, -2500.0), point=FACE) +
                      load((1, 0, 0), (0, 0, 2500.0), point=FACE),
                      f'alpha = 1.0\nlaw = "joint"\nu_ult = {1e-4 * DP}\n',
                      end=1.1 * C0 * A_FACE / 2500.0, dp=dp)
    mp, ms = run_json(pull)["metrics"], run_json(shear)["metrics"]
    joint[dp] = (5000.0 * mp["first_break_time"], 2500.0 * ms["first_break_time"],
                 mp["bonds"]["s"]["bonds"], mp["broken_bonds"], ms["broken_bonds"])
for dp, (fp, fs, nb, bp, bs) in joint.items():
    c.check(abs(fp / (SIGMA_T0 * A_FACE) - 1) < 0.02 and abs(fs / (C0 * A_FACE) - 1) < 0.02 and
            bp == nb and bs > 0,
            f"joint law, dp {dp}: {nb} bonds across the face; pulled apart at {fp:.1f} N (sigma_t0 "
            f"A = {SIGMA_T0 * A_FACE:.0f} N, all {bp} broken), sheared through at {fs:.1f} N (c0 A = "
            f"{C0 * A_FACE:.0f} N)")
(p1, s1, *_), (p2, s2, *_) = joint[DP], joint[DP / 2]
c.check(abs(p2 / p1 - 1) < 0.01 and abs(s2 / s1 - 1) < 0.01,
        f"joint law: the same break loads at dp {DP} and {DP / 2}: pull {p1:.1f} / {p2:.1f} N "
        f"({100 * (p2 / p1 - 1):+.2f} %), shear {s1:.1f} / {s2:.1f} N ({100 * (s2 / s1 - 1):+.2f} %)")

# --- Shear under compression sigma_N: N_b dp^2 (alpha c0 + sigma_N tan phi_b). A block bonded
# to the floor (the foundation does not turn, so no couple can turn the sheared pair over),
# pressed down through its centre and pushed sideways at its base (no moment on the interface)
alpha, phi, N = 0.4, 30.0, 500.0
sigma_n = N / (NB * AREA)
expect = NB * AREA * (alpha * C0 + sigma_n * math.tan(math.radians(phi)))
rate, start = 2500.0, 0.05
d = bond_case("shear_compressed",
              ['name = "s"\nmin = [0.0, 0.0, 0.0]\nmax = [0.1, 0.1, 0.1]\nfriction = 0.0\n'],
              load((0, 0, 0), force=(0, 0, -N)) +
              load((0, 0, 0), (rate, 0, 0), point=(0.05, 0.05, 0.0), start=start),
              f"alpha = {alpha}\nphi_b_deg = {phi}\nu_ult = {1e-4 * DP}\nto_foundation = true\n",
              end=start + 1.1 * expect / rate, floor=FLOOR)
m = run_json(d)["metrics"]
got = rate * (m["first_break_time"] - start)
nb = m["bonds"]["s"]["bonds"]
c.check(nb == NB and abs(got / expect - 1) < 0.02,
        f"shear under sigma_N = {sigma_n:.3g} Pa ({nb} bonds to the floor): break load {got:.1f} N vs "
        f"N_b dp^2 (alpha c0 + sigma_N tan phi_b) = {expect:.1f} N ({100 * (got / expect - 1):+.2f} %, "
        "within 2 %)")

# --- alpha = 0 moves exactly as unbonded blocks: a three-block column on the floor, pushed
# sideways at the top until it slides and tips ------------------------------------------------
COLUMN = 'name = "s"\nmin = [0.1, 0.0, 0.0]\nmax = [0.2, 0.1, 0.3]\nsplit = [1, 1, 3]\n'
push = load((0, 0, 2), force=(40.0, 0, 0))
d0 = bond_case("alpha0", [COLUMN], push, "alpha = 0.0\n", gravity=(0, 0, -G), end=0.15, floor=FLOOR)
d1 = bond_case("unbonded", [COLUMN], push, gravity=(0, 0, -G), end=0.15, floor=FLOOR,
               modules=("sph", "boundary", "symplectic", "blocks", "cfl"))
a, b = series(os.path.join(d0, "blocks.csv")), series(os.path.join(d1, "blocks.csv"))
same = a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
moved = max(run_json(d1)["metrics"]["max_block_displacement"], 0)
c.check(same and moved > DP,
        f"alpha 0: blocks.csv identical to the unbonded run ({len(a['time_s'])} rows; the top block "
        f"moves {moved / DP:.1f} dp)")

# alpha = 0 at rest: no bond breaks (a round-off opening is no break)
d = bond_case("alpha0_rest", [PAIR], "", "alpha = 0.0\n", end=0.05)
c.check(run_json(d)["metrics"]["broken_bonds"] == 0, "alpha 0, pair at rest: no bond breaks")

# --- Cantilever: a four-block column bonded to the floor, a growing push on the top block; the
# first break is at the foundation and its load grows with alpha ------------------------------
CANT = 'name = "s"\nmin = [0.1, 0.0, 0.0]\nmax = [0.2, 0.1, 0.4]\nsplit = [1, 1, 4]\n'
loads_at_break = []
for alpha in (0.4, 0.7, 1.0):
    d = bond_case(f"cantilever_{alpha}", [CANT], load((0, 0, 3), (200.0, 0, 0)),
                  f"alpha = {alpha}\nto_foundation = true\n", gravity=(0, 0, -G), end=0.45, floor=FLOOR)
    m = run_json(d)["metrics"]
    with h5py.File(os.path.join(d, "bonds.h5")) as f:
        first_b = int(f["block_b"][0]) if f["block_b"].shape[0] else None
    t = m.get("first_break_time")
    loads_at_break.append(200.0 * t if t is not None else math.inf)
    c.check(t is not None and first_b == -1,
            f"cantilever alpha {alpha}: first break at {loads_at_break[-1]:.1f} N lateral load, at the "
            f"foundation (block_b {first_b})")
c.check(all(x < y for x, y in zip(loads_at_break, loads_at_break[1:])),
        "cantilever: load at first break grows with alpha (" +
        ", ".join(f"{x:.1f}" for x in loads_at_break) + " N for alpha 0.4, 0.7, 1.0)")
# The DEM sub-cycle (blocks.subcycle) integrates the same dynamics in sub-steps of the bond
# limit inside far longer steps (no fluid: only the travel limit bounds them): the first break
# comes at the same load. Bound 0.1 %: the sub-steps are as long as the steps of the plain
# run, so only the load ramp's sampling (the sub-steps start at other times) differs.
d = bond_case("cantilever_0.7_subcycle", [CANT], load((0, 0, 3), (200.0, 0, 0)),
              "alpha = 0.7\nto_foundation = true\n", gravity=(0, 0, -G), end=0.45, floor=FLOOR,
              extra="[blocks]\nsubcycle = true\n")
j = run_json(d)
t = j["metrics"].get("first_break_time")
got = 200.0 * t if t is not None else math.inf
c.check(abs(got / loads_at_break[1] - 1) < 1e-3 and j["steps"] < 100,
        f"cantilever alpha 0.7 sub-cycled: first break at {got:.2f} N vs {loads_at_break[1]:.2f} N "
        f"({100 * (got / loads_at_break[1] - 1):+.3f} %) in {j['steps']} steps")

# --- A column of three bonded 0.15 m blocks of concrete (E = 8e9) stands for 1 s (dp = 0.05) ----
for alpha in (0.4, 1.0):
    dp = 0.05
    d = bond_case(f"stand_{alpha}",
                  ['name = "s"\nmin = [0.1, 0.0, 0.0]\nmax = [0.25, 0.15, 0.45]\nsplit = [1, 1, 3]\n'],
                  "", f"alpha = {alpha}\nto_foundation = true\n", gravity=(0, 0, -G), end=1.0,
                  sample=0.01, floor=(0.0, 0.35, -0.05, 0.2), dp=dp,
                  material="density = 2400.0\nE = 8e9\nnu = 0.35\n")
    m = run_json(d)["metrics"]
    disp = max(v["max_displacement"] for v in m["blocks"].values())
    c.check(m["broken_bonds"] == 0 and disp < 1e-3 * dp,
            f"column of 3 (alpha {alpha}) stands 1 s: {m['broken_bonds']} broken bonds, max displacement "
            f"{disp / dp:.2e} dp (< 1e-3 dp)")
    faces = m["bonds"]["s"]["interfaces"]
    c.check([f["blocks"] for f in faces] == [[0, -1], [0, 1], [1, 2]] and
            [f["bonds"] for f in faces] == [9, 9, 9] and m["separated_interfaces"] == 0 and
            max(f["offset"] for f in faces) < 1e-3 * dp,
            f"column of 3 (alpha {alpha}): interfaces foundation-0, 0-1, 1-2 with 9 bonds each, "
            f"none separated, offsets below {max(f['offset'] for f in faces) / dp:.1e} dp")
# The same column in the DEM sub-cycle stands too.
d = bond_case("stand_subcycle",
              ['name = "s"\nmin = [0.1, 0.0, 0.0]\nmax = [0.25, 0.15, 0.45]\nsplit = [1, 1, 3]\n'],
              "", "alpha = 0.4\nto_foundation = true\n", gravity=(0, 0, -G), end=1.0,
              sample=0.01, floor=(0.0, 0.35, -0.05, 0.2), dp=0.05,
              material="density = 2400.0\nE = 8e9\nnu = 0.35\n", extra="[blocks]\nsubcycle = true\n")
m = run_json(d)["metrics"]
disp = max(v["max_displacement"] for v in m["blocks"].values())
c.check(m["broken_bonds"] == 0 and disp < 1e-3 * 0.05,
        f"column of 3 (alpha 0.4) sub-cycled stands 1 s: {m['broken_bonds']} broken bonds, max "
        f"displacement {disp / 0.05:.2e} dp (< 1e-3 dp)")

# --- Elastic stiffness: a bar of four blocks pulled at its ends by +-P (20 % of the break load)
# stretches by 3 u, u = (P / (N_b alpha k_n))^(2/3) (hertz) or P / (N_b alpha K_n) (linear) ----
BAR = 'name = "s"\nmin = [0.0, 0.0, 0.0]\nmax = [0.4, 0.1, 0.1]\nsplit = [4, 1, 1]\n'
for law, alpha in (("hertz", 1.0), ("hertz", 0.4), ("linear", 1.0)):
    P = 0.2 * NB * alpha * SIGMA_T0 * AREA
    if law == "hertz":
        u = (P / (NB * alpha * KN)) ** (2 / 3)
    else:
        u = P / (NB * alpha * 1.0 * E * DP)  # K_n = stiffness_factor E dp
    d = bond_case(f"bar_{law}_{alpha}", [BAR], load((0, 0, 0), force=(-P, 0, 0)) + load((3, 0, 0), force=(P, 0, 0)),
                  f'alpha = {alpha}\nlaw = "{law}"\n', end=0.2)
    b0, b3 = block(d, 0), block(d, 3)
    late = b0["time_s"] >= 0.15
    stretch = np.mean((b3["x_m"] - b0["x_m"])[late]) - 0.3
    # 5 %: the band; the ringing of the load step has decayed (damping 0.1 of critical)
    # to well below 1e-3 of the stretch by 0.15 s.
    c.check(abs(stretch / (3 * u) - 1) < 0.05,
            f"bar ({law}, alpha {alpha}) under {P:.0f} N: stretch {stretch:.4e} m vs 3 u = {3 * u:.4e} m "
            f"({100 * (stretch / (3 * u) - 1):+.2f} %, within 5 %)")

# The joint law: the same bar at dp and dp/2 stretches by 3 P / (alpha k_n A) with the default
# k_n = E / L of its 0.1 m blocks over the face's A = 0.01 m^2, the same at both dp (a bond
# stiffness without its area A_b = dp^2 would make the dp/2 bar 4x stiffer). 5 % as above.
# Tried: --set bonds.kn=4e9 (4 E / L) on the dp/2 bar stretches it 1.5e-5 m, -75 %.
for dp in (DP, DP / 2):
    P = 0.2 * SIGMA_T0 * 0.01
    u = P / ((E / 0.1) * 0.01)
    d = bond_case(f"bar_joint_{dp}", [BAR], load((0, 0, 0), force=(-P, 0, 0)) +
                  load((3, 0, 0), force=(P, 0, 0)), 'alpha = 1.0\nlaw = "joint"\n', end=0.2, dp=dp)
    b0, b3 = block(d, 0), block(d, 3)
    late = b0["time_s"] >= 0.15
    stretch = np.mean((b3["x_m"] - b0["x_m"])[late]) - 0.3
    c.check(abs(stretch / (3 * u) - 1) < 0.05,
            f"bar (joint, dp {dp}) under {P:.0f} N: stretch {stretch:.4e} m vs 3 P / (k_n A) = "
            f"{3 * u:.4e} m ({100 * (stretch / (3 * u) - 1):+.2f} %, within 5 %)")

# --- A stiff linear bond (K_n = 1000 E dp) is held stable by the bond limit, whatever C_CFL ------
P = 200.0
for cfl in (0.2, 0.4):
    d = bond_case(f"stiff_{cfl}", [BAR], load((0, 0, 0), force=(-P, 0, 0)) + load((3, 0, 0), force=(P, 0, 0)),
                  'law = "linear"\nstiffness_factor = 1000.0\n', end=0.002, sample=0.00002,
                  sph=f"cfl = {cfl}\n")
    j = run_json(d)
    b0, b3 = block(d, 0), block(d, 3)
    u = P / (NB * 1000 * E * DP)
    stretch = b3["x_m"] - b0["x_m"] - 0.3
    mstar = 2400 * 1e-3 / 2 / NB
    dt_expect = math.pi * math.sqrt(mstar / (1000 * E * DP)) / 40
    dt = j["metrics"]["time_step"]["min_dt"]
    # A load step on an undamped spring overshoots to twice the static stretch; with damping 0.1
    # of critical less. An unstable step would grow without bound within a few of the ~45 periods.
    c.check(j["status"] == "completed" and j["metrics"]["time_step"]["limited_by"]["bond"] > 0 and
            abs(dt / dt_expect - 1) < 1e-6 and np.all(np.isfinite(stretch)) and
            np.max(np.abs(stretch)) < 2 * 3 * u,
            f"stiff bond (K_n = 1000 E dp, C_CFL {cfl}): dt {dt:.4e} s set by the bond = pi sqrt(m*/K_n) "
            f"/ 40 = {dt_expect:.4e} s over {j['steps']} steps; the stretch stays within "
            f"{np.max(np.abs(stretch)) / (3 * u):.2f} x the static one (< 2)")

# --- A structure across a periodic boundary: the two blocks of a 0.1 m wide column split in y
# are bonded inside and across the boundary (the image), and it stands (settling on the soft
# floor by ~1e-3 dp; a wrong image would stretch the bonds across the boundary by 0.1 m) --------
d = bond_case("periodic", ['name = "s"\nmin = [0.1, 0.0, 0.0]\nmax = [0.2, 0.1, 0.1]\nsplit = [1, 2, 1]\n'],
              "", "to_foundation = true\n", gravity=(0, 0, -G), end=0.05,
              floor=(0.0, 0.3, 0.0, 0.1),
              domain="min = [-0.1, 0.0, -0.1]\nmax = [0.4, 0.1, 0.3]\nperiodic = [false, true, false]")
m = run_json(d)["metrics"]
c.check(m["bonds"]["s"]["bonds"] == 2 * NB + NB and m["broken_bonds"] == 0 and
        m["max_block_displacement"] < 0.01 * DP,
        f"periodic: {m['bonds']['s']['bonds']} bonds (25 inside, 25 across the boundary, 25 to the floor), "
        f"{m['broken_bonds']} broken, blocks move {m['max_block_displacement'] / DP:.1e} dp")

# --- Literal mode: F = F_fb + (1 - alpha) F_pb, no bond. At alpha = 0.5 the top block of a
# two-block stack settles by the halved contact; at alpha = 1 it falls through ----------------
STACK = 'name = "s"\nmin = [0.1, 0.0, 0.0]\nmax = [0.2, 0.1, 0.2]\nsplit = [1, 1, 2]\n'
d = bond_case("literal_half", [STACK], "", 'mode = "literal"\nalpha = 0.5\n', gravity=(0, 0, -G),
              end=0.3, floor=FLOOR)
b0, b1 = block(d, 0), block(d, 1)
W = 2400 * 1e-3 * G
delta = (W / (NB * 0.5 * KN)) ** (2 / 3)
gap = 0.1 - (b1["z_m"][-1] - b0["z_m"][-1])
# 2 %: the stack has settled (contact damping) to ~1e-4 of the overlap by 0.3 s.
c.check(abs(gap / delta - 1) < 0.02,
        f"literal alpha 0.5: the top block sinks {gap:.4e} m into the lower one vs (W / (N 0.5 k_n))^(2/3) "
        f"= {delta:.4e} m (within 2 %)")
d = bond_case("literal_one", [STACK], "", 'mode = "literal"\nalpha = 1.0\n', gravity=(0, 0, -G),
              end=0.15, floor=FLOOR)
b0, b1 = block(d, 0), block(d, 1)
c.check(b1["z_m"][-1] - b0["z_m"][-1] < 0.05,
        f"literal alpha 1: no force between the blocks, the top one falls into the lower one "
        f"(centres {b1['z_m'][-1] - b0['z_m'][-1]:.3f} m apart, were 0.1)")
# Only the structures named in bonds.structures are affected.
d = bond_case("literal_named", [STACK.replace('"s"', '"a"'),
                                STACK.replace('"s"', '"b"').replace("0.1, 0.0, 0.0", "0.4, 0.0, 0.0")
                                .replace("0.2, 0.1, 0.2", "0.5, 0.1, 0.2")], "",
              'mode = "literal"\nalpha = 1.0\nstructures = ["a"]\n', gravity=(0, 0, -G), end=0.15,
              floor=FLOOR)
gaps = [block(d, 2 * k + 1)["z_m"][-1] - block(d, 2 * k)["z_m"][-1] for k in (0, 1)]
c.check(gaps[0] < 0.05 and abs(gaps[1] - 0.1) < 1e-3,
        f"literal with structures = [a]: a collapses (centres {gaps[0]:.3f} m apart), b stands "
        f"({gaps[1]:.4f} m)")

# --- The bond node reads only block state: no path joins it to the fluid's pair forces, and in
# a trace it runs beside fluid work on the other thread ----------------------------------------
g = run(["graph", case("bonded_column")]).stdout
for phase in g.split("corrector:"):
    preds = {}
    for line in phase.splitlines():
        m_ = re.match(r"\s+(\S+)\s+after: (.*)", line)
        if m_:
            preds[m_.group(1)] = re.findall(r"([\w.]+) \[", m_.group(2))

    def ancestors(n, seen=None):
        seen = set() if seen is None else seen
        for p in preds.get(n, []):
            if p not in seen:
                seen.add(p)
                ancestors(p, seen)
        return seen
    name = "corrector" if "sph.eos" in preds else "predictor"
    free = ("bonds.forces" in preds and "sph.forces" not in ancestors("bonds.forces") and
            "bonds.forces" not in ancestors("sph.forces") and not preds["bonds.forces"])
    c.check(free, f"sabo graph ({name}): bonds.forces follows only the start node and shares no "
            "path with sph.forces")
d = out_dir("bonds_trace")
trace = os.path.join(d, "trace.json")
# 100 steps: another process on the cores can keep the second thread off them for a whole short
# run (0 of 40 half-steps overlapped while a compile ran beside a 20-step run).
run(["run", case("bonded_column"), "--out", d, "--quiet", "--steps", "100", "--threads", "2",
     "--trace", trace])
ev = json.load(open(trace))["traceEvents"]
b = [e for e in ev if e["name"] == "bonds.forces"]
fluid = [e for e in ev if e["name"] in ("cells.bin", "sph.eos", "sph.forces", "blocks.fluid")]
overlaps = sum(1 for x in b if any(x["tid"] != y["tid"] and x["ts"] < y["ts"] + y["dur"] and
                                   y["ts"] < x["ts"] + x["dur"] for y in fluid))
# bonds.forces is ready when a half-step starts and takes ~20 us here, so it runs on the second
# thread while the first bins the cells (measured: 38-39 of 40 half-steps on an idle machine);
# one overlap shows it.
c.check(overlaps >= 1, f"trace: bonds.forces runs beside fluid nodes on the other thread in "
        f"{overlaps} of {len(b)} half-steps")
c.done()
