"""Rigid blocks without fluid (PHYSICS.md §4): a block resting on the floor, a block sliding on
a slope with friction, a block dropped on the floor, two stacked blocks with and without a
lateral push. Cases are written here (DEM only: no fluid box, sph.c0 given)."""
import math
import os

import numpy as np

from common import Checks, block, out_dir, run, run_json

c = Checks()
DP = 0.02
G = 9.81
# A soft material keeps the contact time step (t_c / 40) near 1e-4 s; friction, restitution and
# the sliding law do not depend on E.
MATERIAL = 'density = 2400.0\nE = 1e8\nnu = 0.3\n'


def dem_case(name, structures, gravity=(0.0, 0.0, -G), end=0.4, sample=0.002, steps=None,
             check=True, extra="", material=MATERIAL):
    d = out_dir("blocks_dem_" + name)
    os.makedirs(d, exist_ok=True)
    text = f'''[case]
name = "{name}"
end_time = {end}
output_interval = {end / 4}
sample_interval = {sample}
modules = ["sph", "boundary", "symplectic", "blocks", "cfl"]
[domain]
min = [-0.1, -0.1, -0.1]
max = [1.1, 0.5, 0.6]
[sph]
dp = {DP}
c0 = 20.0
gravity = [{gravity[0]!r}, {gravity[1]!r}, {gravity[2]!r}]
[boundary]
layers = 2
[[boundary.tank]]
min = [0.0, 0.0, 0.0]
max = [1.0, 0.4, 0.4]
walls = ["z-"]
'''
    text += extra
    for s in structures:
        text += "[[structure]]\n" + material + s + "\n"
    path = os.path.join(d, "case.toml")
    with open(path, "w") as f:
        f.write(text)
    p = run(["run", path, "--out", d, "--quiet"] + (["--steps", str(steps)] if steps else []),
            check=check)
    return d if check else (d, p)


# --- Resting block: settles by the Hertz overlap, then neither drifts nor jitters ----------
d = dem_case("rest", ['min = [0.1, 0.1, 0.0]\nmax = [0.2, 0.2, 0.1]'])
b = block(d, 0)
late = b["time_s"] >= 0.1
pos = np.stack([b["x_m"], b["y_m"], b["z_m"]], axis=1)[late]
wander = np.max(np.linalg.norm(pos - pos[0], axis=1))
c.check(wander < 1e-3 * DP, f"resting block moves {wander / DP:.2e} dp after settling (< 1e-3 dp)")
# Static overlap: the weight on 25 bottom contacts of k_n delta^1.5 each (flat floor weights
# sum to one per particle), k_n = 4/3 E* sqrt(dp/4), E* = E / (2 (1 - nu^2)).
kn = 4 / 3 * (1e8 / (2 * (1 - 0.09))) * math.sqrt(DP / 4)
M = 2400 * 0.1 ** 3
delta = (M * G / (25 * kn)) ** (2 / 3)
sink = 0.05 - pos[-1][2]
# 1 %: the run ends at rest to ~1e-12 m; the tolerance only allows for the damped residue.
c.check(abs(sink / delta - 1) < 0.01,
        f"static overlap {sink:.4e} m vs Hertz {delta:.4e} m (within 1 %)")

# --- Slope: gravity tilted by theta; mu below tan(theta) slides, above holds --------------
for theta_deg, mu in ((30.0, 0.3), (20.0, 0.25), (30.0, 0.7)):
    th = math.radians(theta_deg)
    d = dem_case(f"slope_{theta_deg:.0f}_{mu}",
                 [f'min = [0.1, 0.1, 0.0]\nmax = [0.2, 0.2, 0.1]\nfloor_friction = {mu}'],
                 gravity=(G * math.sin(th), 0.0, -G * math.cos(th)), end=0.3)
    b = block(d, 0)
    a_exp = max(0.0, G * (math.sin(th) - mu * math.cos(th)))
    sel = b["time_s"] >= 0.05  # after the contact has settled (about 0.01 s)
    a_fit = np.polyfit(b["time_s"][sel], b["vx_m_s"][sel], 1)[0]
    if a_exp > 0:
        c.check(abs(a_fit / a_exp - 1) < 0.02,
                f"slope {theta_deg} deg, mu {mu}: a = {a_fit:.4f} m/s^2 vs g (sin - mu cos) = "
                f"{a_exp:.4f} (within 2 %)")
    else:
        # Sticking: once the contact has taken the load (the tangential springs deflect by
        # ~0.015 dp while the normal force builds up, then ring down over ~0.1 s), the block
        # stays put.
        x = b["x_m"][b["time_s"] >= 0.1]
        moved = np.max(np.abs(x - x[0]))
        c.check(moved < 1e-3 * DP,
                f"slope {theta_deg} deg, mu {mu} > tan: block holds (moves {moved / DP:.2e} dp "
                "after 0.1 s, < 1e-3 dp)")

# --- The DEM sub-cycle keeps the contact candidates from search to search ([blocks]
# search_travel, here 0.1 dp, the default 0.02): the 30 deg, mu 0.3 slope sub-cycled slides as
# the law says, with its
# candidates searched again as it travels, and as when they are searched before every half-step
# (search_travel = 0; the two differ only in the order of a row's candidates, so in the last
# bits of the sums). Break tried: without the travel test (a search only after a re-sort) the
# block outran its candidates and the run stopped ("a block point moved 0.408969 dp in the DEM
# sub-cycle since its contact candidates were found, more than they cover").
th = math.radians(30.0)
a_exp = G * (math.sin(th) - 0.3 * math.cos(th))
runs = {}
for travel in ("0.1", "0"):
    d = dem_case(f"slope_subcycle_{travel}", ['min = [0.1, 0.1, 0.0]\nmax = [0.2, 0.2, 0.1]\n'
                                              'floor_friction = 0.3'],
                 gravity=(G * math.sin(th), 0.0, -G * math.cos(th)), end=0.3,
                 extra=f"[blocks]\nsubcycle = true\nsearch_travel = {travel}\n")
    runs[travel] = (block(d, 0), run_json(d))
(b, j), (b0, j0) = runs["0.1"], runs["0"]
sel = b["time_s"] >= 0.05
a_fit = np.polyfit(b["time_s"][sel], b["vx_m_s"][sel], 1)[0]
travelled = (b["x_m"][-1] - b["x_m"][0]) / DP
searches, half_steps = j["metrics"]["contact_searches"], 2 * j["steps"]
c.check(abs(a_fit / a_exp - 1) < 0.02 and travelled / 0.3 <= searches < half_steps / 2,
        f"slope 30 deg, mu 0.3, sub-cycled: a = {a_fit:.4f} vs {a_exp:.4f} m/s^2 (2 %); "
        f"{searches} candidate searches in {half_steps} half-steps over {travelled:.1f} dp "
        f"(at least one per 0.3 dp: 0.1 dp + the step's 0.2 dp)")
gap = (np.max(np.abs(b["x_m"] - b0["x_m"])) if len(b0["x_m"]) == len(b["x_m"]) else float("inf"))
# 1e-9 dp: last-bit differences grown over the slide's 31 steps (measured 4e-10 dp).
c.check(j0["metrics"]["contact_searches"] == 2 * j0["steps"] and gap < 1e-9 * DP,
        f"search_travel = 0 searches before every half-step ({j0['metrics']['contact_searches']} "
        f"in {j0['steps']} steps) and slides the same way (largest difference {gap / DP:.1e} dp)")

# --- A block resting on a box obstacle, overhanging its edge: the edge is flat too ----------
d = dem_case("on_box", ['min = [0.33, 0.1, 0.1]\nmax = [0.43, 0.2, 0.2]'],
             extra='[[boundary.box]]\nmin = [0.3, 0.1, 0.0]\nmax = [0.4, 0.2, 0.1]\n', end=0.3)
b = block(d, 0)
# Its weight sits off the support's centre, so the soft contact (E = 1e8) lets it settle with a
# tilt of about 0.05 deg, rocking down over ~0.2 s; an edge that pushed as a false overlap would
# throw it off (it did, before edge particles met faces).
speed = np.linalg.norm(np.stack([b["vx_m_s"], b["vy_m_s"], b["vz_m_s"]], axis=1), axis=1)
moved = np.linalg.norm(np.stack([b["x_m"] - b["x_m"][0], b["z_m"] - b["z_m"][0]], axis=1), axis=1)
rot = np.max(b["rotation_deg"])
early, late = b["time_s"] < 0.1, b["time_s"] >= 0.2
# (Settling into the tilt within ~10 ms moves the centre at ~1e-2 m/s; the false overlap threw
# it at 1.2 m/s.)
c.check(np.max(moved) < 0.01 * DP and rot < 0.1 and np.max(speed) < 0.05 and
        np.max(speed[late]) < 0.5 * np.max(speed[early]),
        f"block overhanging a box's edge rests: moves at most {np.max(moved) / DP:.1e} dp, turns "
        f"at most {rot:.3f} deg, speed at most {np.max(speed):.1e} m/s, decaying to "
        f"{np.max(speed[late]):.1e} m/s after 0.2 s")

# --- Restitution: dropped from 0.05 m, the block rebounds with e --------------------------
for e in (0.5, 0.8):
    d = dem_case(f"drop_{e}", [f'min = [0.1, 0.1, 0.05]\nmax = [0.2, 0.2, 0.15]\nrestitution = {e}'],
                 end=0.16, sample=0.0002)
    b = block(d, 0)
    i = int(np.argmin(b["vz_m_s"]))
    v_in = -b["vz_m_s"][i]
    v_out = np.max(b["vz_m_s"][i:])
    c.check(abs(v_out / v_in / e - 1) < 0.10,
            f"drop: impact {v_in:.3f} m/s, rebound {v_out:.3f} m/s, e = {v_out / v_in:.3f} vs "
            f"{e} (within 10 %)")

# With water elsewhere in the tank the fluid sets dt (about 3e-4 s, longer than a contact):
# the contact limit must act before the impact, not only once the particles overlap. Concrete
# stiffness (E = 8e9 Pa) as in the pier case.
d = dem_case("drop_fluid", ['min = [0.1, 0.1, 0.05]\nmax = [0.2, 0.2, 0.15]\nrestitution = 0.5'],
             end=0.16, sample=0.0002, material='density = 2400.0\nE = 8e9\nnu = 0.35\n',
             extra='[fluid]\nrho0 = 1000.0\n[[fluid.box]]\nmin = [0.7, 0.0, 0.0]\n'
                   'max = [1.0, 0.4, 0.04]\n')
b = block(d, 0)
i = int(np.argmin(b["vz_m_s"]))
v_in, v_out = -b["vz_m_s"][i], np.max(b["vz_m_s"][i:])
lim = run_json(d)["metrics"]["time_step"]["limited_by"]
c.check(abs(v_out / v_in / 0.5 - 1) < 0.10 and lim["contact"] > 0,
        f"drop with fluid setting dt (E 8e9): e = {v_out / v_in:.3f} vs 0.5 (within 10 %); "
        f"half-steps limited by contact {lim['contact']}, by the fluid {lim['viscous_acoustic']}")

# --- Two stacked blocks: they stay stacked; a push above mu N slides the top one -----------
W = 2400 * 0.1 ** 3 * G  # weight of one block
for factor in (0.8, 1.2):
    d = dem_case(f"stack_{factor}", [
        'name = "bottom"\nmin = [0.1, 0.1, 0.0]\nmax = [0.2, 0.2, 0.1]\nfloor_friction = 0.6',
        f'name = "top"\nmin = [0.1, 0.1, 0.1]\nmax = [0.2, 0.2, 0.2]\nfriction = 0.5\n'
        f'load = [{factor * 0.5 * W!r}, 0.0, 0.0]\nload_start = 0.1'], end=0.3)
    bot, top = block(d, 0), block(d, 1)
    before = top["time_s"] < 0.1
    rel = (top["x_m"] - bot["x_m"]) - (top["x_m"][0] - bot["x_m"][0])
    still = np.max(np.abs(rel[before]))
    c.check(still < 1e-3 * DP, f"stack: before the push the top block moves {still / DP:.1e} dp "
            "on the bottom one (< 1e-3 dp)")
    if factor > 1:
        # The top block's friction is the mean of the two structures' block-block friction.
        mu = (0.5 + 0.5) / 2
        a_exp = (factor * 0.5 * W - mu * W) / (W / G)
        sel = (top["time_s"] > 0.12) & (top["time_s"] < 0.25)
        a_fit = np.polyfit(top["time_s"][sel], top["vx_m_s"][sel] - bot["vx_m_s"][sel], 1)[0]
        c.check(rel[-1] > 0.5 * DP and abs(a_fit / a_exp - 1) < 0.05,
                f"push 1.2 mu N: the top block slides {rel[-1] / DP:.2f} dp, a = {a_fit:.3f} vs "
                f"(F - mu N) / M = {a_exp:.3f} m/s^2 (within 5 %)")
    else:
        c.check(np.max(np.abs(rel)) < 0.05 * DP,
                f"push 0.8 mu N: the top block stays (moves {np.max(np.abs(rel)) / DP:.3f} dp, "
                "elastic, < 0.05 dp)")
    c.check(np.max(np.abs(bot["x_m"] - bot["x_m"][0])) < 0.05 * DP,
            f"push {factor} mu N: the bottom block holds on the floor (mu 0.6)")
# --- Torque-free asymmetric block: |L| and energy kept over 1e4 steps, precession, rigidity ---
d = dem_case("spin", ['min = [0.4, 0.1, 0.2]\nmax = [0.46, 0.18, 0.3]\n'
                      'angular_velocity = [0.5, 10.0, 0.8]'],
             gravity=(0.0, 0.0, 0.0), end=100.0, sample=0.05, steps=10000)
b = block(d, 0)
w = np.stack([b["wx_rad_s"], b["wy_rad_s"], b["wz_rad_s"]], axis=1)
L = np.stack([b["Lx_kg_m2_s"], b["Ly_kg_m2_s"], b["Lz_kg_m2_s"]], axis=1)
E = 0.5 * np.sum(w * L, axis=1)
steps = run_json(d)["steps"]
dL = np.max(np.abs(np.linalg.norm(L, axis=1) / np.linalg.norm(L[0]) - 1))
dE = np.max(np.abs(E / E[0] - 1))
c.check(steps == 10000 and dL < 1e-6 and dE < 1e-6,
        f"free rotation: over {steps} steps |L| drifts {dL:.1e}, kinetic energy {dE:.1e} (< 1e-6)")
# Precession: the part of the angular velocity across L turns about L (L itself is fixed).
Lh = L[0] / np.linalg.norm(L[0])
wp = w - np.outer(w @ Lh, Lh)
cosang = wp @ wp[0] / (np.linalg.norm(wp, axis=1) * np.linalg.norm(wp[0]))
turn = np.max(np.arccos(np.clip(cosang, -1, 1)))
c.check(turn > 1.0, f"free rotation: the angular velocity precesses about L (its part across L "
        f"turns by up to {turn:.2f} rad)")
import glob
import h5py


def block_points(f):
    with h5py.File(f) as h:
        sel = h["kind"][:] == 2
        order = np.argsort(h["id"][:][sel])
        return h["position"][:][sel][order]


snaps = sorted(glob.glob(d + "/particles_*.h5"))
x0, x1 = block_points(snaps[0]), block_points(snaps[-1])
d0 = np.linalg.norm(x0[:, None] - x0[None], axis=2)
d1 = np.linalg.norm(x1[:, None] - x1[None], axis=2)
c.check(np.max(np.abs(d1 - d0)) < 1e-12,
        f"free rotation: particle distances kept to {np.max(np.abs(d1 - d0)):.1e} m (rigid, < 1e-12)")
# --- A block thrown out of the domain stops the run with a message naming it ----------------
d, p = dem_case("escape", ['min = [0.1, 0.1, 0.2]\nmax = [0.2, 0.2, 0.3]\nvelocity = [0.0, 0.0, 3.0]'],
                check=False)
last = p.stderr.strip().splitlines()[-1]
c.check(p.returncode != 0 and "block 0 of structure 'structure0' left the domain" in last
        and run_json(d)["status"] == "failed", f"escaping block: exit {p.returncode}, {last!r}")
c.done()
