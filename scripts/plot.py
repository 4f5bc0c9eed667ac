#!/usr/bin/python3
"""Plots of a sabo run's series: python3 scripts/plot.py OUT_DIR

Writes OUT_DIR/plots/*.png (matplotlib, Debian's python3-matplotlib; run it with /usr/bin/python3):
- most_moved_block.png: displacement, speed and acceleration magnitude of the block that moved
  most (run.json metrics.most_moved_block) against time, from blocks.csv;
- structure_force.png: the fluid force on each structure (|F| and its x, y, z components) from
  forces.csv, with the front arrival and peak marked from run.json;
- bonds.png: intact, yielded and broken bonds per structure from bonds.csv;
- probes.png: every probe column of probes.csv.
A series whose file is absent is skipped. `sabo run --plots` runs this script at the end of a run.
"""
import csv
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_csv(path):
    if not os.path.exists(path):
        return None
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return rows or None


def column(rows, name):
    return [float(r[name]) for r in rows]


def save(fig, plots, name):
    path = os.path.join(plots, name)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def finish(ax, fig, plots, name, ylabel):
    """A one-panel plot against time: labels, grid, legend, saved as plots/name."""
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, plots, name)


def structure_names(run):
    params = run.get("parameters", {})
    return [s.get("name", f"structure{k}") for k, s in enumerate(params.get("structure", []))]


def plot_most_moved(out, run, plots):
    rows = read_csv(os.path.join(out, "blocks.csv"))
    metrics = run.get("metrics", {})
    if rows is None or "most_moved_block" not in metrics:
        return None
    b = int(metrics["most_moved_block"])
    mine = [r for r in rows if int(float(r["block"])) == b]
    t = column(mine, "time_s")
    disp = column(mine, "displacement_m")
    speed = [math.sqrt(sum(float(r[f"v{c}_m_s"]) ** 2 for c in "xyz")) for r in mine]
    acc = [math.sqrt(sum(float(r[f"a{c}_m_s2"]) ** 2 for c in "xyz")) for r in mine]
    info = metrics.get("blocks", {}).get(str(b), {})
    fig, ax = plt.subplots(3, 1, sharex=True, figsize=(7, 7))
    for a, y, label in zip(ax, (disp, speed, acc),
                           ("displacement (m)", "speed (m/s)", "acceleration (m/s²)")):
        a.plot(t, y, lw=1.2)
        a.set_ylabel(label)
        a.grid(alpha=0.3)
    ax[-1].set_xlabel("time (s)")
    ax[0].set_title(f"block {b} ({info.get('structure', '?')}, cell {info.get('cell', '?')}): "
                    "the block that moved most")
    return save(fig, plots, "most_moved_block.png")


def plot_force(out, run, plots):
    rows = read_csv(os.path.join(out, "forces.csv"))
    if rows is None:
        return None
    names = structure_names(run)
    per = run.get("metrics", {}).get("structures", {})
    fig, ax = plt.subplots(figsize=(7, 4))
    for s, name in enumerate(names):
        mine = [r for r in rows if float(r["target"]) == -1.0 - s]
        if not mine:
            continue
        t = column(mine, "time_s")
        f = [[float(r[f"f{c}_N"]) for r in mine] for c in "xyz"]
        mag = [math.sqrt(x * x + y * y + z * z) for x, y, z in zip(*f)]
        (line,) = ax.plot(t, mag, lw=1.5, label=f"{name} |F|")
        for c, comp in zip("xyz", f):
            ax.plot(t, comp, lw=0.8, ls="--", label=f"{name} F{c}")
        m = per.get(name, {})
        if "front_arrival_time" in m:
            ax.axvline(m["front_arrival_time"], color=line.get_color(), lw=0.8, ls=":")
        if "peak_fluid_force_time" in m:
            ax.plot([m["peak_fluid_force_time"]], [m["peak_fluid_force"]], "v",
                    color=line.get_color())
    return finish(ax, fig, plots, "structure_force.png", "fluid force on the structure (N)")


def plot_bonds(out, run, plots):
    rows = read_csv(os.path.join(out, "bonds.csv"))
    if rows is None:
        return None
    names = structure_names(run)
    fig, ax = plt.subplots(figsize=(7, 4))
    for s in sorted({int(float(r["structure"])) for r in rows}):
        mine = [r for r in rows if int(float(r["structure"])) == s]
        t = column(mine, "time_s")
        name = names[s] if s < len(names) else str(s)
        for col, style in (("intact", "-"), ("yielded", "--"), ("broken", ":")):
            ax.plot(t, column(mine, col), ls=style, label=f"{name} {col}")
    return finish(ax, fig, plots, "bonds.png", "bonds")


def plot_probes(out, run, plots):
    rows = read_csv(os.path.join(out, "probes.csv"))
    if rows is None:
        return None
    cols = [c for c in rows[0] if c != "time_s"]
    if not cols:
        return None
    t = column(rows, "time_s")
    fig, ax = plt.subplots(len(cols), 1, sharex=True, figsize=(7, 2.2 * len(cols) + 0.5),
                           squeeze=False)
    for a, c in zip(ax[:, 0], cols):
        a.plot(t, column(rows, c), lw=1.2)
        a.set_ylabel(c, fontsize=8)
        a.grid(alpha=0.3)
    ax[-1, 0].set_xlabel("time (s)")
    return save(fig, plots, "probes.png")


def main(argv):
    if len(argv) != 2 or argv[1].startswith("-"):
        print(__doc__.strip().splitlines()[0], file=sys.stderr)
        return 2
    out = argv[1]
    try:
        with open(os.path.join(out, "run.json")) as f:
            run = json.load(f)
    except OSError as e:
        print(f"plot.py: cannot read {out}/run.json: {e.strerror}", file=sys.stderr)
        return 1
    plots = os.path.join(out, "plots")
    os.makedirs(plots, exist_ok=True)
    made = [p for p in (plot_most_moved(out, run, plots), plot_force(out, run, plots),
                        plot_bonds(out, run, plots), plot_probes(out, run, plots)) if p]
    for p in made:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
