"""Opens this run's particles in ParaView with sabo's colouring: fluid by speed, blocks by block
id, walls grey and semi-transparent. sabo writes this script beside particles.xdmf.

    paraview --script=open_in_paraview.py             the ParaView GUI, at the last snapshot
    pvpython open_in_paraview.py --screenshot a.png   headless: renders a PNG (under xvfb-run
                                                      where there is no display)
    pvpython open_in_paraview.py --time 0.5 ...       the snapshot nearest t = 0.5 s

Snapshots are point clouds (one vertex per particle) with the arrays of particles_*.h5; the
`kind` array tells fluid (0), boundary (1) and block (2) particles apart.
"""
import argparse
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


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--screenshot", help="render a PNG to this path and exit")
    ap.add_argument("--time", type=float, help="the snapshot nearest this time (s)")
    ap.add_argument("--size", default="1280x720", help="screenshot size, WxH")
    args, _ = ap.parse_known_args(sys.argv[1:])  # (the GUI passes options of its own)
    view = pv.GetActiveViewOrCreate("RenderView")
    view.Background = [1, 1, 1]
    try:
        view.UseColorPaletteForBackground = 0
    except AttributeError:
        pass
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
