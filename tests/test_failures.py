"""Every failure a clear message: plugin errors named, parameters checked at load, a full disk,
the end time met, spacings that fit, meaningful h/dx, --version and `sphframe plugins NAME`."""

from __future__ import annotations

import errno
import json
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

import sphframe
from sphframe import api, cli
from sphframe.plugins import Plugins

from helpers_plugins import registering

QUICK = dict(dx=0.05, tf=0.02, output__progress=False, output__interval_s=0.005)


class Exploding(sphframe.RheologyLaw):
    """Newtonian until its 4th call, then raises."""

    params = {"mu_Pa_s": sphframe.Param(1e-3, "viscosity", gt=0.0)}
    calls = 0

    def viscosity(self, gamma_dot, out):
        Exploding.calls += 1
        if Exploding.calls == 4:
            raise ZeroDivisionError("shear rate out of the law's range")
        out[:] = self.p["mu_Pa_s"]

    def max_viscosity(self):
        return self.p["mu_Pa_s"]


class BadSetup(sphframe.Operator):
    """A step whose set-up raises."""

    def setup(self, p):
        raise RuntimeError("cannot allocate the thing")

    def __call__(self, p, nbrs, dt):
        return p


class TestPlugins:
    @sphframe.hookimpl
    def sphframe_register_rheology(self, registry):
        registry.add("exploding", Exploding)

    @sphframe.hookimpl
    def sphframe_register_operators(self, registry):
        registry.add("bad_setup", BadSetup)


class HookRaises:
    @sphframe.hookimpl
    def sphframe_step_end(self, sim):
        if sim.step == 3:
            raise KeyError("gauge 7")


def _with_plugins(monkeypatch, *extra):
    """Make the command line load ``extra`` besides the installed plugins."""
    monkeypatch.setattr(api, "Plugins", lambda extra_=(), entry_points=True, **kw:
                        Plugins(extra=extra, entry_points=entry_points))


def test_an_exception_in_a_rheology_law_mid_run_names_the_law_exit_1(tmp_path, monkeypatch,
                                                                      capsys):
    Exploding.calls = 0
    _with_plugins(monkeypatch, TestPlugins())
    out = tmp_path / "r"
    rc = cli.main(["run", "dam_break", "--dx", "0.05", "--tf", "0.02", "--out", str(out),
                   "--set", 'rheology.law="exploding"', "--set", "output.progress=false",
                   "--set", "output.interval_s=0.005"])
    err = capsys.readouterr().err
    assert rc == 1, err
    # the start and the error (and, on a cold numba cache, the two compile lines)
    lines = [s for s in err.strip().splitlines() if not s.startswith("sphframe: compil")]
    assert "Traceback" not in err and len(lines) == 2, err
    assert "rheology law 'exploding' (in step 'viscosity')" in err
    assert "ZeroDivisionError: shear rate out of the law's range" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "rheology law 'exploding'" in summary["cause"]
    assert summary["failed_step"] == 3      # its 4th call: frame 0's, then steps 1 to 3
    last = meshio.read(out / "frames" / "particles_last_good.vtu")
    assert all(np.isfinite(v).all() for v in last.point_data.values())
    assert (out / "run.log").read_text().splitlines()[-1].startswith("# failed")


def test_an_exception_at_set_up_names_the_step_exit_1_with_a_summary(tmp_path, monkeypatch,
                                                                      capsys):
    _with_plugins(monkeypatch, TestPlugins())
    out = tmp_path / "r"
    steps = ("viscosity body_force move_intermediate pressure_projection pressure_correction "
             "xsph move_final shifting bad_setup").split()
    rc = cli.main(["run", "dam_break", "--dx", "0.05", "--out", str(out),
                   "--set", f"scheme.steps={json.dumps(steps)}"])
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err, err
    assert "step 'bad_setup' (setup) failed: RuntimeError: cannot allocate the thing" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "bad_setup" in summary["cause"]


def test_an_exception_in_a_hook_names_the_plugin(tmp_path):
    with pytest.raises(sphframe.PluginFailed) as info:
        sphframe.run("dam_break", plugins=[HookRaises()], out=str(tmp_path / "r"), **QUICK)
    assert "hook sphframe_step_end of plugin" in str(info.value)
    assert "KeyError: 'gauge 7'" in str(info.value)
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["steps"] == 3


def test_a_full_disk_is_a_clear_error_and_keeps_the_frames_written(tmp_path, monkeypatch):
    real, calls = meshio.write, []

    def write(path, *a, **kw):
        calls.append(path)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, *a, **kw)

    monkeypatch.setattr(meshio, "write", write)
    out = tmp_path / "r"
    with pytest.raises(sphframe.PluginFailed) as info:
        sphframe.run("dam_break", out=str(out), **QUICK)
    assert "No space left on device" in str(info.value)
    assert "writer 'vtu'" in str(info.value)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "No space left" in summary["cause"]
    kept = sorted(p.name for p in (out / "frames").iterdir())
    assert kept == ["particles_00000.vtu", "particles_00001.vtu"]   # no temporary left
    for name in kept:
        assert meshio.read(out / "frames" / name).points.shape[0] > 0


def test_an_unknown_excluded_field_is_refused_at_load(tmp_path, capsys):
    out = tmp_path / "r"
    rc = cli.main(["run", "dam_break", "--dx", "0.05", "--out", str(out),
                   "--set", 'writers.vtu.exclude=["foo"]'])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "writers.vtu.exclude" in err and "'foo'" in err and "density" in err
    assert not (out / "frames").exists()


def test_the_end_time_is_met_exactly_with_a_step_longer_than_the_run(tmp_path):
    res = sphframe.run("dam_break", dx=0.05, dt=1.0, tf=0.5, out=str(tmp_path / "r"),
                       output__progress=False, output__interval_s=0.25)
    assert res.summary["t_end_s"] == 0.5
    times = [float(d.get("timestep")) for d in
             ET.parse(tmp_path / "r" / "particles.pvd").getroot().iter("DataSet")]
    assert times == [0.0, 0.25, 0.5]


def test_a_spacing_that_does_not_fit_a_block_is_refused_with_ones_that_do(capsys, tmp_path):
    rc = cli.main(["check", "dam_break", "--dx", "0.07"])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "does not fit fluid.blocks[0]" in err and "17.14 particles" in err
    assert "0.0666667, 0.075" in err
    # every spacing the hint offers is accepted as it is printed
    offered = err.split("fit every block: ")[1].split(" (")[0].rstrip().split(", ")
    assert len(offered) == 4
    for text in offered:
        assert cli.main(["check", "dam_break", "--dx", text]) == 0, text
    # a spacing that fits gives the block's exact mass, rho0 x area
    sim = sphframe.prepare("dam_break", {"dx": 0.075})
    assert sim.particles.mass[: sim.particles.n_fluid].sum() == pytest.approx(720.0, rel=1e-12)


def test_an_h_over_dx_without_neighbours_is_refused(capsys):
    rc = cli.main(["check", "dam_break", "--set", "particles.h_over_dx=0.1"])
    err = capsys.readouterr().err
    assert rc == 2 and "particles.h_over_dx" in err and "must be > 0.707" in err


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"sphframe {sphframe.__version__}"


def test_plugins_name_lists_parameters_from_their_declarations(capsys):
    assert cli.main(["plugins", "tank"]) == 0
    out = capsys.readouterr().out
    from sphframe_walls.tank import Tank
    for key, p in Tank.params.items():
        assert key in out and p.describe() in out and p.doc in out
    assert cli.main(["plugins", "tnak"]) == 2
    assert "did you mean 'tank'" in capsys.readouterr().err


class BrokenWriter(sphframe.Writer):
    """Raises on its third frame."""

    def write(self, p, t, step, label=None):
        self.frames = getattr(self, "frames", 0) + 1
        if self.frames == 3:
            raise IndexError("frame buffer")


def test_an_exception_in_a_writer_names_it_and_writes_the_summary(tmp_path):
    with pytest.raises(sphframe.PluginFailed) as info:
        sphframe.run("dam_break", plugins=[registering("writers", "broken", BrokenWriter)],
                     out=str(tmp_path / "r"), output__writers=["broken"], **QUICK)
    assert "writer 'broken'" in str(info.value) and "IndexError: frame buffer" in str(info.value)
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["status"] == "failed" and "writer 'broken'" in summary["cause"]


def test_resuming_from_a_checkpoint_of_another_case_is_refused(tmp_path):
    out = tmp_path / "r"
    sphframe.run("dam_break", out=str(out), **QUICK)
    summary = json.loads((out / "summary.json").read_text())
    summary["status"] = "interrupted"            # as if stopped, then the case was edited
    (out / "summary.json").write_text(json.dumps(summary))
    case = out / "case.toml"
    case.write_text(case.read_text().replace("dx_m = 0.05", "dx_m = 0.04"))
    with pytest.raises(sphframe.CaseError) as info:
        sphframe.resume(out)
    assert "does not match this case" in str(info.value) and "field 'position'" in str(info.value)
