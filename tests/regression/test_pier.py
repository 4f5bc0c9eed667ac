"""The method's pier test, coarse (cases/pier/coarse.toml, PHYSICS.md §7): the debris reaches
the pier; at alpha = 0.4 bonds break after the debris arrives and the pier comes apart (its
lower joint loses all its bonds and the bottom block, which takes the impact, is pushed out from
under the two above); at alpha = 1 no bond breaks and the blocks move as one (the pier slides on
its frictionless floor). Also the metrics the case reports, the plots of `--plots` and its
rendered views (ParaView) of both runs in report.html, looked at in headless Chromium."""
import csv
import os
import shutil
import subprocess

import numpy as np
from matplotlib import image

from common import Checks, case, out_dir, run_concurrently, run_json

c = Checks()
dirs = {a: out_dir(f"pier_alpha{a}") for a in ("0.4", "1.0")}
codes = run_concurrently([["run", case("pier", "coarse.toml"), "--out", dirs[a], "--quiet",
                           "--threads", "1", "--set", f"bonds.alpha={a}", "--plots"]
                          + (["--movie"] if a == "1.0" else []) for a in dirs])
c.check(codes == [0, 0], f"both runs completed (exit codes {codes})")
dp, face = 0.05, 2.7  # the pier's impacted face is 2.7 m from the upstream wall
m = {a: run_json(d)["metrics"] for a, d in dirs.items()}
# The figures the README states (validation table, "coarse pier"): arrival 0.941 s, peak fluid
# force 317 N (alpha 0.4) and 319 N (alpha 1). Runs repeat to the bit on any thread count, so the
# bounds are for what moves the last bits (a compiler, the instruction set, a loop summed in
# another order) and no more: the explicit and implicit viscous treatments of the same flow
# moved the arrival by 0.002 s and the peak by 1 % (0.939 s, 317 / 320 N); 0.01 s (two samples
# of the front probe) and 3 %. Break tried: --set sph.alpha_h=0.3 (0.1 in the case) gives an
# arrival at 1.072 s and a peak of 207 N, which fails both (the bounds before, 0.3-1.5 s and
# over 50 N, passed it).
ARRIVAL, PEAK = 0.941, {"0.4": 317.0, "1.0": 319.0}
for a, x in m.items():
    pier = x["structures"]["pier"]
    c.check("front_arrival_time" in x and abs(x["front_arrival_time"] - ARRIVAL) <= 0.01 and
            x["probes"]["front_max"] > face,
            f"alpha {a}: the debris reaches the pier at {x.get('front_arrival_time')} s "
            f"(README {ARRIVAL} s +- 0.01; front probe up to {x['probes']['front_max']:.3f} m, "
            f"the face at {face} m)")
    c.check(abs(pier["peak_fluid_force"] / PEAK[a] - 1) <= 0.03 and
            x["peak_impact_force"] == pier["peak_fluid_force"],
            f"alpha {a}: peak fluid force on the pier {pier['peak_fluid_force']:.1f} N at "
            f"{pier.get('peak_fluid_force_time', float('nan')):.3f} s (README {PEAK[a]} N +- 3 %)")
    # The force probe samples the same force every 5 ms: its largest value is the peak up to
    # the sampling of a peak some 50 ms wide (so within 20 %), never above it.
    fmax = x["probes"]["pier_force_max"]
    c.check(0.8 * pier["peak_fluid_force"] <= fmax <= pier["peak_fluid_force"] * (1 + 1e-12),
            f"alpha {a}: the force probe's largest |F| {fmax:.1f} N is the sampled peak")
    print(f"  alpha {a}: most moved block {x['most_moved_block']} by {x['max_block_displacement']:.4f} m; "
          f"max deformation {x['max_structure_deformation']:.5f} m; max fluid speed "
          f"{x['max_fluid_speed']:.3f} m/s; intact bonds {x['intact_bond_fraction']:.3f}; "
          f"retained upstream {x['retained_volume_fraction']:.3f}")
lo, hi = m["0.4"], m["1.0"]
c.check(lo["broken_bonds"] > 0 and lo["first_break_time"] > lo["front_arrival_time"],
        f"alpha 0.4: {lo['broken_bonds']} of 18 bonds break, the first at "
        f"{lo.get('first_break_time')} s, after the debris arrives")
c.check(hi["broken_bonds"] == 0 and hi["intact_bond_fraction"] == 1.0,
        f"alpha 1.0: no bond breaks ({hi['broken_bonds']} broken, {hi['yielded_bonds']} yielded)")
# Held together, the blocks move as one: their relative motion stays below a hundredth of dp
# (the elastic strain of concrete bonds under the impact is of order 1e-3 dp).
c.check(hi["max_structure_deformation"] < 0.01 * dp,
        f"alpha 1.0: the pier stays whole (max deformation {hi['max_structure_deformation']:.2e} m "
        f"< dp/100), sliding {hi['max_block_displacement']:.4f} m on its frictionless floor")
# The pier comes apart at alpha = 0.4: an interface loses every bond, and its blocks end offset
# against each other by more than u_ult, the plastic slip at which a bond is sheared through
# (5 mm; the intact pier's blocks move 6e-5 m against each other).
u_ult = 0.005
sep = [f for f in lo["bonds"]["pier"]["interfaces"] if f["separated"]]
c.check(lo["separated_interfaces"] >= 1 and len(sep) == lo["separated_interfaces"] and
        lo["first_separation_time"] > lo["front_arrival_time"],
        f"alpha 0.4: the pier comes apart: {lo['separated_interfaces']} interface(s) lose all "
        f"their bonds, the first at {lo.get('first_separation_time')} s")
for f in sep:
    c.check(f["offset"] > u_ult,
            f"alpha 0.4: blocks {f['blocks']} separated at {f['separation_time']:.3f} s "
            f"({f['broken_in_shear']} bonds in shear, {f['broken_in_tension']} in tension) and "
            f"end {f['offset'] * 1e3:.1f} mm apart (> u_ult {u_ult * 1e3:.0f} mm)")
# Where it fails: the surge is shallower than the bottom block, which takes nearly all the
# force; on the frictionless floor it is pushed forward, and the joint above it carries the
# shear of carrying the two upper blocks along. So the lower joint [0, 1] is the one that fails.
rows = [r for r in csv.DictReader(open(os.path.join(dirs["0.4"], "forces.csv")))]
peak = max((r for r in rows if r["target"] == "-1"), key=lambda r: abs(float(r["fx_N"])))
bottom = next(float(r["fx_N"]) for r in rows
              if r["target"] == "0" and r["time_s"] == peak["time_s"])
c.check(bottom > 0.8 * float(peak["fx_N"]) and [0, 1] in [f["blocks"] for f in sep],
        f"alpha 0.4: the bottom block takes {bottom:.1f} of the {float(peak['fx_N']):.1f} N peak, "
        f"and the lower joint is among the separated ones ({[f['blocks'] for f in sep]})")
c.check(hi["separated_interfaces"] == 0, "alpha 1.0: no interface separates")
plots = os.path.join(dirs["0.4"], "plots")
for name in ("most_moved_block.png", "structure_force.png", "bonds.png", "probes.png"):
    path = os.path.join(plots, name)
    ok = os.path.exists(path)
    if ok:
        import matplotlib.image as mpimg
        img = mpimg.imread(path)
        ok = img.shape[0] > 100 and float(img.std()) > 0.01
    c.check(ok, f"--plots wrote {name}, not blank")

# The views (open_in_paraview.py --views through pvpython): at the front's arrival, the peak
# force and the end, in each run. Not blank: particles cover part of the white frame in many
# colours (the speed and block colour maps, grey walls). The two runs' views differ (another
# alpha, another flow after the break). Hiding the particles in open_in_paraview.py's frames
# made the not-blank checks fail (0 % drawn).
def ink(path):
    img = image.imread(path)[..., :3]
    drawn = float((img.min(axis=2) < 0.9).mean())
    colours = len(np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0))
    return img, drawn, colours


views = {}
for a, d in dirs.items():
    for name in ("arrival", "peak", "end"):
        path = os.path.join(d, "views", name + ".png")
        if not os.path.exists(path):
            c.check(False, f"alpha {a}: views/{name}.png ({open(os.path.join(d, 'views.log')).read()[-300:]})")
            continue
        img, drawn, colours = ink(path)
        views[a, name] = img
        c.check(drawn > 0.02 and colours > 50,
                f"alpha {a}: view '{name}' not blank ({100 * drawn:.1f} % drawn, {colours} colours)")
for name in ("peak", "end"):
    if ("0.4", name) in views and ("1.0", name) in views:
        diff = float((np.abs(views["0.4", name] - views["1.0", name]).max(axis=2) > 0.1).mean())
        c.check(diff > 1e-4, f"the '{name}' views of alpha 0.4 and 1 differ ({100 * diff:.3f} % of the pixels)")
# --movie: every snapshot as a frame of movie.gif, which the report links.
from PIL import Image
gif = os.path.join(dirs["1.0"], "movie.gif")
snaps = len([f for f in os.listdir(dirs["1.0"]) if f.startswith("particles_") and f.endswith(".h5")])
frames = Image.open(gif).n_frames if os.path.exists(gif) else 0
c.check(frames == snaps and snaps > 10 and 'href="movie.gif"' in open(os.path.join(dirs["1.0"], "report.html")).read(),
        f"--movie: movie.gif of {frames} frames for {snaps} snapshots, linked from report.html")
html = open(os.path.join(dirs["0.4"], "report.html")).read()
c.check(all(f'src="views/{n}.png"' in html for n in ("arrival", "peak", "end")),
        "report.html shows the three views")
# In a real browser: the report's screenshot, against the same page with the views' images
# taken out; the views add saturated pixels (the colour maps) where the page shows them (the
# coarse pier's report: about 4,800 of them at 1200 px wide; its plots alone about 12,000).
chromium = shutil.which("chromium")
c.check(chromium is not None, "chromium is installed")
if chromium:
    d = dirs["0.4"]
    bare = os.path.join(d, "report_without_views.html")
    open(bare, "w").write(html.replace('src="views/', 'src="none/'))
    sat = {}
    for page in ("report.html", "report_without_views.html"):
        shot = os.path.join(d, page + ".png")
        subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                        f"--screenshot={shot}", "--window-size=1200,6000",
                        "file://" + os.path.join(d, page)], capture_output=True, timeout=300)
        if os.path.exists(shot):
            img = image.imread(shot)[..., :3]
            sat[page] = int(((img.max(axis=2) - img.min(axis=2)) > 0.47).sum())
    c.check(len(sat) == 2 and sat["report.html"] - sat["report_without_views.html"] > 2000,
            f"headless chromium shows the views: {sat}")
c.done()
