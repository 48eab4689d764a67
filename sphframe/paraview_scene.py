"""Open a sphframe run in ParaView, styled: the fluid as Point Gaussians coloured by pressure,
the walls grey, the gauges marked. ``sphframe paraview RUN`` puts a copy of this file in RUN.

    pvpython RUN/paraview_scene.py                       # build the scene (and keep it)
    paraview --script=RUN/paraview_scene.py              # the same, in the GUI
    xvfb-run -a pvpython RUN/paraview_scene.py --screenshot view.png --time 5.0

From ParaView's Python shell: ``Run Script`` on the file. It reads the run folder it sits in
(or ``--run DIR``): ``particles.pvd`` (the frames) and ``case.toml`` (the resolved case, for dx,
the gauges and their positions). Elevation gauges are vertical lines at their x, probes small
spheres at (x, y), all red, named in the lower-left corner in the order they stand (by x, then
y). The camera is parallel and fitted to the fluid's bounding box at the frame shown: the fluid
fills the view's limiting dimension (the width for a long flume) but for a small margin.
Options: ``--field`` (the fluid's colouring, default ``pressure``), ``--time`` (the frame
shown, default the last), ``--screenshot PNG`` (save the view and exit), ``--size W H``
(pixels), ``--report JSON`` (what was built, for tests).

Standalone on purpose: it runs inside ParaView's own Python, where sphframe is not installed,
and uses only ParaView and the standard library. It imports ParaView only inside the functions
that draw, so it imports without ParaView (as ``sphframe.paraview_scene``, the one name under
which it does not run itself) and its arithmetic -- ``fit_camera``, ``gauge_order`` -- is
tested that way (tests/test_paraview.py).
"""

import argparse
import json
import os
import sys
import tomllib

FLUID, FIRST_WALL, LAST_WALL = 0, 1, 2     # sphframe's particle kinds: fluid, wall, dummy
GAUGE_RGB = [0.85, 0.1, 0.1]
WALL_RGB = [0.6, 0.6, 0.6]
MARGIN = 0.04    # the fluid's box fills 1 / (1 + MARGIN) of the view's limiting dimension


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


def fit_camera(bounds, view_size, margin=MARGIN):
    """(focal_point, parallel_scale) of a parallel-projection camera looking down -z that fits
    ``bounds`` (xmin, xmax, ymin, ymax[, zmin, zmax], world units) into a view of ``view_size``
    (width, height) pixels: the box's centre in the middle, and the box filling the view's
    limiting dimension (its width for a long flume, its height for a tall column) to
    1 / (1 + margin). The parallel scale is half the height the view shows, in world units."""
    xmin, xmax, ymin, ymax = (float(b) for b in bounds[:4])
    zmin, zmax = (float(b) for b in bounds[4:6]) if len(bounds) >= 6 else (0.0, 0.0)
    w, h = max(xmax - xmin, 0.0), max(ymax - ymin, 0.0)
    aspect = float(view_size[0]) / float(view_size[1])      # width / height of the view
    half = max(0.5 * h, 0.5 * w / aspect)                   # half the height that shows it all
    if half <= 0.0:                                         # one point (or none): any scale
        half = 0.5
    focal = [0.5 * (xmin + xmax), 0.5 * (ymin + ymax), 0.5 * (zmin + zmax)]
    return focal, half * (1.0 + margin)


def fill_fraction(bounds, view_size, focal_point, parallel_scale):
    """(width, height) fractions of the view that ``bounds`` covers under a parallel camera at
    ``focal_point`` with ``parallel_scale`` (what fit_camera sets; for the tests)."""
    aspect = float(view_size[0]) / float(view_size[1])
    shown_h = 2.0 * parallel_scale
    return ((bounds[1] - bounds[0]) / (shown_h * aspect), (bounds[3] - bounds[2]) / shown_h)


def gauge_order(gauges):
    """The gauges (name, type, x, y or None) sorted by where they stand: by x, then by y (an
    elevation gauge, y None, before the probes at its x), then by name -- so x2 comes before
    x10, whatever the names say."""
    return sorted(gauges, key=lambda g: (g[2], float("-inf") if g[3] is None else g[3], g[0]))


def _kind_range(reader, lo, hi):
    from paraview.simple import Threshold

    part = Threshold(Input=reader)
    part.Scalars = ["POINTS", "kind"]
    part.LowerThreshold = lo
    part.UpperThreshold = hi
    return part


def _gauges(case):
    """(name, type, x, y or None) of every [gauges.<name>] table of the resolved case that
    has a position (a surge front has none), in the order they stand (gauge_order)."""
    out = []
    for name, table in case.get("gauges", {}).items():
        if "x_m" not in table:
            continue
        y = table.get("y_m")
        out.append((name, table["type"], float(table["x_m"]), None if y is None else float(y)))
    return gauge_order(out)


def build(opts):
    from paraview import servermanager
    from paraview.simple import (ColorBy, CreateView, GetActiveViewOrCreate,
                                 GetAnimationScene, GetColorTransferFunction, Line, PVDReader,
                                 Render, SetActiveView, Show, Sphere, Text)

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
    if opts.screenshot is None:   # in the GUI: the animation controls follow the frames
        scene = GetAnimationScene()
        scene.UpdateAnimationUsingDataTimeSteps()
        scene.AnimationTime = t
    Render(view)
    # the camera: parallel, down -z, fitted to the fluid (its particles' discs included)
    fluid.UpdatePipeline(t)
    fb = list(fluid.GetDataInformation().GetBounds())
    if fb[0] > fb[1]:    # no fluid in this frame: fit everything shown
        fb = list(reader.GetDataInformation().GetBounds())
    pad = 0.5 * dx
    box = [fb[0] - pad, fb[1] + pad, fb[2] - pad, fb[3] + pad, fb[4], fb[5]]
    size = [int(n) for n in view.ViewSize]   # in the GUI the window's own, not --size
    if min(size) <= 0:
        size = list(opts.size)
    focal, scale = fit_camera(box, size)
    # after the first render, which reset the camera to the whole scene: keep its distance
    # (and so a clipping range that holds everything), look at the fluid's centre
    distance = max(abs(float(view.CameraPosition[2]) - focal[2]), 1.0)
    view.CameraParallelProjection = 1
    view.CameraFocalPoint = focal
    view.CameraPosition = [focal[0], focal[1], focal[2] + distance]
    view.CameraViewUp = [0.0, 1.0, 0.0]
    view.CameraParallelScale = scale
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
        "camera": {"parallel_projection": int(view.CameraParallelProjection),
                   "focal_point": [float(c) for c in view.CameraFocalPoint],
                   "parallel_scale": float(view.CameraParallelScale),
                   "fluid_box": box, "view_size": size,
                   "on_screen": _on_screen(view, box, size)},
    }


def _on_screen(view, box, size):
    """(width, height) fractions of the view that ``box`` covers, as the renderer projects its
    corners to pixels (a check on the camera, from ParaView's side)."""
    ren = view.GetRenderer()
    xs, ys = [], []
    for x in box[0:2]:
        for y in box[2:4]:
            ren.SetWorldPoint(x, y, 0.5 * (box[4] + box[5]), 1.0)
            ren.WorldToDisplay()
            px, py = ren.GetDisplayPoint()[:2]
            xs.append(px)
            ys.append(py)
    return [(max(xs) - min(xs)) / size[0], (max(ys) - min(ys)) / size[1]]


def main(argv):
    opts = _options(argv)
    view, report = build(opts)
    if opts.screenshot:
        from paraview.simple import SaveScreenshot
        SaveScreenshot(opts.screenshot, view, ImageResolution=list(opts.size))
    if opts.report:
        with open(opts.report, "w") as f:
            json.dump(report, f, indent=1)


if __name__ != "sphframe.paraview_scene":   # run as a script, not imported
    main(sys.argv[1:])
