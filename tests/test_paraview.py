"""The real client: ParaView 5.11 (Debian's paraview and python3-paraview, pvpython under
xvfb-run) opens every kind of run folder: straight (301 frames), interrupted, resumed, blown up
(the last good frame in its own series, marked), overwritten.

CI installs ParaView (.ci/run). Without pvpython this test fails and says how to install it.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import matplotlib.image
import meshio
import numpy as np
import pytest

import sphframe

pytestmark = pytest.mark.validation  # long runs: left out by -m "not validation"

ROOT = Path(__file__).resolve().parents[1]
QUICK = dict(dx=0.05, output__progress=False)


class StopAt:
    """Sends this process SIGINT after step ``step``, as Ctrl-C would."""

    def __init__(self, step):
        self.step = step

    @sphframe.hookimpl
    def sphframe_step_end(self, sim):
        if sim.step == self.step:
            os.kill(os.getpid(), signal.SIGINT)


def _pvd(path: Path) -> list[tuple[float, str]]:
    return [(float(d.get("timestep")), d.get("file"))
            for d in ET.parse(path).getroot().iter("DataSet")]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("paraview")
    made = {}
    made["straight"] = sphframe.run("dam_break", out=str(base / "straight"), tf=1.5,
                                    output__interval_s=0.005, **QUICK).out_dir
    for name in ("interrupted", "resumed"):
        with pytest.raises(sphframe.RunInterrupted):
            sphframe.run("dam_break", plugins=[StopAt(60)], out=str(base / name), tf=0.3,
                         output__interval_s=0.02, **QUICK)
        made[name] = base / name
    sphframe.resume(made["resumed"])
    with pytest.raises(sphframe.RunAborted):
        sphframe.run("still_tank", out=str(base / "blown_up"), output__interval_s=0.05,
                     physics__gravity_m_s2=[0.0, 98.1], **QUICK)
    made["blown_up"] = base / "blown_up"
    sphframe.run("dam_break", out=str(base / "overwritten"), tf=0.2, output__interval_s=0.01,
                 **QUICK)
    made["overwritten"] = sphframe.run("dam_break", out=str(base / "overwritten"), tf=0.1,
                                       output__interval_s=0.02, overwrite=True, **QUICK).out_dir
    return made


def test_paraview_opens_every_kind_of_run_folder(runs, tmp_path):
    pvpython, xvfb = shutil.which("pvpython"), shutil.which("xvfb-run")
    assert pvpython and xvfb, ("ParaView is not installed: apt-get install paraview "
                               "python3-paraview xvfb xauth (what .ci/run does)")
    out = tmp_path / "paraview.json"
    r = subprocess.run([xvfb, "-a", pvpython, str(ROOT / "tests" / "paraview" / "check_runs.py"),
                        str(out)] + [str(p) for p in runs.values()],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    seen = json.loads(out.read_text())
    for kind, run in runs.items():
        got = seen[str(run)]
        entries = _pvd(run / "particles.pvd")
        assert got["series"]["times"] == pytest.approx([t for t, _ in entries], abs=1e-9), kind
        last = meshio.read(run / entries[-1][1])
        assert got["series"]["arrays"] == sorted(last.point_data), kind
        assert got["series"]["points"] == len(last.points), kind
        assert got["series"]["fluid"] == int((last.point_data["kind"] == 0).sum()) > 0, kind
        image = matplotlib.image.imread(run / "paraview.png")
        assert image.shape[:2] == (320, 480) and image[..., :3].std() > 0.02, kind
        assert ("last_good" in got) == (kind == "blown_up"), kind
    assert len(seen[str(runs["straight"])]["series"]["times"]) == 301
    good = seen[str(runs["blown_up"])]["last_good"]
    summary = json.loads((runs["blown_up"] / "summary.json").read_text())
    assert good["times"] == pytest.approx([summary["t_end_s"]])
    assert "last_good" in good["arrays"]
    # the interrupted run ends on its stop frame; the resumed one ends at its end time
    stopped = json.loads((runs["interrupted"] / "summary.json").read_text())["t_end_s"]
    assert seen[str(runs["interrupted"])]["series"]["times"][-1] == pytest.approx(stopped)
    assert seen[str(runs["resumed"])]["series"]["times"][-1] == pytest.approx(0.3)
    assert seen[str(runs["overwritten"])]["series"]["times"] == pytest.approx(
        [0.0, 0.02, 0.04, 0.06, 0.08, 0.1])
    assert np.isfinite(stopped)


def test_sphframe_paraview_writes_a_script_that_opens_the_run_styled(tmp_path, capsys):
    from sphframe import cli

    run = sphframe.run("dam_break", out=str(tmp_path / "run"), tf=0.1,
                       gauges__front={"type": "elevation", "x_m": 1.5}, **QUICK).out_dir
    assert cli.main(["paraview", str(run)]) == 0
    script = run / "paraview_scene.py"
    assert str(script) in capsys.readouterr().out
    pvpython, xvfb = shutil.which("pvpython"), shutil.which("xvfb-run")
    assert pvpython and xvfb, "ParaView is not installed (see the module docstring)"
    png, report = tmp_path / "scene.png", tmp_path / "scene.json"
    # run from the repository: the script finds its run folder by its own location
    r = subprocess.run([xvfb, "-a", pvpython, str(script), "--screenshot", str(png),
                        "--size", "480", "320", "--report", str(report)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    got = json.loads(report.read_text())
    last = meshio.read(run / _pvd(run / "particles.pvd")[-1][1])
    kind = last.point_data["kind"]
    assert got["time"] == pytest.approx(0.1)
    assert got["fluid"] == {"representation": "Point Gaussian", "colored_by": "pressure",
                            "points": int((kind == 0).sum())}
    assert got["walls"]["representation"] == "Point Gaussian"
    assert got["walls"]["colored_by"] is None and got["walls"]["color"] == [0.6, 0.6, 0.6]
    assert got["walls"]["points"] == int((kind != 0).sum())
    marks = {g["name"]: g for g in got["gauges"]}
    assert sorted(marks) == ["buchner", "front", "wall_floor"]
    assert marks["front"]["x_m"] == 1.5 and marks["front"]["y_m"] is None
    assert (marks["buchner"]["x_m"], marks["buchner"]["y_m"]) == (3.22, 0.12)
    image = matplotlib.image.imread(png)[..., :3]
    assert image.shape[:2] == (320, 480) and image.std() > 0.02
    red = (image[..., 0] > 0.7) & (image[..., 1] < 0.3) & (image[..., 2] < 0.3)
    assert red.sum() > 20      # the gauge marks are drawn


def test_sphframe_paraview_refuses_a_folder_without_frames(tmp_path, capsys):
    from sphframe import cli

    run = sphframe.run("still_tank", out=str(tmp_path / "run"), tf=0.01,
                       output__writers=[], **QUICK).out_dir
    assert cli.main(["paraview", str(run)]) == 2
    assert "no frames" in capsys.readouterr().err
    assert cli.main(["paraview", str(tmp_path / "nothing")]) == 2
