"""Opens this run's particles in ParaView with sabo's colouring: fluid by speed, blocks by block
id, walls grey and semi-transparent. sabo writes this script beside particles.xdmf.

    paraview --script=open_in_paraview.py             the ParaView GUI, at the last snapshot
    pvpython open_in_paraview.py --screenshot a.png   headless: renders a PNG (under xvfb-run
                                                      where there is no display)
    pvpython open_in_paraview.py --time 0.5 ...       the snapshot nearest t = 0.5 s
    pvpython open_in_paraview.py --views DIR          DIR/arrival.png, peak.png, end.png: the
                                                      snapshots nearest the front's arrival and
                                                      the peak fluid force (run.json) and the
                                                      last one, one camera; DIR/views.json
    pvpython open_in_paraview.py --movie run.gif      every snapshot, one camera, as a GIF

Snapshots are point clouds (one vertex per particle) with the arrays of particles_*.h5; the
`kind` array tells fluid (0), boundary (1) and block (2) particles apart.
"""
import argparse
import json
import os
import sys

from paraview import simple as pv

HERE = os.path.dirname(os.path.abspath(__file__))


def part(reader, name, kind):
    """The particles of one kind (a Threshold on `kind`)."""
    t = pv.Threshold(registrationName=name, Input=reader)
    t.Scalars = ["POINTS", "kind"]
    t.LowerThreshold = kind
    t.UpperThreshold = kind
    t.ThresholdMethod = "Between"
    return t


def open_run(view, time=None):
    reader = pv.Xdmf3ReaderS(registrationName="particles",
                             FileName=[os.path.join(HERE, "particles.xdmf")])
    reader.UpdatePipelineInformation()
    times = list(reader.TimestepValues) if reader.TimestepValues else [0.0]
    t = times[-1] if time is None else min(times, key=lambda v: abs(v - time))
    view.ViewTime = t
    reader.UpdatePipeline(t)
    shown = {}
    for name, kind in (("boundary", 1), ("blocks", 2), ("fluid", 0)):
        p = part(reader, name, kind)
        p.UpdatePipeline(t)
        if p.GetDataInformation().GetNumberOfPoints() == 0:
            pv.Delete(p)
            continue
        d = pv.Show(p, view)
        d.SetRepresentationType("Points")
        d.PointSize = 3
        if name == "fluid":
            pv.ColorBy(d, ("POINTS", "velocity", "Magnitude"))
            lut = pv.GetColorTransferFunction("velocity")
            lut.ApplyPreset("Turbo", True)
            d.RescaleTransferFunctionToDataRange(True, False)
            d.SetScalarBarVisibility(view, True)
            bar = pv.GetScalarBar(lut, view)
            bar.Title, bar.ComponentTitle = "fluid speed", "(m/s)"
            bar.TitleColor = bar.LabelColor = [0.1, 0.1, 0.1]
            bar.TitleFontSize, bar.LabelFontSize = 14, 12
            bar.RangeLabelFormat = "%-#6.3g"
            bar.WindowLocation = "Any Location"
            bar.Position, bar.ScalarBarLength = [0.85, 0.1], 0.33
        elif name == "blocks":
            pv.ColorBy(d, ("POINTS", "block_id"))
            lut = pv.GetColorTransferFunction("block_id")
            lut.ApplyPreset("Rainbow Uniform", True)
            d.RescaleTransferFunctionToDataRange(True, False)
        else:
            pv.ColorBy(d, None)
            d.AmbientColor = d.DiffuseColor = [0.55, 0.55, 0.55]
            d.Opacity = 0.25
        shown[name] = p
    view.ResetCamera()
    cam = view.GetActiveCamera()
    cam.Elevation(25)
    cam.Azimuth(-35)
    view.ResetCamera()
    return reader, shown, t


def moments():
    """(name, time) of the views: the front's arrival and the peak fluid force on the first
    structure (run.json's metrics, where the run has them) and the end."""
    try:
        with open(os.path.join(HERE, "run.json")) as f:
            metrics = json.load(f).get("metrics", {})
    except (OSError, ValueError):
        metrics = {}
    out = []
    if isinstance(metrics.get("front_arrival_time"), (int, float)):
        out.append(("arrival", float(metrics["front_arrival_time"])))
    structures = metrics.get("structures") or {}
    if structures:
        first = structures[sorted(structures)[0]]
        if isinstance(first.get("peak_fluid_force_time"), (int, float)):
            out.append(("peak", float(first["peak_fluid_force_time"])))
    out.append(("end", None))
    return out


def frame(view, shown, t):
    """The view at the snapshot time t, the speed's colour range from that snapshot."""
    view.ViewTime = t
    for name, p in shown.items():
        p.UpdatePipeline(t)
        if name != "boundary":
            pv.GetDisplayProperties(p, view).RescaleTransferFunctionToDataRange(False, False)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--screenshot", help="render a PNG to this path and exit")
    ap.add_argument("--time", type=float, help="the snapshot nearest this time (s)")
    ap.add_argument("--size", default="1280x720", help="screenshot size, WxH")
    ap.add_argument("--views", help="render the run's views into this folder and exit")
    ap.add_argument("--movie", help="render every snapshot into this GIF and exit")
    args, _ = ap.parse_known_args(sys.argv[1:])  # (the GUI passes options of its own)
    view = pv.GetActiveViewOrCreate("RenderView")
    view.Background = [1, 1, 1]
    try:
        view.UseColorPaletteForBackground = 0
    except AttributeError:
        pass
    w, h = (int(v) for v in args.size.split("x"))
    if args.views or args.movie:
        # One camera for every frame: the one the last snapshot frames.
        reader, shown, t_end = open_run(view, None)
        times = list(reader.TimestepValues) if reader.TimestepValues else [t_end]
        nearest = lambda t: t_end if t is None else min(times, key=lambda v: abs(v - t))
        if args.views:
            os.makedirs(args.views, exist_ok=True)
            made = []
            for name, t in moments():
                ts = nearest(t)
                frame(view, shown, ts)
                path = os.path.join(args.views, name + ".png")
                pv.SaveScreenshot(path, view, ImageResolution=[w, h],
                                  FontScaling="Do not scale fonts")
                made.append({"name": name, "time": t, "snapshot_time": ts, "file": name + ".png"})
                print(f"sabo: view '{name}' at t = {ts:g} s: {path}")
            with open(os.path.join(args.views, "views.json"), "w") as f:
                json.dump(made, f, indent=1)
        if args.movie:
            from PIL import Image
            import tempfile
            frames = []
            with tempfile.TemporaryDirectory() as tmp:
                for k, ts in enumerate(times):
                    frame(view, shown, ts)
                    path = os.path.join(tmp, f"f{k:05d}.png")
                    pv.SaveScreenshot(path, view, ImageResolution=[w, h],
                                      FontScaling="Do not scale fonts")
                    frames.append(Image.open(path).convert("P", palette=Image.ADAPTIVE))
                frames[0].save(args.movie, save_all=True, append_images=frames[1:],
                               duration=100, loop=0)
            print(f"sabo: movie of {len(frames)} snapshots: {args.movie}")
        return
    _, shown, t = open_run(view, args.time)
    print(f"sabo: t = {t:g} s: " + ", ".join(
        f"{n} {p.GetDataInformation().GetNumberOfPoints()}" for n, p in shown.items()))
    if args.screenshot:
        w, h = (int(v) for v in args.size.split("x"))
        pv.SaveScreenshot(args.screenshot, view, ImageResolution=[w, h],
                          FontScaling="Do not scale fonts")
    else:
        pv.Render(view)


if __name__ == "__main__":
    main()
