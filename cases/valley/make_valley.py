#!/usr/bin/env python3
"""Writes valley.asc: a synthetic catchment after the 2010 Yohutagawa debris flow (Amami-Oshima,
Japan; PHYSICS.md §7). The real terrain is not public; this one has its stated features:

- a concave thalweg about 800 m long from 250 m down to 20 m (steep source reach, about 27°
  at the top, about 4.6° at the outlet): z_t(s) = 20 + a (800 - s) + b (800 - s)^2;
- a V-shaped cross-section (side slopes 0.7, i.e. 35°, rounded over 5 m at the bed) that widens
  towards the outlet into a 20 m wide flat bed where the sabo dam stands (x = 768-774 m), so
  that a dam 9.5 m above the bed has a crest of about 56 m keyed into the sides;
- a fan below the outlet (x > 800 m): the bed keeps a 5 % slope and the sides flatten out.
The catchment (the valley floor and the slopes that drain into it, within the ridges at
|y| = 150 m) is about 0.24 km².

Usage: python3 make_valley.py [OUT.asc] [--cellsize C]   (default valley.asc, C = 2.5 m)
The grid is ESRI ASCII (xllcorner, yllcorner, cellsize, NODATA -9999): x downstream, y across
(the thalweg at y = 0), z up, in metres. Any .asc grid can replace it (README, "valley").
"""
import math
import sys

X0, X1 = 0.0, 1000.0          # grid extent along the valley (m)
Y0, Y1 = -150.0, 150.0        # across
OUTLET = 800.0                # end of the 800 m thalweg
DAM_X = 770.0                 # where the bed is 40 m wide and flat
A_SLOPE = 0.08                # thalweg slope at the outlet
B_CURV = (230.0 - A_SLOPE * OUTLET) / OUTLET ** 2   # z_t(0) = 250 m


def smoothstep(u):
    u = min(1.0, max(0.0, u))
    return u * u * (3 - 2 * u)


def thalweg(x):
    """Bed elevation on the valley axis."""
    if x <= OUTLET:
        d = OUTLET - x
        return 20.0 + A_SLOPE * d + B_CURV * d * d
    return 20.0 - 0.05 * (x - OUTLET)


def half_bed(x):
    """Half width of the flat bed: 0 (a V) upstream, 10 m from x = 700 m on."""
    return 10.0 * smoothstep((x - 600.0) / 100.0)


def side_slope(x):
    """Slope of the valley sides: 0.7 (35°), fading out on the fan."""
    return 0.7 * (1.0 - 0.9 * smoothstep((x - OUTLET) / 100.0))


def elevation(x, y):
    w = 5.0  # rounding of the V's bottom (m)
    d = max(0.0, abs(y) - half_bed(x))
    # The ridges: nothing in the catchment is higher than 250 m.
    return min(250.0, thalweg(x) + side_slope(x) * (math.sqrt(d * d + w * w) - w))


def main(argv):
    out = "valley.asc"
    cell = 2.5
    args = list(argv[1:])
    while args:
        a = args.pop(0)
        if a == "--cellsize":
            cell = float(args.pop(0))
        elif a.startswith("-"):
            print(__doc__.split("\n\n")[2], file=sys.stderr)
            return 2
        else:
            out = a
    ncols = int(round((X1 - X0) / cell))
    nrows = int(round((Y1 - Y0) / cell))
    with open(out, "w") as f:
        f.write(f"ncols {ncols}\nnrows {nrows}\nxllcorner {X0}\nyllcorner {Y0}\n"
                f"cellsize {cell}\nNODATA_value -9999\n")
        for r in range(nrows):  # the first row is the northernmost (largest y)
            y = Y1 - (r + 0.5) * cell
            f.write(" ".join(f"{elevation(X0 + (c + 0.5) * cell, y):.3f}"
                             for c in range(ncols)) + "\n")
    zs = [elevation(x, 0.0) for x in (0.0, DAM_X, OUTLET)]
    print(f"{out}: {ncols} x {nrows} cells of {cell} m; thalweg {zs[0]:.1f} m at x = 0, "
          f"{zs[1]:.1f} m at the dam (x = {DAM_X}), {zs[2]:.1f} m at the outlet")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
