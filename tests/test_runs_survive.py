"""Runs that survive: checkpoints, kill-and-resume bit for bit, graceful stop, protected output.

The runs are the dam break at dx = 0.04 m to 0.3 s (958 particles, 110 steps), run through the
command line in subprocesses, as a user runs them.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

pytestmark = pytest.mark.validation  # long runs: left out by -m "not validation"

ROOT = Path(__file__).resolve().parents[1]
CASE = ["dam_break", "--dx", "0.04", "--tf", "0.3", "--threads", "2",
        "--set", "checkpoint.interval_s=0.02", "--set", "output.interval_s=0.02",
        "--set", "output.log_every=1", "--set", "output.progress=false",
        # gauges: a surface gauge in the surge's way and a probe on the far wall, synced to
        # disk every 5 samples
        "--set", "gauges.surge.type=elevation", "--set", "gauges.surge.x_m=1.5",
        "--set", "gauges.wall.type=pressure_probe", "--set", "gauges.wall.x_m=3.2",
        "--set", "gauges.wall.y_m=0.12", "--set", "output.gauge_flush_every=5"]
SAME = ("steps", "t_end_s", "frames", "wall_corrections", "vmax_m_s", "energy", "solver",
        "boundaries", "neighbour_builds", "dt_min_s", "dt_max_s")


def sphframe(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "sphframe.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600,
                          env={**os.environ, "PYTHONPATH": f"{ROOT}:{ROOT / 'plugins'}"})


def start(*args):
    return subprocess.Popen([sys.executable, "-m", "sphframe.cli", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_step(proc, log: Path, step: int):
    """Wait until run.log reports ``step`` (one line a step) or the process ends."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < 300 and proc.poll() is None:
        if log.is_file() and len(log.read_text().splitlines()) >= step + 2:
            return
        time.sleep(0.02)
    raise AssertionError(f"the run ended or hung before step {step}: {proc.poll()}")


def frames(run: Path) -> list:
    return [(d.get("timestep"), d.get("file"))
            for d in ET.parse(run / "particles.pvd").getroot().iter("DataSet")]


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """The reference: the same run, uninterrupted."""
    out = tmp_path_factory.mktemp("straight") / "run"
    r = sphframe("run", *CASE, "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


def assert_same_run(a: Path, b: Path):
    """Bit for bit: run.log, the frame index, every frame file and the physics of the
    summary."""
    assert (a / "run.log").read_bytes() == (b / "run.log").read_bytes()
    assert frames(a) == frames(b)
    for _, f in frames(a):
        assert (a / f).read_bytes() == (b / f).read_bytes(), f
    sa, sb = (json.loads((r / "summary.json").read_text()) for r in (a, b))
    assert sb["status"] == "completed"
    with xr.open_dataset(a / "gauges.nc") as ga, xr.open_dataset(b / "gauges.nc") as gb:
        assert len(ga.time) == 31    # 0 .. 0.3 s every 0.01 s
        for name in ("time", "eta", "pressure"):
            assert np.array_equal(ga[name].values, gb[name].values, equal_nan=True), name
    assert {k: sa[k] for k in SAME} == {k: sb[k] for k in SAME}


def test_sigkill_at_a_random_step_then_resume_is_bitwise_the_straight_run(straight, tmp_path):
    seed = random.randrange(10 ** 6)
    step = random.Random(seed).randrange(5, 90)   # of 110: margin to kill it before its end
    out = tmp_path / "run"
    proc = start("run", *CASE, "--out", str(out))
    wait_for_step(proc, out / "run.log", step)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, f"seed {seed}: the run had ended"
    # what the killed run synced is readable: uniform times from 0, in steps of 0.01 s
    with xr.open_dataset(out / "gauges.nc") as g:
        t = g.time.values
        assert len(t) >= 1 and t[0] == 0.0
        assert np.allclose(np.diff(t), 0.01)
        assert g.eta.attrs["units"] == "m" and g.pressure.attrs["units"] == "Pa"
    r = sphframe("run", "--resume", str(out))
    assert r.returncode == 0, f"seed {seed}, killed at step {step}: {r.stderr}"
    assert_same_run(straight, out)
    assert json.loads((out / "summary.json").read_text())["sessions"] == 2


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_stops_after_the_step_with_frame_checkpoint_and_summary(straight, tmp_path,
                                                                       sig, code):
    out = tmp_path / "run"
    proc = start("run", *CASE, "--out", str(out))
    wait_for_step(proc, out / "run.log", 40)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert "Traceback" not in err
    assert f"sphframe run --resume {out}" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    stopped = summary["t_end_s"]
    assert 0 < stopped < 0.3
    assert (out / "run.log").read_text().splitlines()[-1].startswith("# interrupted")
    # a frame at the time it stopped, and a checkpoint of that state
    assert float(frames(out)[-1][0]) == pytest.approx(stopped, abs=1e-9)
    assert list((out / "checkpoints").glob(f"checkpoint_{summary['steps']:09d}.npz"))
    r = sphframe("run", "--resume", str(out))
    assert r.returncode == 0, r.stderr
    # the same run as the straight one, plus the frame at the time it stopped
    a = json.loads((straight / "summary.json").read_text())
    b = json.loads((out / "summary.json").read_text())
    assert b["status"] == "completed" and b["sessions"] == 2
    assert (a["steps"], a["t_end_s"], a["vmax_m_s"]) == (b["steps"], b["t_end_s"], b["vmax_m_s"])
    assert (straight / "run.log").read_bytes() == (out / "run.log").read_bytes()
    times = [float(t) for t, _ in frames(straight)]
    extra = [] if min(abs(t - stopped) for t in times) < 1e-9 else [stopped]
    assert [float(t) for t, _ in frames(out)] == pytest.approx(sorted(times + extra), abs=1e-9)
    assert ((straight / frames(straight)[-1][1]).read_bytes()
            == (out / frames(out)[-1][1]).read_bytes())


def test_resume_refuses_a_completed_run_and_a_foreign_folder(straight, tmp_path):
    r = sphframe("run", "--resume", str(straight))
    assert r.returncode == 2 and "nothing to resume" in r.stderr, r.stderr
    (tmp_path / "mine").mkdir()
    r = sphframe("run", "--resume", str(tmp_path / "mine"))
    assert r.returncode == 2 and "not a folder written by `sphframe run`" in r.stderr
    assert "Traceback" not in r.stderr


def test_checkpoints_keep_the_newest_k(straight):
    kept = sorted(p.name for p in (straight / "checkpoints").glob("*.npz"))
    assert len(kept) == 2                    # checkpoint.keep's default
    assert kept[-1] == "checkpoint_000000110.npz"   # the one written at the end


# ---------------------------------------------------------------------- protected output
QUICK = ["dam_break", "--dx", "0.05", "--tf", "0.01", "--set", "output.progress=false"]


def test_a_folder_holding_a_run_is_refused_unless_overwrite(tmp_path):
    out = tmp_path / "r"
    assert sphframe("run", *QUICK, "--set", "output.interval_s=0.002",
                    "--out", str(out)).returncode == 0
    assert len(list((out / "frames").glob("*.vtu"))) == 6
    r = sphframe("run", *QUICK, "--out", str(out))
    assert r.returncode == 2, r.stderr
    assert "holds an earlier run" in r.stderr and "--overwrite" in r.stderr
    assert len(list((out / "frames").glob("*.vtu"))) == 6     # untouched
    r = sphframe("run", *QUICK, "--out", str(out), "--overwrite")
    assert r.returncode == 0, r.stderr
    # the older run's frames are gone: the folder holds one run
    assert len(list((out / "frames").glob("*.vtu"))) == len(frames(out)) == 2


def test_overwrite_never_clears_a_folder_sphframe_did_not_write(tmp_path):
    (tmp_path / "thesis.tex").write_text("years of work")
    r = sphframe("run", *QUICK, "--out", str(tmp_path), "--overwrite")
    assert r.returncode == 2 and "not written by sphframe" in r.stderr, r.stderr
    assert (tmp_path / "thesis.tex").read_text() == "years of work"


def test_a_case_name_cannot_leave_the_results_folder(tmp_path):
    case = tmp_path / "c.toml"
    text = (ROOT / "cases" / "dam_break.toml").read_text()
    case.write_text(text.replace('name = "dam_break"', 'name = "../../../escaped"'))
    assert 'name = "../../../escaped"' in case.read_text()
    r = sphframe("run", str(case), "--dx", "0.05", "--tf", "0.01", cwd=tmp_path)
    assert r.returncode == 2 and "case.name" in r.stderr and "one plain folder name" in r.stderr
    assert not list(tmp_path.parents[2].glob("escaped"))


def test_files_get_the_mode_of_the_umask(tmp_path):
    out = tmp_path / "r"
    r = subprocess.run(["bash", "-c", f"umask 002 && {sys.executable} -m sphframe.cli run "
                        + " ".join(QUICK) + f" --out {out}"], capture_output=True, text=True,
                       cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    files = [p for p in out.rglob("*") if p.is_file()]
    assert len(files) >= 7
    modes = {p.relative_to(out).as_posix(): oct(p.stat().st_mode & 0o777) for p in files}
    assert set(modes.values()) == {oct(0o664)}, modes
