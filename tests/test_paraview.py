"""The real client: ParaView 5.11 (Debian's paraview and python3-paraview, pvpython under
xvfb-run) opens every kind of run folder: straight (301 frames), interrupted, resumed, blown up
(the last good frame in its own series, marked), overwritten.

Without pvpython (or xvfb-run) the ParaView tests are skipped, and the skip says how to install
them; with CI=true (CI's .ci/run, which installs ParaView) they are required and fail instead.
The camera fit, the gauge order and that skip-or-fail decision are tested without ParaView.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import matplotlib.image
import meshio
import numpy as np
import pytest

import sphframe

validation = pytest.mark.validation  # long runs: left out by -m "not validation"

ROOT = Path(__file__).resolve().parents[1]
QUICK = dict(dx=0.05, output__progress=False)
SCENE = ROOT / "sphframe" / "paraview_scene.py"
APT_LINE = "sudo apt-get install paraview python3-paraview xvfb xauth"


def _virtual_screen(xvfb: str) -> list[str]:
    """xvfb-run on a display of its own: ``-a`` searches from a number this process picks, not
    from 99, where another process's xvfb-run (a second test run, CI beside a developer) may
    be starting its own server at the same moment."""
    return [xvfb, "-a", "-n", str(100 + os.getpid() % 20000)]


def paraview_requirement(environ, which):
    """What to do with the ParaView tests: ("run", (pvpython, xvfb_run)) where both are found by
    ``which`` (shutil.which's signature); else ("fail", why) where ``environ`` has CI=true (CI
    installs ParaView, so its absence there is an error), else ("skip", why). ``why`` gives the
    apt-get line that installs them."""
    found = {name: which(name) for name in ("pvpython", "xvfb-run")}
    if all(found.values()):
        return "run", (found["pvpython"], found["xvfb-run"])
    missing = ", ".join(name for name, path in found.items() if not path)
    why = f"ParaView is not installed ({missing} not found); install it with: {APT_LINE}"
    if str(environ.get("CI", "")).strip().lower() in ("true", "1", "yes"):
        return "fail", f"CI=true and {why} (what .ci/run does)"
    return "skip", why


@pytest.fixture(scope="module")
def paraview():
    """(pvpython, xvfb-run), or the test skipped (failed under CI=true) without them."""
    action, detail = paraview_requirement(os.environ, shutil.which)
    if action == "skip":
        pytest.skip(detail)
    if action == "fail":
        pytest.fail(detail, pytrace=False)
    return detail


def _scene_module():
    """sphframe/paraview_scene.py imported from its file, as the module name that keeps its
    script part from running."""
    spec = importlib.util.spec_from_file_location("sphframe.paraview_scene", SCENE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ------------------------------------------------------------------ without ParaView
def _which(*present):
    return lambda name: f"/usr/bin/{name}" if name in present else None


@pytest.mark.parametrize("environ, present, action", [
    ({"CI": "true"}, (), "fail"),
    ({"CI": "true"}, ("xvfb-run",), "fail"),
    ({"CI": "TRUE"}, ("pvpython",), "fail"),
    ({}, (), "skip"),
    ({"CI": "false"}, (), "skip"),
    ({"CI": ""}, ("pvpython",), "skip"),
    ({}, ("pvpython", "xvfb-run"), "run"),
    ({"CI": "true"}, ("pvpython", "xvfb-run"), "run"),
])
def test_paraview_tests_skip_without_paraview_unless_ci_requires_it(environ, present, action):
    got, detail = paraview_requirement(environ, _which(*present))
    assert got == action
    if action == "run":
        assert detail == ("/usr/bin/pvpython", "/usr/bin/xvfb-run")
    else:
        assert APT_LINE in detail
        for name in ("pvpython", "xvfb-run"):
            assert (name in detail.split(";")[0]) == (name not in present)
        assert ("CI=true" in detail) == (action == "fail")


def test_the_scene_script_imports_without_paraview(monkeypatch):
    monkeypatch.setitem(sys.modules, "paraview", None)   # `import paraview` raises ImportError
    monkeypatch.setitem(sys.modules, "paraview.simple", None)
    scene = _scene_module()
    assert callable(scene.fit_camera) and callable(scene.gauge_order)


def _fill(bounds, view_size, focal, scale):
    """(width, height) fractions of the view a box covers under a parallel camera: the view
    shows 2 * scale in height and 2 * scale * W / H in width, centred on the focal point."""
    w, h = view_size
    shown_h = 2.0 * scale
    shown_w = shown_h * w / h
    eps = 1e-9
    left, right = focal[0] - shown_w / 2 - eps, focal[0] + shown_w / 2 + eps
    bottom, top = focal[1] - shown_h / 2 - eps, focal[1] + shown_h / 2 + eps
    inside = left <= bounds[0] <= bounds[1] <= right and bottom <= bounds[2] <= bounds[3] <= top
    return (bounds[1] - bounds[0]) / shown_w, (bounds[3] - bounds[2]) / shown_h, inside


@pytest.mark.parametrize("bounds, view_size, limiting", [
    ((0.0, 18.0, 0.0, 0.7), (1400, 500), 0),        # regular_waves' flume: its length limits
    ((-0.32, 18.0, -0.12, 0.7, 0.0, 0.0), (1400, 500), 0),
    ((0.0, 1.2, 0.0, 0.6), (480, 320), 0),          # dam break's column, 2:1 in a 3:2 view
    ((0.0, 1.2, 0.0, 0.6), (1400, 500), 1),         # the same in a wide view: its height limits
    ((2.0, 2.5, -1.0, 1.0), (1400, 500), 1),        # a tall column
    ((0.0, 3.0, 0.0, 1.0), (300, 100), 0),          # the view's own aspect: both fill
    ((0.0, 1.0, 0.0, 1.0), (500, 1400), 0),         # a portrait view
])
def test_fit_camera_fills_the_view_with_the_fluid_whatever_its_aspect(bounds, view_size,
                                                                       limiting):
    scene = _scene_module()
    focal, scale = scene.fit_camera(bounds, view_size)
    assert focal[:2] == pytest.approx([(bounds[0] + bounds[1]) / 2, (bounds[2] + bounds[3]) / 2])
    fx, fy, inside = _fill(bounds, view_size, focal, scale)
    assert inside                                  # all of it shows
    assert (fx, fy)[limiting] >= 0.9               # and it fills the limiting dimension
    assert (fx, fy)[limiting] == pytest.approx(1 / (1 + scene.MARGIN))
    assert (fx, fy)[1 - limiting] <= (fx, fy)[limiting] + 1e-9
    assert scene.fill_fraction(bounds, view_size, focal, scale) == pytest.approx((fx, fy))


def test_fit_camera_of_a_single_point_is_a_usable_camera():
    scene = _scene_module()
    focal, scale = scene.fit_camera((1.0, 1.0, 2.0, 2.0), (400, 300))
    assert focal[:2] == [1.0, 2.0] and scale > 0


def test_gauges_are_listed_by_position_not_by_name():
    scene = _scene_module()
    gauges = {f"x{i}": {"type": "elevation", "x_m": float(i)} for i in range(1, 13)}
    gauges["bottom_6m"] = {"type": "pressure_probe", "x_m": 6.0, "y_m": 0.04}
    gauges["mid_6m"] = {"type": "pressure_probe", "x_m": 6.0, "y_m": 0.3}
    gauges["surge"] = {"type": "surge_front"}              # no position: not drawn
    names = [g[0] for g in scene._gauges({"gauges": dict(sorted(gauges.items()))})]
    assert names == ["x1", "x2", "x3", "x4", "x5", "x6", "bottom_6m", "mid_6m",
                     "x7", "x8", "x9", "x10", "x11", "x12"]
    shuffled = [("b", "p", 2.0, 0.5), ("a", "p", 2.0, 0.1), ("z", "e", 0.5, None),
                ("c", "e", 2.0, None)]
    assert [g[0] for g in scene.gauge_order(shuffled)] == ["z", "c", "a", "b"]


# ------------------------------------------------------------------ with ParaView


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
def runs(paraview, tmp_path_factory):   # no runs made where ParaView's tests are skipped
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


@validation
def test_paraview_opens_every_kind_of_run_folder(paraview, runs, tmp_path):
    pvpython, xvfb = paraview
    out = tmp_path / "paraview.json"
    r = subprocess.run([*_virtual_screen(xvfb), pvpython,
                        str(ROOT / "tests" / "paraview" / "check_runs.py"),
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


@validation
def test_sphframe_paraview_writes_a_script_that_opens_the_run_styled(paraview, tmp_path, capsys):
    from sphframe import cli

    run = sphframe.run("dam_break", out=str(tmp_path / "run"), tf=0.1,
                       gauges__front={"type": "elevation", "x_m": 1.5}, **QUICK).out_dir
    assert cli.main(["paraview", str(run)]) == 0
    script = run / "paraview_scene.py"
    assert str(script) in capsys.readouterr().out
    assert script.read_text() == SCENE.read_text()
    pvpython, xvfb = paraview
    png, report = tmp_path / "scene.png", tmp_path / "scene.json"
    # run from the repository: the script finds its run folder by its own location
    r = subprocess.run([*_virtual_screen(xvfb), pvpython, str(script), "--screenshot", str(png),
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


@validation
def test_sphframe_paraview_fits_a_long_flume_and_lists_its_gauges_in_order(paraview, tmp_path):
    # regular_waves: an 18.3 m x 0.64 m flume, 12 elevation gauges x1..x12 and a probe at 6 m;
    # ParaView's own ResetCamera showed the fluid across about 35 % of a 1400 x 500 view
    from sphframe import cli

    run = sphframe.run("regular_waves", out=str(tmp_path / "run"), tf=0.02, dx=0.08,
                       output__progress=False).out_dir
    assert cli.main(["paraview", str(run)]) == 0
    pvpython, xvfb = paraview
    png, report = tmp_path / "flume.png", tmp_path / "flume.json"
    r = subprocess.run([*_virtual_screen(xvfb), pvpython, str(run / "paraview_scene.py"), "--screenshot",
                        str(png), "--size", "1400", "500", "--report", str(report)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    got = json.loads(report.read_text())
    assert [g["name"] for g in got["gauges"]] == [f"x{i}" for i in range(1, 7)] + [
        "bottom_6m"] + [f"x{i}" for i in range(7, 13)]
    cam = got["camera"]
    assert cam["parallel_projection"] == 1
    # the fluid's box, projected by ParaView's renderer: its length fills the view's width
    fx, fy = cam["on_screen"]
    assert 0.9 <= fx <= 1.0 and fy < fx
    # and in the picture: along the middle row, from the piston to the far wall, the flume
    # (fluid and walls, not the background) spans at least 90 % of the width
    image = matplotlib.image.imread(png)[..., :3]
    assert image.shape[:2] == (500, 1400)
    background = image[5, 5]                       # the top-left corner: nothing drawn there
    row = image[250]
    drawn = np.flatnonzero(np.abs(row - background).max(axis=1) > 0.05)
    assert drawn.size and (drawn[-1] - drawn[0] + 1) / 1400 >= 0.9


@validation
def test_sphframe_paraview_refuses_a_folder_without_frames(tmp_path, capsys):
    from sphframe import cli

    run = sphframe.run("still_tank", out=str(tmp_path / "run"), tf=0.01,
                       output__writers=[], **QUICK).out_dir
    assert cli.main(["paraview", str(run)]) == 2
    assert "no frames" in capsys.readouterr().err
    assert cli.main(["paraview", str(tmp_path / "nothing")]) == 2
