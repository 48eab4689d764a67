"""A run that blows up stops with time, step and cause (exit 1) and keeps what it wrote."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np
import pytest

import sphframe
from sphframe import FLUID, Operator

ROOT = Path(__file__).resolve().parents[1]
STEPS = ["body_force", "viscosity", "move_intermediate", "continuity", "pressure_explicit",
         "pressure_correction", "poison", "xsph", "move_final"]


class Poison(Operator):
    """Test step: puts NaN into one fluid velocity at step ``at_step`` (counted from 1)."""

    params = {"at_step": sphframe.Param(7, "step that goes bad", int, ge=1)}
    reads = ("velocity",)
    writes = ("velocity",)

    def setup(self, p):
        self.calls = 0

    def __call__(self, p, nbrs, dt):
        self.calls += 1
        if self.calls == self.p["at_step"]:
            p.velocity[p.ranges[FLUID][0] + 3, 0] = math.nan
        return p


class PoisonPlugin:
    @sphframe.hookimpl
    def sphframe_register_operators(self, registry):
        registry.add("poison", Poison)


def test_nan_stops_the_run_and_keeps_frames_and_the_last_good_state(tmp_path):
    out = tmp_path / "r"
    with pytest.raises(sphframe.RunAborted) as info:
        sphframe.run("still_tank_paper", plugins=[PoisonPlugin()], dx=0.05, dt=1e-3, out=str(out),
                     scheme__steps=STEPS, output__interval_s=0.002, output__progress=False)
    e = info.value
    assert e.step == 7 and e.time_s == pytest.approx(0.007)
    assert "NaN" in e.cause and "t = 0.007" in str(e)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "aborted" and summary["steps"] == 7
    assert summary["failed_at_s"] == pytest.approx(0.007)
    assert summary["t_end_s"] == pytest.approx(0.006)  # the last good state
    # frames at t = 0, 0.002, 0.004, 0.006 were kept, under their own times
    frames = [(float(d.get("timestep")), d.get("file"))
              for d in ET.parse(out / "particles.pvd").getroot().iter("DataSet")]
    assert [f for _, f in frames] == [f"frames/particles_{k:05d}.vtu" for k in range(4)]
    # the last good state (after step 6) is its own time series, at its own time, marked
    last_pvd = [(float(d.get("timestep")), d.get("file"))
                for d in ET.parse(out / "particles_last_good.pvd").getroot().iter("DataSet")]
    assert last_pvd == [(pytest.approx(0.006), "frames/particles_last_good.vtu")]
    last = meshio.read(out / "frames" / "particles_last_good.vtu")
    assert (last.point_data["last_good"] == 1).all()
    # every field is the state before the bad step, NaN-free (the roll-back restores them all)
    for name, values in last.point_data.items():
        assert np.isfinite(values).all(), name
    assert not list((out / "frames").glob("*.tmp")), "a temporary file was left behind"


def test_cli_reports_particles_escaping_with_exit_1(tmp_path):
    # gravity pointing up at 1000 g throws the water out of the open tank within a few steps
    env = dict(os.environ)
    r = subprocess.run([sys.executable, "-m", "sphframe.cli", "run", "still_tank_paper", "--dx", "0.05",
                        "--dt", "1e-3", "--tf", "0.5", "--out", str(tmp_path / "r"),
                        "--set", "physics.gravity_m_s2=[0.0, 9810.0]"],
                       capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert "left the domain" in r.stderr and "step" in r.stderr and "t = " in r.stderr
    assert (tmp_path / "r" / "frames" / "particles_last_good.vtu").is_file()


def test_last_good_state_matches_particle_ids_when_particles_were_reordered(tmp_path):
    # Fluid particles are re-sorted by cell during the run; the state restored after a blow-up
    # must be in the same order as the ids written with it.
    out = tmp_path / "r"
    with pytest.raises(sphframe.RunAborted):
        sphframe.run("still_tank_paper", plugins=[PoisonPlugin()], dx=0.05, dt=1e-3, out=str(out),
                     scheme__steps=STEPS, steps__poison={"at_step": 7},
                     particles__reorder_every=1, particles__skin_over_dx=1e-6,
                     output__interval_s=1e-3, output__progress=False)
    regular = meshio.read(out / "frames" / "particles_00006.vtu")   # t = 0.006 s
    last = meshio.read(out / "frames" / "particles_last_good.vtu")  # also t = 0.006 s
    a = regular.points[np.argsort(regular.point_data["id"])]
    b = last.points[np.argsort(last.point_data["id"])]
    np.testing.assert_array_equal(a, b)


class Launch:
    """Test plugin: after step 1, lifts the highest fluid particle 0.2 m clear of the surface and
    throws it straight up at ``speed`` [m/s]; records its height every step."""

    def __init__(self, speed):
        self.speed, self.i, self.y = speed, None, []

    @sphframe.hookimpl
    def sphframe_step_end(self, sim):
        p = sim.particles
        if sim.step == 1:
            self.id = int(p["id"][np.argmax(p.position[: p.n_fluid, 1])])
        i = int(np.flatnonzero(p["id"] == self.id)[0])   # fluid is re-sorted during the run
        if sim.step == 1:
            p.position[i, 1] += 0.2
            p.velocity[i] = (0.0, self.speed)
        self.y.append(p.position[i, 1])


def test_a_splash_over_an_open_tank_is_not_an_escape(tmp_path):
    # still_tank: water 0.5 m deep in a 0.8 m tall tank without a lid, domain margin 0.5 m. A
    # droplet launched from 0.675 m up to an apex of 0.675 + v^2 / 2g = 1.71 m passes the old bound
    # 0.8 + 0.5 m (the run used to stop there), flies for 2 v / g = 0.93 s and falls back in.
    launch = Launch(speed=4.5)
    res = sphframe.run("still_tank", plugins=[launch], dx=0.05, tf=1.2, out=str(tmp_path / "r"),
                       output__writers=[], output__progress=False)
    assert res.summary["status"] == "completed"
    y = np.array(launch.y)
    assert y.max() > 0.8 + 0.5 + 0.3                      # well past the old bound
    assert y.max() == pytest.approx(y[0] + 4.5 ** 2 / (2 * 9.81), abs=0.005)  # ballistic apex
    assert y[-1] < 0.55 and res.summary["fluid_outside_walls"] == 0          # back in the water
