"""Open sphframe run folders in ParaView as a user would (run with pvpython under xvfb-run).

    xvfb-run -a pvpython tests/paraview/check_runs.py OUT.json RUN_DIR [RUN_DIR ...]

For each run folder: read particles.pvd with ParaView's PVD reader, and where the run stopped
on an error particles_last_good.pvd; list the time steps and the point arrays of the last
frame; count the fluid particles through a Threshold on ``kind``; render the last frame as
Point Gaussians coloured by pressure into RUN_DIR/paraview.png. Writes what it found to
OUT.json for the test to compare with what sphframe wrote.
"""

import json
import os
import sys

from paraview import servermanager
from paraview.simple import (ColorBy, CreateView, Delete, GetActiveViewOrCreate, PVDReader,
                             ResetSession, SaveScreenshot, Show, Threshold)


def arrays(data):
    pd = data.GetPointData()
    return sorted(pd.GetArrayName(i) for i in range(pd.GetNumberOfArrays()))


def read(pvd):
    reader = PVDReader(FileName=pvd)
    reader.UpdatePipelineInformation()
    times = list(reader.TimestepValues) if reader.TimestepValues else [0.0]
    reader.UpdatePipeline(times[-1])
    data = servermanager.Fetch(reader)
    fluid = Threshold(Input=reader)
    fluid.Scalars = ["POINTS", "kind"]
    fluid.LowerThreshold = 0
    fluid.UpperThreshold = 0
    fluid.UpdatePipeline(times[-1])
    n_fluid = servermanager.Fetch(fluid).GetNumberOfPoints()
    return reader, {"times": times, "points": data.GetNumberOfPoints(), "arrays": arrays(data),
                    "fluid": n_fluid}


def main(out, runs):
    found = {}
    for run in runs:
        entry = {}
        reader, entry["series"] = read(os.path.join(run, "particles.pvd"))
        view = CreateView("RenderView")
        view.ViewSize = [480, 320]
        view.ViewTime = entry["series"]["times"][-1]
        shown = Show(reader, view)
        shown.SetRepresentationType("Point Gaussian")
        ColorBy(shown, ("POINTS", "pressure"))
        view.ResetCamera()
        png = os.path.join(run, "paraview.png")
        SaveScreenshot(png, view, ImageResolution=[480, 320])
        entry["png_bytes"] = os.path.getsize(png)
        last = os.path.join(run, "particles_last_good.pvd")
        if os.path.exists(last):
            _, entry["last_good"] = read(last)
        found[run] = entry
        ResetSession()
    with open(out, "w") as f:
        json.dump(found, f, indent=1)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
