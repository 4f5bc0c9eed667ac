"""Column collapse (Koshizuka & Oka 1996) under the criterion of issue 21 §3.

The measured points follow Martin & Moyce, whose gate release time is not in the data: the
experiment's front crawls for its first 0.1-0.2 s while the gate lifts, and the model releases
the column at once. So the comparison allows one time offset:
- fit delta in [0, 0.05] s by least squares of x_sabo(t - delta) against the data up to 0.6 s
  (a grid of 0.1 ms; the sum of squares is smooth in delta at the probe's 0.01 s sampling),
  report it, and require every point within max(0.15 m, 6 %) of the data after the offset;
- require the front's mean speed over 0.2-0.6 s, (x(0.6) - x(0.2)) / 0.4, within 5 % of the
  data's, without the offset.
Deliberate breaks tried, each failed: ten times the artificial viscosity (--set
sph.alpha_h=1.0) slows the front to 4.51 m/s against the data's 4.96 (-9.0 %; the band alone
still passes at delta = 0); the data moved 0.1 s later fits delta at its bound, 0.05 s, with 7 of
its 8 points outside the band and the speed 37 % off.
"""
import csv

import numpy as np

from common import Checks, case, data, out_dir, run, series

T_END = 0.6  # the last data point compared (the case's tank is 4 m long)
DELTA_MAX = 0.05  # s: the offset the criterion allows (issue 21 §3)

c = Checks()
d = out_dir("column_collapse")
run(["run", case("column_collapse"), "--out", d, "--quiet", "--end-time", "0.61"])
s = series(f"{d}/probes.csv")
t_sim, x_sim = np.array(s["time_s"]), np.array(s["front_front_m"])
with open(data("dambreak_koshizuka_oka_1996.csv")) as f:
    rows = [r for r in csv.reader(l for l in f if not l.startswith("#"))][1:]
pts = [(float(a), float(b)) for a, b in rows if float(a) <= T_END]
t_d = np.array([p[0] for p in pts])
x_d = np.array([p[1] for p in pts])


def shifted(delta):
    """sabo's front delayed by delta: x_sabo(t - delta) at the data's times."""
    return np.interp(t_d - delta, t_sim, x_sim)


deltas = np.linspace(0.0, DELTA_MAX, 501)
sse = [float(np.sum((shifted(dl) - x_d) ** 2)) for dl in deltas]
delta = float(deltas[int(np.argmin(sse))])
x_fit = shifted(delta)
print(f"fitted offset delta = {delta:.4f} s (least squares over {len(t_d)} points, "
      f"rms {np.sqrt(min(sse) / len(t_d)):.4f} m)")
print("| t (s) | measured x (m) | sabo x(t - delta) (m) | difference | band | within |")
for t, x, xs in zip(t_d, x_d, x_fit):
    tol = max(0.15, 0.06 * x)  # the acceptance band for this measured data set (issue 2)
    ok = abs(xs - x) <= tol
    print(f"| {t:.3f} | {x:.3f} | {xs:.3f} | {xs - x:+.3f} | {tol:.3f} | {'yes' if ok else 'no'} |")
    c.check(ok, f"t = {t:.3f} s: front {xs:.3f} m (delayed {delta:.4f} s) vs measured {x:.3f} m "
                f"(tol {tol:.3f})")

# The front speed over 0.2-0.6 s, without the offset: the mean speed, (x(0.6) - x(0.2)) / 0.4,
# of each, the data interpolated between its points on either side of 0.2 and of 0.6 s. (A
# least-squares slope through the data's points in the window is not used: they are unevenly
# spaced and the measured front accelerates, 4 to 6 m/s, so it weights the late part.)
t_all = np.array([float(a) for a, b in rows])
x_all = np.array([float(b) for a, b in rows])
v_d = float((np.interp(0.6, t_all, x_all) - np.interp(0.2, t_all, x_all)) / 0.4)
v_s = float((np.interp(0.6, t_sim, x_sim) - np.interp(0.2, t_sim, x_sim)) / 0.4)
print(f"front speed 0.2-0.6 s: sabo {v_s:.3f} m/s, measured {v_d:.3f} m/s "
      f"({100 * (v_s / v_d - 1):+.1f} %)")
c.check(abs(v_s / v_d - 1) <= 0.05, f"front speed {v_s:.3f} m/s vs measured {v_d:.3f} m/s (5 %)")
c.done()
