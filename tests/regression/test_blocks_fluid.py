"""Rigid blocks in water (PHYSICS.md §4): a block of density 500 floats at its equilibrium
draft, one of density 2400 sinks and rests on the floor, and the total momentum of fluid and
blocks changes only by the impulse of the walls (and of gravity)."""
import glob
import os

import h5py
import numpy as np

from common import Checks, case, out_dir, run, run_json, series

c = Checks()


def block_rows(d):
    return series(os.path.join(d, "blocks.csv"))


def variant(name, replace):
    """The floating-block case with some text replaced, written into the output folder."""
    d = out_dir("blocks_fluid_" + name)
    os.makedirs(d, exist_ok=True)
    with open(case("floating_block")) as f:
        text = f.read()
    for a, b in replace:
        assert a in text, a
        text = text.replace(a, b)
    path = os.path.join(d, "case.toml")
    with open(path, "w") as f:
        f.write(text)
    return d, path


# --- Floating: density 500, height 0.2 m: equilibrium draft 0.1 m ---------------------------
d, path = variant("float", [])
run(["run", path, "--out", d, "--quiet"])
b = block_rows(d)
level = series(os.path.join(d, "probes.csv"))["level_height_m"]
t = np.array(b["time_s"])
draft = np.array(level) - (np.array(b["z_m"]) - 0.1)
# The heave period is about 1.1 s (added mass of the narrow tank); the mean over t >= 0.5 s
# (more than one period) is the equilibrium the oscillation decays towards.
late = t >= 0.5
mean = float(np.mean(draft[late]))
c.check(abs(mean / 0.1 - 1) < 0.05,
        f"floating block: mean draft {mean:.4f} m vs rho_b / rho_w h = 0.1 m (within 5 %)")
early = np.ptp(draft[t < 0.7])
final = np.ptp(draft[t >= 1.4])
c.check(final < 0.7 * early, f"floating block: heave decays (range {early:.4f} m -> {final:.4f} m)")
r = run_json(d)
c.check(r["excluded_particles"] == 0, "floating block: no fluid particle excluded")

# --- Sinking: density 2400 goes down and rests on the floor ---------------------------------
# It lands at about 0.42 s and settles chaotically: a 5 % change of the CFL number moves its
# speed over 0.7-0.9 s between 1.8e-3 and 5.2e-3 m/s (1.9e-3 and 4.8e-3 before the SIMD force
# pass). Over 1.3-1.5 s it is below 3e-4 m/s in all of them, so rest is judged there.
d, path = variant("sink", [("density = 500.0", "density = 2400.0"), ("end_time = 2.0", "end_time = 1.5")])
run(["run", path, "--out", d, "--quiet"])
b = block_rows(d)
t = np.array(b["time_s"])
z = np.array(b["z_m"])
v = np.linalg.norm(np.stack([b["vx_m_s"], b["vy_m_s"], b["vz_m_s"]], axis=1), axis=1)
rest = t >= 1.3
dp = 0.02
c.check(np.all(np.abs(z[rest] - 0.1) < 0.01 * dp),
        f"sinking block rests on the floor: centre at {z[-1]:.5f} m vs 0.1 m (within 0.01 dp)")
c.check(np.max(v[rest]) < 2e-3, f"sinking block at rest: speed below {np.max(v[rest]):.1e} m/s "
        "over the last 0.2 s (< 2e-3 m/s)")


# --- Momentum: change of fluid + block momentum = impulse of walls (+ gravity) ---------------
def momentum_check(label, extra, g):
    d = out_dir("blocks_fluid_momentum_" + label)
    run(["run", case("floating_block", "closed_tank.toml"), "--out", d, "--quiet"] + extra)
    r = run_json(d)
    m = r["metrics"]["fluid_mass"]["particle_mass"]
    bl = block_rows(d)
    fo = series(os.path.join(d, "forces.csv"))
    walls = [i for i, x in enumerate(fo["target"]) if x == -2000]
    J = {fo["time_s"][i]: np.array([fo[k][i] for k in ("jx_N_s", "jy_N_s", "jz_N_s")]) for i in walls}
    Pb, Mb = {}, {}
    for i, tb in enumerate(bl["time_s"]):
        Pb[tb] = Pb.get(tb, 0) + bl["mass_kg"][i] * np.array([bl[k][i] for k in ("vx_m_s", "vy_m_s", "vz_m_s")])
        Mb[tb] = Mb.get(tb, 0) + bl["mass_kg"][i]
    worst, P0, n = 0.0, None, 0
    for f in sorted(glob.glob(d + "/particles_*.h5")):
        with h5py.File(f) as h:
            ts, kind, vel = float(h.attrs["time"]), h["kind"][:], h["velocity"][:]
        fluid = kind == 0
        if ts not in J:
            continue
        P = m * vel[fluid].sum(axis=0) + Pb[ts]
        M = m * fluid.sum() + Mb[ts]
        if P0 is None:
            P0 = P
        expect = P0 + J[ts] + M * np.array(g) * ts
        scale = max(np.linalg.norm(P0), np.linalg.norm(J[ts]), M * np.linalg.norm(g) * ts)
        worst = max(worst, np.linalg.norm(P - expect) / scale)
        n += 1
    steps = r["steps"]
    # The exchange is exact per pair (unit test "fluid-solid pair terms"); what is left is the
    # rounding of the float velocity state (2^-24 relative per particle and step, random in
    # sign): of order 1e-8 of the momentum over these ~500 steps. A missing or one-sided force
    # would show at order 1.
    c.check(n >= 20 and worst < 1e-6,
            f"momentum {label}: |P - P0 - J_walls{' - M g t' if any(g) else ''}| / |P| at most "
            f"{worst:.2e} over {n} snapshots, {steps} steps ({worst / steps:.1e} per step; < 1e-6)")
    return r


momentum_check("no_gravity", [], (0.0, 0.0, 0.0))
momentum_check("gravity", ["--set", "sph.gravity=[0.0,0.0,-9.81]"], (0.0, 0.0, -9.81))
c.done()
