#!/usr/bin/python3
"""Plot the simulated Poiseuille velocity profile against the analytic one.

usage: cases/poiseuille/plot.py OUT_DIR [--times t1,t2,...]

Reads OUT_DIR/run.json (the parameters the run used) and OUT_DIR/probes.csv (the profile probe)
and writes OUT_DIR/plots/profile.png: the profile at the last sample against the steady solution
of the run's law (closed forms for Newtonian, Bingham and Herschel-Bulkley; the regularised and
capped laws solved numerically), and for a Newtonian run also a few earlier times against the
transient series (Morris et al. 1997). The module `poiseuille_analytic` below is also what the
regression test uses for the transient series.
"""
import json
import math
import os
import re
import sys

import numpy as np


def law(rh):
    """The run's viscosity law eta(gd) (with the cap), from run.json's [fluid.rheology]."""
    model = rh.get("model", "hbp")
    K = rh["K"]
    n = rh.get("n", 1.0)
    m = rh.get("m", 0.0)
    tau_y = rh.get("tau_y", rh.get("coh", 0.0))
    cap = rh.get("eta_max", math.inf)

    def eta(gd):
        g = np.maximum(gd, 1e-6)
        if model == "newtonian":
            e = np.full_like(g, K)
        elif model == "hbp":
            e = K * g ** (n - 1) + tau_y * (-np.expm1(-m * g)) / g
        else:
            e = K * g ** (n - 1) + tau_y / g
        return np.minimum(e, cap)

    return eta, tau_y


def steady_profile(eta, G, H, y):
    """u(|y|) of the steady channel: eta(gd) gd = G |y| solved for gd by bisection, integrated
    from the wall (u = 0 at |y| = H)."""
    ys = np.linspace(0.0, H, 4001)
    tau = G * ys
    lo, hi = np.zeros_like(ys), np.full_like(ys, 1e6)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        too_fast = eta(mid) * mid > tau
        hi = np.where(too_fast, mid, hi)
        lo = np.where(too_fast, lo, mid)
    gd = 0.5 * (lo + hi)
    # u(y) = integral from y to H of gd (trapezoid, from the wall inwards)
    seg = 0.5 * (gd[1:] + gd[:-1]) * np.diff(ys)
    u = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])
    return np.interp(np.abs(y), ys, u)


def transient_newtonian(F, nu, L, yy, t, terms=200):
    """Morris (1997) series: plates at y = 0 and L, body force F, start from rest."""
    u = F * yy * (L - yy) / (2 * nu)
    for k in range(terms):
        n = 2 * k + 1
        u -= (4 * F * L * L / (nu * math.pi ** 3 * n ** 3) * np.sin(n * math.pi * yy / L)
              * math.exp(-n * n * math.pi ** 2 * nu * t / (L * L)))
    return u


def read_profile(out):
    """Times, bin centres and the profile rows of the first profile probe in probes.csv."""
    with open(os.path.join(out, "probes.csv")) as f:
        header = f.readline().strip().split(",")
        data = np.loadtxt(f, delimiter=",", ndmin=2)
    cols, centres = [], []
    for i, c in enumerate(header):
        mt = re.match(r"^(\w+?)_([xyz])([+-][0-9.]+)_m_s$", c)
        if mt:
            cols.append(i)
            centres.append(float(mt.group(3)))
    if not cols:
        sys.exit(f"{out}/probes.csv has no profile probe columns")
    return data[:, 0], np.array(centres), data[:, cols]


def channel(run):
    """G, H, centre, rho0, rheology of the run."""
    p = run["parameters"]
    rho0 = p["fluid"]["rho0"]
    g = p["sph"]["gravity"]
    tank = p["boundary"]["tank"][0]
    zlo, zhi = tank["min"][2], tank["max"][2]
    return rho0 * g[0], 0.5 * (zhi - zlo), 0.5 * (zhi + zlo), rho0, p["fluid"]["rheology"]


def main():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if len(sys.argv) < 2:
        sys.exit(__doc__)
    out = sys.argv[1]
    with open(os.path.join(out, "run.json")) as f:
        run = json.load(f)
    G, H, zc, rho0, rh = channel(run)
    t, z, u = read_profile(out)
    eta, _ = law(rh)
    y = z - zc
    yy = np.linspace(-H, H, 401)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    if rh.get("model") == "newtonian":
        for ti in (0.02, 0.05, 0.1):
            k = int(np.argmin(np.abs(t - ti)))
            if k == len(t) - 1 or abs(t[k] - ti) > 0.25 * (t[1] - t[0]):
                continue
            ua = transient_newtonian(G / rho0, rh["K"] / rho0, 2 * H, yy + H, t[k])
            ax.plot(ua, yy, "-", color="0.6", lw=1)
            ax.plot(u[k], y, "o", ms=3, mfc="none", label=f"sabo t = {t[k]:.3g} s")
    ua = steady_profile(eta, G, H, yy)
    ax.plot(ua, yy, "k-", lw=1.5, label="analytic (steady)")
    ax.plot(u[-1], y, "o", ms=3, color="C3", label=f"sabo t = {t[-1]:.3g} s")
    ax.set_xlabel("u (m/s)")
    ax.set_ylabel("y (m), channel centre at 0")
    ax.set_title(f"Poiseuille, {rh.get('model')} ({run['case']})")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    os.makedirs(os.path.join(out, "plots"), exist_ok=True)
    png = os.path.join(out, "plots", "profile.png")
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    print(png)


if __name__ == "__main__":
    main()
