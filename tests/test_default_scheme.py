"""The default scheme's machinery: named schemes, the implicit pressure solve (its log, its
failure, splashes), the adaptive time step and the quantities shared per set of positions."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sphframe
from sphframe import CaseError, Plugins, RunAborted

ROOT = Path(__file__).resolve().parents[1]
G = 9.81
# a small tank of the bundled still tank (default scheme), fast enough for many runs
SMALL = {"fluid.blocks": [{"lo_m": [0.0, 0.0], "hi_m": [0.3, 0.2]}],
         "boundaries.tank.size_m": [0.3, 0.4], "output.writers": [], "output.progress": False}


def small(tmp_path, **over):
    return {**SMALL, "output.dir": str(tmp_path / "out"), **over}


# ---------------------------------------------------------------- named schemes
def test_a_case_without_scheme_gets_the_default():
    text = (ROOT / "cases" / "dam_break.toml").read_text()
    assert "[scheme]" not in text and "[steps." not in text
    case = sphframe.prepare(str(ROOT / "cases" / "dam_break.toml")).case
    default = Plugins().schemes.get("default")
    assert case["scheme"] == {"name": "default", "steps": list(default.steps),
                              "pressure_gradient": "projection", "max_correction_gain": 3.0}
    assert case["boundaries"]["tank"]["wall_pressure"] == "static"


def test_paper_cases_name_the_paper_scheme():
    paper = Plugins().schemes.get("paper")
    for name in ("dam_break_paper", "still_tank_paper"):
        case = sphframe.prepare(name).case
        assert case["scheme"]["steps"] == list(paper.steps)
        assert case["time"]["step"] == "fixed"
        assert case["boundaries"]["tank"]["wall_pressure"] == "solved"


def test_unknown_scheme_is_a_clear_error():
    with pytest.raises(CaseError, match=r"scheme.name.*'papr'.*did you mean 'paper'"):
        sphframe.prepare("still_tank", {"scheme.name": "papr"})


def test_a_scheme_variant_changes_only_the_keys_it_names():
    base = sphframe.Scheme(steps=("a", "b"), step_params={"a": {"x": 1, "y": 2}},
                           boundary_params={"tank": {"wall": "static"}},
                           shared={"gain": 3.0, "form": "p"})
    v = base.variant("changed", step_params={"a": {"y": 3}, "b": {"z": 4}},
                     boundary_params={"tank": {"film": 5}}, shared={"form": "q"})
    assert v.shared == {"gain": 3.0, "form": "q"} and base.shared["form"] == "p"
    assert v.steps == ("a", "b") and v.description == "changed"
    assert v.step_params == {"a": {"x": 1, "y": 3}, "b": {"z": 4}}
    assert v.boundary_params == {"tank": {"wall": "static", "film": 5}}
    assert base.step_params == {"a": {"x": 1, "y": 2}}  # the base is left as it was
    assert base.boundary_params == {"tank": {"wall": "static"}}


def test_case_file_overrides_the_scheme_defaults():
    case = sphframe.prepare("still_tank", {"scheme.pressure_gradient": "corrected",
                                           "scheme.name": "paper"}).case
    assert case["scheme"]["pressure_gradient"] == "corrected"   # the paper's is 'symmetric'
    case = sphframe.prepare("still_tank", {"boundaries.tank.wall_pressure": "static",
                                           "scheme.name": "paper"}).case
    assert case["boundaries"]["tank"]["wall_pressure"] == "static"


# ---------------------------------------------------------------- the implicit solve
def test_solver_statistics_in_run_log_and_summary(tmp_path):
    res = sphframe.run("still_tank", **{k.replace(".", "__"): v
                                        for k, v in small(tmp_path, **{"time.end_s": 0.2,
                                                          "output.log_every": 1}).items()})
    out = Path(res.case["output"]["dir"])
    lines = (out / "run.log").read_text().splitlines()
    header = lines[1].lstrip("# ").split()
    assert header[:4] == ["step", "t_s", "dt_s", "dt_limit"]
    # the projection's solve, then its surface correction's (tests/test_sbp.py)
    assert header[-4:-2] == ["pressure_projection.iterations", "pressure_projection.residual"]
    rows = [ln.split() for ln in lines if not ln.startswith("#")]
    assert len(rows) == res.summary["steps"]
    rtol = res.case["steps"]["pressure_projection"]["rtol"]
    assert all(float(r[-3]) <= rtol for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    it = summary["solver"]["pressure_projection.iterations"]
    assert it["max"] == max(float(r[-4]) for r in rows)
    assert it["mean"] == pytest.approx(np.mean([float(r[-4]) for r in rows]))


def test_solve_that_does_not_converge_stops_the_run(tmp_path):
    over = small(tmp_path, **{"time.end_s": 0.1, "steps.pressure_projection.rtol": 1e-12,
                              "steps.pressure_projection.max_iterations": 1})
    with pytest.raises(RunAborted) as info:
        sphframe.prepare("still_tank", over).run()
    assert info.value.step == 1
    assert re.search(r"pressure_projection did not converge: relative residual \S+ after 1 "
                     r"iterations", info.value.cause)
    out = Path(over["output.dir"])
    assert "# aborted: pressure_projection did not converge" in (out / "run.log").read_text()
    assert json.loads((out / "summary.json").read_text())["status"] == "aborted"


def test_solver_failure_from_the_command_line_exits_1(tmp_path):
    args = [sys.executable, "-m", "sphframe.cli", "run", "still_tank", "--tf", "0.05",
            "--out", str(tmp_path / "cli"), "--set", "steps.pressure_projection.max_iterations=1",
            "--set", "steps.pressure_projection.rtol=1e-12", "--set", "output.writers=[]"]
    r = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stderr
    assert "step 1" in r.stderr and "did not converge" in r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("scheme", ["default", "ppe", "projection"])
def test_splash_droplets_move_ballistically_and_keep_the_system_regular(tmp_path, scheme):
    # an isolated particle and a 2 x 2 droplet above the water: too few neighbours for a
    # pressure, so they are free-surface particles (P = 0) and fall freely, with either
    # formulation of the pressure step
    blocks = [{"lo_m": [0.0, 0.0], "hi_m": [0.3, 0.2]},
              {"lo_m": [0.04, 0.32], "hi_m": [0.06, 0.34]},     # one particle
              {"lo_m": [0.18, 0.30], "hi_m": [0.22, 0.34]}]     # a 2 x 2 droplet
    t_end = 0.05
    sim = sphframe.prepare("still_tank", small(tmp_path, **{"fluid.blocks": blocks,
                                                            "time.end_s": t_end,
                                                            "scheme.name": scheme}))
    p = sim.particles
    airborne = p.position[: p.n_fluid, 1] > 0.25
    ids = p.id[: p.n_fluid][airborne].copy()
    y0 = p.position[: p.n_fluid, 1][airborne].copy()
    summary = sim.run()
    assert summary["status"] == "completed"
    order = np.argsort(p.id[: p.n_fluid])
    rows = order[ids]
    assert len(rows) == 5
    assert np.all(p["free_surface"][rows] == 1.0)
    assert np.all(p.pressure[rows] == 0.0)
    assert np.allclose(p.velocity[rows, 1], -G * t_end, rtol=1e-9)
    assert np.allclose(p.velocity[rows, 0], 0.0, atol=1e-12)
    assert np.allclose(p.position[rows, 1], y0 - 0.5 * G * t_end ** 2, rtol=0, atol=1e-3 * 0.02)


# ---------------------------------------------------------------- adaptive time step
def test_frames_land_exactly_on_output_times(tmp_path):
    over = small(tmp_path, **{"time.end_s": 0.33, "output.interval_s": 0.05,
                              "output.writers": ["vtu"]})
    summary = sphframe.prepare("still_tank", over).run()
    pvd = (Path(over["output.dir"]) / "particles.pvd").read_text()
    times = [float(t) for t in re.findall(r'timestep="([^"]+)"', pvd)]
    assert times == pytest.approx([0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.33], abs=1e-12)
    assert summary["t_end_s"] == 0.33
    assert summary["energy"]["t_s"] == pytest.approx(times, abs=1e-15)


def test_adaptive_step_follows_its_limits(tmp_path):
    over = small(tmp_path, **{"time.end_s": 0.3, "output.log_every": 1,
                              "output.interval_s": 1.0})
    sim = sphframe.prepare("still_tank", over)
    sim.run()
    rows = [ln.split() for ln in (Path(over["output.dir"]) / "run.log").read_text().splitlines()
            if not ln.startswith("#")]
    dts = np.array([float(r[2]) for r in rows])
    limits = [r[3] for r in rows]
    tc = sim.case["time"]
    assert dts[0] == tc["dt_s"]                      # the first step
    assert np.all(dts[1:] <= tc["growth"] * dts[:-1] * (1 + 1e-3))  # run.log: 4 digits
    assert dts.max() == pytest.approx(tc["dt_max_s"]) and "dt_max" in limits
    assert set(limits) <= {"growth", "dt_max", "frame", "cfl", "force"}


def test_viscous_limit_comes_from_the_rheology_law(tmp_path):
    mu = 50.0
    over = small(tmp_path, **{"time.end_s": 0.05, "output.log_every": 1,
                              "rheology.mu_Pa_s": mu})
    sim = sphframe.prepare("still_tank", over)
    sim.run()
    rows = [ln.split() for ln in (Path(over["output.dir"]) / "run.log").read_text().splitlines()
            if not ln.startswith("#")]
    expected = sim.case["steps"]["viscosity"]["dt_coefficient"] * sim.ctx.h_m ** 2 / (mu / 1000.0)
    visc = [float(r[2]) for r in rows if r[3] == "viscosity"]
    assert visc and np.allclose(visc, expected, rtol=1e-12)


def test_collapsing_step_stops_the_run_with_its_cause(tmp_path):
    over = small(tmp_path, **{"time.end_s": 0.1, "time.dt_min_s": 0.5})
    with pytest.raises(RunAborted, match=r"adaptive time step collapsed .* below "
                                         r"time.dt_min_s = 0.5 s \(limit: "):
        sphframe.prepare("still_tank", over).run()


def test_fixed_step_stays_available(tmp_path):
    over = small(tmp_path, **{"time.end_s": 0.01, "time.step": "fixed", "time.dt_s": 1e-3})
    summary = sphframe.prepare("still_tank", over).run()
    assert summary["steps"] == 10
    assert summary["dt_min_s"] == pytest.approx(1e-3) and summary["dt_max_s"] == 1e-3


def test_dt_shortcut_means_a_fixed_step():
    case = sphframe.prepare("still_tank", {"dt": 2e-3}).case
    assert case["time"]["step"] == "fixed" and case["time"]["dt_s"] == 2e-3


# ---------------------------------------------------------------- shared per positions
def test_derived_quantities_are_computed_once_per_set_of_positions():
    sim = sphframe.prepare("still_tank", SMALL)
    nbrs, p = sim.nbrs, sim.particles
    nbrs.build(p.position)
    calls = []

    def fill(out):
        calls.append(1)
        out[:] = len(calls)

    a = nbrs.derived("test", lambda: np.zeros(3), fill)
    b = nbrs.derived("test", lambda: np.zeros(3), fill)
    assert a is b and len(calls) == 1
    nbrs.moved()
    assert nbrs.derived("test", lambda: np.zeros(3), fill)[0] == 2
    nbrs.fields_changed()
    assert nbrs.derived("test", lambda: np.zeros(3), fill)[0] == 3


def test_correction_matrix_shared_by_projection_and_correction(tmp_path, monkeypatch):
    # one correction-matrix computation per step at the projection's positions, not two
    from sphframe import operators
    calls = []
    real = operators.gradient_correction_matrix

    def counted(*args):
        calls.append(1)
        return real(*args)

    monkeypatch.setattr(operators, "gradient_correction_matrix", counted)
    sim = sphframe.prepare("still_tank", small(tmp_path, **{"time.end_s": 1.0}))
    for _ in range(5):
        sim.advance(1e-3)
    assert len(calls) == 5


def test_free_surface_field_is_the_documented_criterion(tmp_path):
    from sphframe_isph.surface import lattice_shepard
    sim = sphframe.prepare("still_tank", small(tmp_path))
    sim.advance(1e-3)
    p = sim.particles
    nf = p.n_fluid
    pairs = sim.nbrs.pairs(p.position)
    shep = np.zeros(p.n)
    sphframe.operators.shepard_sum(pairs, p.mass, p.density, 0, nf, shep)
    thr = sim.case["steps"]["pressure_projection"]["free_surface_threshold"]
    expected = (shep[:nf] < thr * lattice_shepard(sim.ctx.kernel, sim.ctx.dx_m)).astype(float)
    assert np.array_equal(p["free_surface"][:nf], expected)
    top = p.position[:nf, 1] > p.position[:nf, 1].max() - 1e-9
    assert np.all(p["free_surface"][:nf][top] == 1.0)
    assert p["free_surface"][:nf].sum() == top.sum()   # only the top row at rest


def test_no_whl_files_in_the_repository():
    out = subprocess.run(["git", "ls-files", "*.whl"], cwd=ROOT, capture_output=True, text=True)
    assert out.stdout.strip() == ""
    assert "*.whl" in (ROOT / ".gitignore").read_text().split()


# Two dam-break runs to 0.1 s (11 s of the fast suite's 239 s on 25 December 2026, 19 s alone
# under load): a long run, with the validation runs.
@pytest.mark.validation
def test_results_do_not_depend_on_the_thread_count(tmp_path):
    # every sum of the solver is taken per fixed chunk in a fixed order and every other
    # compiled loop writes per particle, so 1 and 2 threads give the same bits
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 threads")
    runs = []
    for threads in (1, 2):
        res = sphframe.run("dam_break", tf=0.1, threads=threads, out=str(tmp_path / str(threads)),
                           output__writers=[], output__progress=False)
        p = res.particles
        order = np.argsort(p.id)
        runs.append((res.summary["steps"], p.position[order], p.velocity[order],
                     p.pressure[order]))
    (s1, *a), (s2, *b) = runs
    assert s1 == s2
    for x, y in zip(a, b):
        assert np.array_equal(x, y)
