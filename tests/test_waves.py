"""Waves in the flume against linear theory (../shared/reference/README.md): the bundled
regular_waves and wave_flume cases, coarse (dx = 0.04 m) and shortened to what each
measurement needs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import sphframe
from sphframe import analysis as wa

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.validation  # against a named reference

T, H_TARGET = 1.5, 0.05


@pytest.fixture(scope="module")
def regular(tmp_path_factory):
    """regular_waves to 14.5 s in a 14.5 m flume (the absorber from 12.5 m, as the case's):
    the ramped-in waves are at full height at 9 m, three wavelengths out, from about 11 s
    (the ramp, the travel at the group velocity and a period), and nothing reflected from
    the absorber returns there before 14.5 s."""
    out = tmp_path_factory.mktemp("regular") / "r"
    res = sphframe.run("regular_waves", out=str(out), time__end_s=14.5, output__writers=[],
                       output__progress=False,
                       fluid__blocks=[{"lo_m": [0.0, 0.0], "hi_m": [14.48, 0.64]}],
                       boundaries__tank={"origin_m": [-0.32, 0.0], "size_m": [14.8, 1.2]},
                       steps__damping_zone={"x_start_m": 12.5, "x_end_m": 14.48})
    assert res.summary["status"] == "completed"
    with xr.open_dataset(out / "gauges.nc") as ds:
        return res, ds.load()


def _window(ds, gauge, depth):
    """The record at a gauge once the ramped-in waves have reached it at full height (the
    ramp's end plus the travel at the group velocity, plus a period)."""
    x = float(ds.gauge_x.sel(gauge=gauge))
    t0 = 2 * T + x / wa.group_velocity(T, depth) + T
    return ds.eta.sel(gauge=gauge).sel(time=slice(t0, None))


def _height(ds, gauge, depth):
    e = _window(ds, gauge, depth)
    return float(wa.zero_crossing_waves(e - e.mean()).height.mean())


def test_regular_waves_keep_still_water_level_and_no_particle_passes_the_paddle(regular):
    res, ds = regular
    depth = res.case["boundaries"]["paddle"]["water_depth_m"]
    for g in ("x2", "x4", "x6", "x8"):
        assert abs(float(_window(ds, g, depth).mean())) < 0.005, g
    assert res.summary["fluid_outside_walls"] == 0


@pytest.mark.xfail(strict=True, reason="the default scheme's waves are slow at dx = 0.04 m "
                   "(16 particles in the depth): 1.902 m/s between 6 and 9 m, 6 % below the "
                   "linear 2.030 m/s (1.96-2.00 m/s, 2-3 % below, at dx = 0.02 m; its "
                   "standing wave's period is +4.7 % at dx = 0.042 m, +2.5 % at 0.02 m: the "
                   "gradient next to the free surface is exact for linear pressure only, "
                   "docs/method.md 'Dispersion at the free surface'); the ppe scheme met it "
                   "within 3 % but cannot run the flume to its end")
def test_regular_waves_travel_at_the_linear_celerity(regular):
    res, ds = regular
    depth = res.case["boundaries"]["paddle"]["water_depth_m"]
    c = [wa.wave_celerity(_window(ds, a, depth), _window(ds, b, depth), 1.0)
         for a, b in (("x6", "x7"), ("x7", "x8"), ("x8", "x9"))]
    assert float(np.mean(c)) == pytest.approx(wa.celerity(T, depth), rel=0.03), c


def test_regular_wave_height_at_two_to_three_wavelengths_is_biesel(regular):
    res, ds = regular
    depth = res.case["boundaries"]["paddle"]["water_depth_m"]
    for g in ("x6", "x7", "x8", "x9"):
        assert _height(ds, g, depth) == pytest.approx(H_TARGET, rel=0.10), g


def test_regular_wave_height_decays_less_than_10_percent_over_two_wavelengths(regular):
    res, ds = regular
    depth = res.case["boundaries"]["paddle"]["water_depth_m"]
    assert _height(ds, "x9", depth) > 0.9 * _height(ds, "x3", depth)


def test_regular_waves_at_dx_0_02_travel_within_3_percent_of_the_linear_celerity(tmp_path):
    # the same waves at twice the resolution (32 particles in the depth) in an 8.5 m flume
    # (the absorber from 6.5 m) to 10.5 s: the phase of the 1.5 s component along the gauges
    # at 2-4 m over the two periods after the full-height waves reach 4 m (7.4-10.4 s).
    # The default's free-surface dispersion error shrinks with dx: -5.1, -2.8 and -2.0 % at
    # dx = 0.04, 0.02 and 0.01 m in the 12.5 m flume (docs/validation.md), -2.65 % here; at
    # dx = 0.04 m the test above is a strict xfail
    out = tmp_path / "r"
    res = sphframe.run("regular_waves", out=str(out), dx=0.02, time__end_s=10.5,
                       output__writers=[], output__progress=False,
                       fluid__blocks=[{"lo_m": [0.0, 0.0], "hi_m": [8.5, 0.64]}],
                       boundaries__tank={"origin_m": [-0.32, 0.0], "size_m": [8.82, 1.2]},
                       steps__damping_zone={"x_start_m": 6.5, "x_end_m": 8.5},
                       # the case's gauges past this flume's end are refused: dropped
                       **{f"gauges__x{k}": None for k in range(9, 13)})
    assert res.summary["status"] == "completed"
    depth = res.case["boundaries"]["paddle"]["water_depth_m"]
    t0 = 2 * T + 4.0 / wa.group_velocity(T, depth) + T
    with xr.open_dataset(out / "gauges.nc") as ds:
        eta = ds.eta.sel(gauge=["x2", "x3", "x4"]).sel(time=slice(t0, t0 + 2 * T)).load()
    dt = float(eta.time[1] - eta.time[0])
    assert eta.time.size * dt == pytest.approx(2 * T, abs=1.01 * dt)  # two periods of samples
    c = wa.phase_celerity(eta, T)
    assert c == pytest.approx(wa.celerity(T, depth), rel=0.03), c


@pytest.fixture(scope="module")
def flume(tmp_path_factory):
    """wave_flume to 10.8 s, the first crests past every gauge, in a 14 m flume."""
    out = tmp_path_factory.mktemp("flume") / "r"
    res = sphframe.run("wave_flume", out=str(out), time__end_s=10.8, output__writers=[],
                       output__progress=False,
                       fluid__blocks=[{"lo_m": [0.0, 0.0], "hi_m": [14.0, 0.64]}],
                       boundaries__tank={"origin_m": [-0.32, 0.0], "size_m": [14.32, 1.2]})
    assert res.summary["status"] == "completed"
    with xr.open_dataset(out / "gauges.nc") as ds:
        return res, ds.load()


def _first_crest(t, eta, level):
    """(time, height) of the first local maximum above ``level``."""
    above = np.flatnonzero((eta[1:-1] > level) & (eta[1:-1] >= eta[:-2]) & (eta[1:-1] >= eta[2:]))
    return (float(t[above[0] + 1]), float(eta[above[0] + 1])) if len(above) else (math.nan, 0.0)


@pytest.mark.xfail(strict=True, reason="at the case's strokes the crests are steep (0.12-0.135 "
                   "m at 7-8 m against linear theory's 0.07-0.08 m) and run ahead of linear "
                   "theory, 0.13 s at 8 m (8.98 s against 9.11 s; 7 m -0.09, 9 m -0.02, 10 m "
                   "0.00 s); at half the strokes they are 0.20 s late at 8-10 m, the scheme's "
                   "6 % slow celerity (21 December 2026)")
def test_the_first_crest_reaches_each_gauge_when_linear_theory_says(flume):
    res, ds = flume
    t = ds.time.values
    pad = ds.paddle_x
    for g in ds.gauge.values:
        x = float(ds.gauge_x.sel(gauge=g)) - pad.attrs["rest_x_m"]
        lin = wa.linear_elevation(t, pad.values, x, pad.attrs["water_depth_m"])
        # linear theory's first crest higher than a quarter of its largest, and the
        # simulation's first crest of at least half its height. The dispersing front's
        # forerunner ripples are smaller, and their timing is ill-defined: at an eighth, 9 m
        # picks a 12 mm ripple 0.10 s early and 10 m a 5 mm one (21 December 2026)
        t_lin, crest = _first_crest(t, lin, 0.25 * lin.max())
        t_sim, _ = _first_crest(t, ds.eta.sel(gauge=g).values, 0.5 * crest)
        assert t_lin < t[-1] - 0.5, (g, t_lin)
        assert abs(t_sim - t_lin) < 0.1, (g, t_sim, t_lin)


def test_flume_bottom_pressure_is_hydrostatic_before_the_waves(flume):
    res, ds = flume
    depth = ds.paddle_x.attrs["water_depth_m"]
    dx = res.case["particles"]["dx_m"]
    for probe in ds.probe.values:
        # before the leading disturbance (at most sqrt(g h)) arrives
        x = float(ds.probe_x.sel(probe=probe))
        quiet = ds.pressure.sel(probe=probe).sel(time=slice(0.5, 0.8 * x / math.sqrt(9.81 * depth)))
        y = float(ds.probe_y.sel(probe=probe))
        # P = 0 on the surface particles, dx/2 below the still-water level
        expected = 1000.0 * 9.81 * (depth - dx / 2 - y)
        assert float(quiet.mean()) == pytest.approx(expected, rel=0.02), probe


def test_no_particle_passes_the_paddle(flume):
    res, ds = flume
    assert res.summary["fluid_outside_walls"] == 0
    assert res.summary["boundaries"]["paddle"]["wall_corrections"] == 0


def test_the_gauge_notebook_runs_on_a_flume_record(flume, monkeypatch):
    """docs/notebooks/wave_gauges.ipynb, executed as a user would (nbclient) on the flume
    fixture's gauges.nc: every cell runs, and it finds the four gauges' waves and celerities."""
    import nbformat
    from nbclient import NotebookClient

    res, _ = flume
    path = ROOT / "docs" / "notebooks" / "wave_gauges.ipynb"
    nb = nbformat.read(path, as_version=4)
    monkeypatch.setenv("SPHFRAME_RUN", str(res.out_dir))
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    text = "".join(o.get("text", "") + o.get("data", {}).get("text/plain", "")
                   for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    for g in ("x7", "x8", "x9", "x10"):
        assert g in text
    # at 10.8 s the waves have passed 7-9 m (the last pair may have none yet)
    assert "x7 -> x8: " in text and "x8 -> x9: " in text and "linear theory" in text
    assert text.count(" m/s") >= 3
    assert "<Figure size" in text
