"""The method's pier test, coarse (cases/pier/coarse.toml, PHYSICS.md §7): the debris reaches
the pier; at alpha = 0.4 bonds break after the debris arrives and the broken joint opens; at
alpha = 1 no bond breaks and the blocks move as one (the pier slides on its frictionless floor). Also the metrics the
case reports and the plots of `--plots`."""
import os

from common import Checks, case, out_dir, run_concurrently, run_json

c = Checks()
dirs = {a: out_dir(f"pier_alpha{a}") for a in ("0.4", "1.0")}
codes = run_concurrently([["run", case("pier", "coarse.toml"), "--out", dirs[a], "--quiet",
                           "--threads", "1", "--set", f"bonds.alpha={a}"]
                          + (["--plots"] if a == "0.4" else []) for a in dirs])
c.check(codes == [0, 0], f"both runs completed (exit codes {codes})")
dp, face = 0.05, 2.7  # the pier's impacted face is 2.7 m from the upstream wall
m = {a: run_json(d)["metrics"] for a, d in dirs.items()}
for a, x in m.items():
    pier = x["structures"]["pier"]
    c.check("front_arrival_time" in x and 0.3 < x["front_arrival_time"] < 1.5 and
            x["probes"]["front_max"] > face,
            f"alpha {a}: the debris reaches the pier at {x.get('front_arrival_time')} s "
            f"(front probe up to {x['probes']['front_max']:.3f} m, the face at {face} m)")
    c.check(pier["peak_fluid_force"] > 50 and x["peak_impact_force"] == pier["peak_fluid_force"],
            f"alpha {a}: peak fluid force on the pier {pier['peak_fluid_force']:.1f} N at "
            f"{pier.get('peak_fluid_force_time', float('nan')):.3f} s")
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
# The broken joint opens: the blocks' relative motion is several times the intact pier's
# (measured 5.8 times; 3 leaves room for the rounding of a changed build).
c.check(lo["max_structure_deformation"] > 3 * hi["max_structure_deformation"],
        f"alpha 0.4: the broken joint opens ({lo['max_structure_deformation']:.2e} m, "
        f"{lo['max_structure_deformation'] / max(hi['max_structure_deformation'], 1e-30):.1f} "
        f"times the intact pier's)")
plots = os.path.join(dirs["0.4"], "plots")
for name in ("most_moved_block.png", "structure_force.png", "bonds.png", "probes.png"):
    path = os.path.join(plots, name)
    ok = os.path.exists(path)
    if ok:
        import matplotlib.image as mpimg
        img = mpimg.imread(path)
        ok = img.shape[0] > 100 and float(img.std()) > 0.01
    c.check(ok, f"--plots wrote {name}, not blank")
c.done()
