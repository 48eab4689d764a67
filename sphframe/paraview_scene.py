"""Open a sphframe run in ParaView, styled: the fluid as Point Gaussians coloured by pressure,
the walls grey, the gauges marked. ``sphframe paraview RUN`` puts a copy of this file in RUN.

    pvpython RUN/paraview_scene.py                       # build the scene (and keep it)
    paraview --script=RUN/paraview_scene.py              # the same, in the GUI
    xvfb-run -a pvpython RUN/paraview_scene.py --screenshot view.png --time 5.0

From ParaView's Python shell: ``Run Script`` on the file. It reads the run folder it sits in
(or ``--run DIR``): ``particles.pvd`` (the frames) and ``case.toml`` (the resolved case, for dx,
the gauges and their positions). Elevation gauges are vertical lines at their x, probes small
spheres at (x, y), all red, named in the lower-left corner. Options: ``--field`` (the fluid's
colouring, default ``pressure``), ``--time`` (the frame shown, default the last),
``--screenshot PNG`` (save the view and exit), ``--size W H`` (pixels), ``--report JSON``
(what was built, for tests).

Standalone on purpose: it runs inside ParaView's own Python, where sphframe is not installed,
and uses only ParaView and the standard library.
"""

import argparse
import json
import os
import sys
import tomllib

from paraview import servermanager
from paraview.simple import (ColorBy, CreateView, GetActiveViewOrCreate, GetAnimationScene,
                             GetColorTransferFunction, Line, PVDReader, Render,
                             SaveScreenshot, SetActiveView, Show, Sphere, Text, Threshold)

FLUID, FIRST_WALL, LAST_WALL = 0, 1, 2     # sphframe's particle kinds: fluid, wall, dummy
GAUGE_RGB = [0.85, 0.1, 0.1]
WALL_RGB = [0.6, 0.6, 0.6]


def _options(argv):
    here = os.path.dirname(os.path.abspath(globals().get("__file__", os.getcwd())))
    ap = argparse.ArgumentParser(description="open a sphframe run in ParaView")
    ap.add_argument("--run", default=here, help="the run folder (default: this file's)")
    ap.add_argument("--field", default="pressure", help="point field colouring the fluid")
    ap.add_argument("--time", type=float, default=None, help="frame time [s] (the last)")
    ap.add_argument("--screenshot", default=None, help="save the view to this PNG and exit")
    ap.add_argument("--size", type=int, nargs=2, default=[1200, 500], metavar=("W", "H"))
    ap.add_argument("--report", default=None, help="write what was built as JSON")
    return ap.parse_known_args(argv)[0]   # the GUI passes arguments of its own


def _kind_range(reader, lo, hi):
    part = Threshold(Input=reader)
    part.Scalars = ["POINTS", "kind"]
    part.LowerThreshold = lo
    part.UpperThreshold = hi
    return part


def _gauges(case):
    """(name, type, x, y or None) of every [gauges.<name>] table of the resolved case that
    has a position (a surge front has none)."""
    out = []
    for name, table in sorted(case.get("gauges", {}).items()):
        if "x_m" not in table:
            continue
        y = table.get("y_m")
        out.append((name, table["type"], float(table["x_m"]), None if y is None else float(y)))
    return out


def build(opts):
    with open(os.path.join(opts.run, "case.toml"), "rb") as f:
        case = tomllib.load(f)
    dx = float(case["particles"]["dx_m"])
    reader = PVDReader(FileName=os.path.join(opts.run, "particles.pvd"))
    reader.UpdatePipelineInformation()
    times = list(reader.TimestepValues) if reader.TimestepValues else [0.0]
    t = times[-1] if opts.time is None else min(times, key=lambda s: abs(s - opts.time))

    view = GetActiveViewOrCreate("RenderView") if opts.screenshot is None else CreateView(
        "RenderView")
    SetActiveView(view)
    view.ViewSize = list(opts.size)
    view.ViewTime = t
    view.InteractionMode = "2D"
    view.OrientationAxesVisibility = 0

    fluid = _kind_range(reader, FLUID, FLUID)
    fd = Show(fluid, view)
    fd.SetRepresentationType("Point Gaussian")
    fd.GaussianRadius = 0.5 * dx
    fd.ShaderPreset = "Plain circle"
    ColorBy(fd, ("POINTS", opts.field))
    fd.RescaleTransferFunctionToDataRange(True, False)
    fd.SetScalarBarVisibility(view, True)
    GetColorTransferFunction(opts.field).ApplyPreset("Cool to Warm", True)

    walls = _kind_range(reader, FIRST_WALL, LAST_WALL)
    wd = Show(walls, view)
    wd.SetRepresentationType("Point Gaussian")
    wd.GaussianRadius = 0.5 * dx
    wd.ShaderPreset = "Plain circle"
    wd.ColorArrayName = ["POINTS", ""]   # solid colour
    wd.AmbientColor = WALL_RGB
    wd.DiffuseColor = WALL_RGB

    reader.UpdatePipeline(t)
    y0, y1 = reader.GetDataInformation().GetBounds()[2:4]
    marks = []
    for name, kind, x, y in _gauges(case):
        if y is None:   # an elevation gauge: its vertical line
            src = Line(Point1=[x, y0, 0.0], Point2=[x, y1, 0.0])
        else:
            src = Sphere(Center=[x, y, 0.0], Radius=0.75 * dx)
        d = Show(src, view)
        d.ColorArrayName = ["POINTS", ""]
        d.AmbientColor = GAUGE_RGB
        d.DiffuseColor = GAUGE_RGB
        d.LineWidth = 2.0
        marks.append({"name": name, "type": kind, "x_m": x, "y_m": y})
    if marks:
        label = Text(Text="gauges: " + ", ".join(m["name"] for m in marks))
        ld = Show(label, view)
        ld.WindowLocation = "Lower Left Corner"
        ld.FontSize = 14
        ld.Color = GAUGE_RGB
    view.ResetCamera()
    if opts.screenshot is None:   # in the GUI: the animation controls follow the frames
        scene = GetAnimationScene()
        scene.UpdateAnimationUsingDataTimeSteps()
        scene.AnimationTime = t
    Render(view)
    return view, {
        "time": t,
        "times": len(times),
        "fluid": {"representation": fd.Representation.GetData(),
                  "colored_by": str(fd.ColorArrayName[1]),
                  "points": servermanager.Fetch(fluid).GetNumberOfPoints()},
        "walls": {"representation": wd.Representation.GetData(),
                  "color": [float(c) for c in wd.DiffuseColor],
                  "colored_by": str(wd.ColorArrayName[1]) or None,
                  "points": servermanager.Fetch(walls).GetNumberOfPoints()},
        "gauges": marks,
    }


def main(argv):
    opts = _options(argv)
    view, report = build(opts)
    if opts.screenshot:
        SaveScreenshot(opts.screenshot, view, ImageResolution=list(opts.size))
    if opts.report:
        with open(opts.report, "w") as f:
            json.dump(report, f, indent=1)


if __name__ != "sphframe.paraview_scene":   # run as a script, not imported
    main(sys.argv[1:])
