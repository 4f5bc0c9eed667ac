"""Plane Poiseuille flow with the hbp module (PHYSICS.md §3, §8; issue "HBP rheology module").

- Newtonian at H/dp = 20: the steady profile against tests/data/poiseuille_reference.csv and the
  transient series (Morris et al. 1997) at three times before steady state, L2 error <= 3 % of
  the centreline velocity (the acceptance bound), and the profile plot.
- hbp with tau_y = 0, n = 1 gives the Newtonian run's state to the bit.
- The stress-divergence form (Newtonian, H/dp = 20) against the transient series at 0.05 and
  0.1 s, L2 <= 3 %.
- Yield-stress laws (coarse variant, H/dp = 10: at H/dp = 20 the eta_max-bound steps take tens
  of minutes, see bench/RESULTS.md "Validation runs"): Bingham tau_y = 10 Pa regularised with
  m = 100 and m = 10, Herschel-Bulkley n = 1.5 with m = 10, each against its HBP-regularised
  column and the ideal one, L2 <= 3 %, and a plug half-width within 2 dp of tau_y / G.
- Implicit viscosity (fluid.rheology.viscous = "implicit", H/dp = 20, K = 3 Pa s so that the
  acoustic step is 5.3x the explicit bound 0.125 h^2 / nu): Newtonian steady and transient,
  Bingham and Herschel-Bulkley with the true HBP law (no cap: plateau 1,003 Pa s, an explicit
  step 1,800x smaller), each L2 <= 3 %; K = 1e4 Pa s at the acoustic step, 5,900x the explicit
  bound, L2 <= 3 %; a solve that cannot converge stops the run naming the step.
"""
import glob
import os
import subprocess
import sys

import math

import h5py
import numpy as np

from common import ROOT, Checks, case, data, out_dir, run, run_json

sys.path.insert(0, os.path.join(ROOT, "cases", "poiseuille"))
from plot import read_profile, steady_profile, transient_newtonian  # noqa: E402

G, H, K, TAU_Y = 1000.0, 0.05, 1.0, 10.0
RHO0, GX = 100.0, 10.0

with open(data("poiseuille_reference.csv")) as f:
    lines = [ln for ln in f if not ln.startswith("#")]
cols = lines[0].strip().split(",")
ref = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])


def ref_at(col, z):
    """The reference column at the bin centres z (the reference is tabulated on |y|/H)."""
    return np.interp(np.abs(z) / H, ref[:, 0], ref[:, cols.index(col)])


def l2(u, z, col):
    """RMS difference over the profile bins, relative to the reference centreline velocity."""
    r = ref_at(col, z)
    return float(np.sqrt(np.mean((u - r) ** 2)) / ref[0, cols.index(col)])


def last_snapshot(d):
    return sorted(glob.glob(os.path.join(d, "particles_*.h5")))[-1]


def check_plug(label, d, dp, threshold):
    """The plug of the last snapshot: the fluid layers whose mean shear rate is below
    `threshold`. There must be one (a run without a plug fails), its edge within 2 dp of
    tau_y / G."""
    with h5py.File(last_snapshot(d)) as f:
        kind = f["kind"][:]
        zf = f["position"][:, 2][kind == 0]
        gd = f["shear_rate"][:][kind == 0]
    nl = int(round(2 * H / dp))
    layers = np.round((zf + H) / dp - 0.5).astype(int)
    zc = (np.arange(nl) + 0.5) * dp - H
    mean_gd = np.array([gd[layers == k].mean() for k in range(nl)])
    plug = np.abs(zc[mean_gd < threshold])
    half = plug.max() + 0.5 * dp if len(plug) else float("nan")
    c.check(len(plug) > 0 and abs(half - TAU_Y / G) <= 2 * dp,
            f"{label}: a plug ({len(plug)} of {nl} layers), half-width {half:.4f} m within 2 dp "
            f"of tau_y / G = {TAU_Y / G:.4f} m")


c = Checks()

# --- Newtonian, H/dp = 20: steady and transient -------------------------------------------
d = out_dir("poiseuille_newtonian")
run(["run", case("poiseuille"), "--out", d, "--quiet"])
t, z, u = read_profile(d)
c.check(len(z) == 40, f"profile has 40 bins (H/dp = 20), got {len(z)}")
e = l2(u[-1], z, "newtonian")
# 3 %: the acceptance bound. Reached steady state: the slowest mode has decayed by
# exp(-pi^2 nu t / L^2) = exp(-6.9) at t = 0.7 s.
c.check(e <= 0.03, f"Newtonian steady profile at t = {t[-1]:.2f} s: L2 error {100 * e:.2f} % <= 3 %")
for ti in (0.02, 0.05, 0.1):
    k = int(np.argmin(np.abs(t - ti)))
    us = transient_newtonian(GX, K / RHO0, 2 * H, z + H, t[k])
    et = float(np.sqrt(np.mean((u[k] - us) ** 2)) / us.max())
    c.check(et <= 0.03, f"transient at t = {t[k]:.3f} s: L2 error {100 * et:.2f} % of the "
                        f"series' centreline {us.max():.3f} m/s <= 3 %")
r = run_json(d)
c.check(r["metrics"]["rheology"]["model"] == "newtonian"
        and r["metrics"]["rheology"]["basal"] == "noslip",
        "run.json names the law and the basal treatment")
c.check(r["metrics"]["time_step"]["limited_by"]["viscous"] > 0,
        "the viscous limit joins the CFL reduction (it bounds dt here)")
with h5py.File(last_snapshot(d)) as f:
    kind = f["kind"][:]
    eta = f["viscosity"][:]
c.check(np.all(eta[kind == 0] == np.float32(K)), "snapshots carry viscosity = K for the fluid")
p = subprocess.run(["/usr/bin/python3", os.path.join(ROOT, "cases", "poiseuille", "plot.py"), d],
                   capture_output=True, text=True)
png = os.path.join(d, "plots", "profile.png")
c.check(p.returncode == 0 and os.path.getsize(png) > 10000,
        f"plot.py wrote {png} ({os.path.getsize(png) if os.path.exists(png) else 0} bytes)")

# --- hbp(tau_y = 0, n = 1) is Newtonian to the bit ----------------------------------------
snaps = {}
for label, sets in (("newtonian", []),
                    ("hbp", ["--set", "fluid.rheology.model=hbp", "--set", "fluid.rheology.n=1",
                             "--set", "fluid.rheology.m=100", "--set", "fluid.rheology.tau_y=0"])):
    dd = out_dir(f"poiseuille_bits_{label}")
    run(["run", case("poiseuille"), "--out", dd, "--quiet", "--end-time", "0.005"] + sets)
    with h5py.File(last_snapshot(dd)) as f:
        snaps[label] = {k: f[k][:] for k in ("id", "position", "velocity", "density", "viscosity")}
same = all(np.array_equal(snaps["newtonian"][k], snaps["hbp"][k]) for k in snaps["hbp"])
c.check(same, "hbp with tau_y = 0, n = 1: state after 0.005 s bitwise equal to newtonian")

# --- yield-stress laws, coarse (H/dp = 10), two runs at a time on one thread each -----------
law = ["--set", "fluid.rheology.model=hbp", "--set", f"fluid.rheology.tau_y={TAU_Y}",
       "--set", "fluid.rheology.eta_max=10"]
runs = [  # label, extra keys, reference columns, end time (steady by then, see the note below)
    ("bingham_m100", law + ["--set", "fluid.rheology.m=100"], ["bingham_hbp_m100", "bingham_ideal"],
     0.7),
    ("bingham_m10", law + ["--set", "fluid.rheology.m=10"], ["bingham_hbp_m10", "bingham_ideal"],
     0.7),
    ("hb_m10", law + ["--set", "fluid.rheology.m=10", "--set", "fluid.rheology.n=1.5"],
     ["hb_n1.5_hbp_m10", "hb_n1.5_ideal"], 0.3),
]
# Steady by the end time: the centreline speed approaches its limit geometrically (ratio about
# 0.4 per 0.1 s for Bingham, far less for Herschel-Bulkley), so a change below 0.5 % over the
# last 0.1 s (checked below) leaves less than 0.35 % to go, small against the 3 % bound.
dirs = {label: out_dir(f"poiseuille_{label}") for label, *_ in runs}
dirs["stress"] = out_dir("poiseuille_stress")
pending = [("stress", ["--set", "fluid.rheology.form=stress"], None, 0.1)] + list(runs)
active, codes = [], {}
while pending or active:  # two runs at a time, one thread each
    while pending and len(active) < 2:
        label, sets, _, end = pending.pop(0)
        variant = "case.toml" if label == "stress" else "coarse.toml"
        active.append((label, subprocess.Popen(
            [os.environ.get("SABO", "sabo"), "run", case("poiseuille", variant), "--out",
             dirs[label], "--quiet", "--threads", "1", "--end-time", str(end)] + sets,
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)))
    label, q = active.pop(0)
    err = q.communicate()[1]
    codes[label] = q.returncode
    if q.returncode != 0:
        sys.stderr.write(err)
c.check(all(v == 0 for v in codes.values()), f"all runs completed (exit codes {codes})")
t, z, u = read_profile(dirs["stress"])
for ti in (0.05, 0.1):
    k = int(np.argmin(np.abs(t - ti)))
    us = transient_newtonian(GX, K / RHO0, 2 * H, z + H, t[k])
    et = float(np.sqrt(np.mean((u[k] - us) ** 2)) / us.max())
    c.check(et <= 0.03, f"stress-divergence form, transient at t = {t[k]:.3f} s: L2 error "
                        f"{100 * et:.2f} % <= 3 %")
dp = 0.005
for label, _, columns, _ in runs:
    t, z, u = read_profile(dirs[label])
    k = int(np.argmin(np.abs(t - (t[-1] - 0.1))))
    drift = abs(u[-1].max() - u[k].max()) / u[-1].max()
    c.check(drift < 5e-3, f"{label}: steady (centreline changed {100 * drift:.2f} % in the last 0.1 s)")
    for col in columns:
        e = l2(u[-1], z, col)
        # 3 %: the acceptance bound. The cap eta_max = 10 Pa s alone moves the profile by at most
        # 0.7 % (steady solution of the capped law, computed by plot.steady_profile).
        c.check(e <= 0.03, f"{label} at t = {t[-1]:.2f} s vs {col}: L2 error {100 * e:.2f} % <= 3 %")
    # Plug: the fluid layers whose mean shear rate is below 1 1/s (the ideal law reaches 1 1/s
    # 1e-3 m = 0.2 dp outside its yield surface y0 = tau_y / G).
    check_plug(label, dirs[label], dp, 1.0)

# --- implicit viscosity ---------------------------------------------------------------------
K3, DP20 = 3.0, 0.0025
H20 = math.sqrt(3.0) * DP20  # h at coefh 1
implicit = ["--set", "fluid.rheology.viscous=implicit", "--set", f"fluid.rheology.K={K3}",
            "--set", "sph.v_est=0.4167"]  # c0 = 10 x the Newtonian centreline speed G H^2 / 2K
yield_law = ["--set", "fluid.rheology.model=hbp", "--set", f"fluid.rheology.tau_y={TAU_Y}"]
imp_runs = [  # label, keys, end time
    ("implicit_newtonian", implicit, 0.25),
    ("implicit_bingham", implicit + yield_law + ["--set", "fluid.rheology.m=100"], 0.4),
    ("implicit_hb", implicit + yield_law + ["--set", "fluid.rheology.m=10",
                                            "--set", "fluid.rheology.n=1.5"], 0.4),
    ("implicit_1e4", ["--set", "fluid.rheology.viscous=implicit", "--set", "fluid.rheology.K=1e4",
                      "--set", "sph.c0=12.5", "--set", "case.sample_interval=0.002"], 0.02),
    # Two iterations cannot reach 1e-6 from rest at eta = 1e4 Pa s (it takes about 20).
    ("implicit_stuck", ["--set", "fluid.rheology.viscous=implicit", "--set", "fluid.rheology.K=1e4",
                        "--set", "sph.c0=12.5", "--set", "fluid.rheology.max_iterations=2"], 0.02),
]
imp_dirs = {label: out_dir(f"poiseuille_{label}") for label, *_ in imp_runs}
pending, active, codes = list(imp_runs), [], {}
while pending or active:  # two runs at a time, one thread each
    while pending and len(active) < 2:
        label, sets, end = pending.pop(0)
        active.append((label, subprocess.Popen(
            [os.environ.get("SABO", "sabo"), "run", case("poiseuille"), "--out", imp_dirs[label],
             "--quiet", "--threads", "1", "--end-time", str(end)] + sets,
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)))
    label, q = active.pop(0)
    q.communicate()
    codes[label] = q.returncode
c.check(all(codes[l] == 0 for l in codes if l != "implicit_stuck"),
        f"implicit runs completed (exit codes {codes})")


def implicit_summary(label, nu):
    """run.json's solver figures, and the run's smallest dt against the explicit bound."""
    r = run_json(imp_dirs[label])
    vs = r["metrics"]["rheology"]["viscous_solver"]
    ratio = r["metrics"]["time_step"]["min_dt"] / (0.125 * H20 ** 2 / nu)
    c.check("viscous" not in r["metrics"]["time_step"]["limited_by"] and ratio >= 5,
            f"{label}: dt {r['metrics']['time_step']['min_dt']:.3g} s is {ratio:.0f}x the explicit "
            f"bound 0.125 h^2 / nu_max (>= 5), no viscous limit; CG {vs['mean_iterations']:.1f} "
            f"iterations a solve on average, {vs['max_iterations_used']} at most, residual "
            f"<= {vs['max_residual']:.2g} (tolerance {vs['tolerance']:.0e})")
    return r


def ideal(z, n):
    """Bingham (n = 1) or Herschel-Bulkley closed form with K = K3 (PHYSICS.md §8)."""
    y, y0 = np.abs(z), TAU_Y / G
    a = n / (n + 1)
    core = a * (G * H - TAU_Y) ** ((n + 1) / n) / (G * K3 ** (1 / n))
    return core - a * np.maximum(G * y - TAU_Y, 0) ** ((n + 1) / n) / (G * K3 ** (1 / n))


implicit_summary("implicit_newtonian", K3 / RHO0)
t, z, u = read_profile(imp_dirs["implicit_newtonian"])
us = G * (H ** 2 - z ** 2) / (2 * K3)
e = float(np.sqrt(np.mean((u[-1] - us) ** 2)) / us.max())
c.check(e <= 0.03, f"implicit Newtonian steady at t = {t[-1]:.2f} s: L2 error {100 * e:.2f} % <= 3 %")
for ti in (0.01, 0.02, 0.04):  # nu t / L^2 = 0.03 ... 0.12: the start-up, far from steady
    k = int(np.argmin(np.abs(t - ti)))
    ut = transient_newtonian(GX, K3 / RHO0, 2 * H, z + H, t[k])
    et = float(np.sqrt(np.mean((u[k] - ut) ** 2)) / ut.max())
    c.check(et <= 0.03, f"implicit transient at t = {t[k]:.3f} s: L2 error {100 * et:.2f} % <= 3 %")
for label, n, m in (("implicit_bingham", 1.0, 100.0), ("implicit_hb", 1.5, 10.0)):
    r = implicit_summary(label, (K3 + m * TAU_Y) / RHO0)  # nu of the plateau K + m tau_y
    c.check("eta_max" not in r["metrics"]["rheology"]
            and r["metrics"]["rheology"]["max_viscosity"] > 0.9 * (K3 + m * TAU_Y),
            f"{label}: the true law, no cap (largest viscosity "
            f"{r['metrics']['rheology']['max_viscosity']:.0f} Pa s of the plateau {K3 + m * TAU_Y:.0f})")
    t, z, u = read_profile(imp_dirs[label])
    k = int(np.argmin(np.abs(t - (t[-1] - 0.1))))
    drift = abs(u[-1].max() - u[k].max()) / u[-1].max()
    c.check(drift < 5e-3, f"{label}: steady (centreline changed {100 * drift:.2f} % in the last 0.1 s)")
    law_eta = (lambda g, n=n, m=m: K3 * np.maximum(g, 1e-6) ** (n - 1)
               + TAU_Y * (-np.expm1(-m * np.maximum(g, 1e-6))) / np.maximum(g, 1e-6))
    for name, ref_u in (("its HBP law", steady_profile(law_eta, G, H, z)), ("the ideal law", ideal(z, n))):
        e = float(np.sqrt(np.mean((u[-1] - ref_u) ** 2)) / ref_u.max())
        c.check(e <= 0.03, f"{label} vs {name}: L2 error {100 * e:.2f} % <= 3 %")
    # The plug: layers whose mean shear rate is below the ideal law's 0.2 dp outside the yield
    # surface, ((G 0.2 dp) / K)^(1/n) (1 1/s at K = 1, n = 1, as above; the regularised law
    # shears its plug at (G y) / (K + m tau_y) <= 0.1 1/s). There must be one, and its edge
    # within 2 dp of tau_y / G.
    check_plug(label, imp_dirs[label], DP20, (G * 0.2 * DP20 / K3) ** (1 / n))
implicit_summary("implicit_1e4", 1e4 / RHO0)
t, z, u = read_profile(imp_dirs["implicit_1e4"])
us = G * (H ** 2 - z ** 2) / (2 * 1e4)
for k in (len(t) // 2, len(t) - 1):  # the flow is steady within 1e-4 s (L^2 / (pi^2 nu))
    e = float(np.sqrt(np.mean((u[k] - us) ** 2)) / us.max())
    c.check(e <= 0.03, f"eta = 1e4 Pa s at t = {t[k]:.3f} s: L2 error {100 * e:.2f} % <= 3 %")
r = run_json(imp_dirs["implicit_stuck"])
c.check(codes["implicit_stuck"] != 0 and r["status"] == "failed"
        and "hbp.viscous_solve" in r["reason"] and "step 0" in r["reason"]
        and "did not converge in 2 iterations" in r["reason"],
        f"a solve that does not converge stops the run: {r.get('reason')!r}")
c.done()
