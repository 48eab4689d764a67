"""Gauges (plugins/sphframe_gauges) and their record gauges.nc (sphframe/gauges.py): the
surface-elevation method on a still and a tilted surface, the probes against hydrostatics,
and the file's layout, the contract a notebook reads."""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

import sphframe
from helpers_lattice import square_lattice
from sphframe.kernels import Kernel
from sphframe_gauges import Front, _surface

DX = 0.02


def _surface_of(pos, x):
    kern = Kernel("cubic_spline", 2, 1.3 * DX)
    n = len(pos)
    mass = np.full(n, 1000.0 * DX * DX)
    rho = np.full(n, 1000.0)
    return _surface(np.ascontiguousarray(pos), mass, rho, n, x, kern.support, 0.25 * DX, 0.5,
                    kern.tuple, np.zeros(n, dtype=np.int64))


def test_elevation_of_a_still_lattice_is_its_edge():
    pos = square_lattice(40, DX)          # 0.8 m x 0.8 m, top particles at 0.79 m
    for x in (0.2, 0.41, 0.6):
        assert _surface_of(pos, x) == pytest.approx(0.8, abs=0.02 * DX)


@pytest.mark.parametrize("degrees", [3.0, 10.0])
def test_elevation_follows_a_tilted_surface(degrees):
    # a lattice whose top edge (y = 0.5 in its own frame) is turned by the angle: the surface
    # is the line y = x tan(a) + 0.5 / cos(a), with a lattice's particles below it
    a = math.radians(degrees)
    pos = square_lattice(60, DX) - [0.1, 0.7]
    pos = pos[pos[:, 1] < 0.5]
    c, s = math.cos(a), math.sin(a)
    pos = pos @ np.array([[c, s], [-s, c]])
    for x in np.linspace(0.2, 0.6, 9):
        assert _surface_of(pos, x) == pytest.approx(x * math.tan(a) + 0.5 / c, abs=0.05 * DX)


def test_elevation_far_from_the_water_is_nan():
    assert math.isnan(_surface_of(square_lattice(10, DX), 3.0))


def _front(pos, **params):
    from types import SimpleNamespace
    g = Front(params={"direction": "+x", "y_max_m": None, **params},
              ctx=SimpleNamespace(dx_m=DX), name="front")
    return g.sample(SimpleNamespace(position=np.ascontiguousarray(pos), n_fluid=len(pos)),
                    None)[0]


def test_front_is_the_lattice_edge_below_its_height():
    pos = square_lattice(10, DX) + [0.3, 0.0]     # 0.2 m x 0.2 m from x = 0.3 m
    assert _front(pos) == pytest.approx(0.5, abs=1e-12)
    assert _front(pos, direction="-x") == pytest.approx(0.3, abs=1e-12)
    splash = np.vstack([pos, [[0.9, 0.6]]])          # a drop ahead of the front, above it
    assert _front(splash) == pytest.approx(0.9 + DX / 2)
    assert _front(splash, y_max_m=0.3) == pytest.approx(0.5, abs=1e-12)
    assert math.isnan(_front(pos, y_max_m=-1.0))


@pytest.fixture(scope="module")
def still(tmp_path_factory):
    out = tmp_path_factory.mktemp("gauges") / "r"
    res = sphframe.run("still_tank", out=str(out), time__end_s=0.3, output__progress=False,
                       output__writers=[], output__gauge_interval_s=0.02,
                       gauges={"left": {"type": "elevation", "x_m": 0.25},
                               "middle": {"type": "elevation", "x_m": 0.5},
                               "bottom": {"type": "pressure_probe", "x_m": 0.5, "y_m": 0.05},
                               "air": {"type": "pressure_probe", "x_m": 0.5, "y_m": 0.9},
                               "inside": {"type": "velocity_probe", "x_m": 0.5, "y_m": 0.25}})
    return res, out / "gauges.nc"


def test_still_tank_gauges_read_still_water_and_hydrostatics(still):
    res, path = still
    dx = res.case["particles"]["dx_m"]
    with xr.open_dataset(path) as ds:
        assert np.abs(ds.eta).max() < 0.02 * dx      # measured 2e-5 m at dx = 0.05 m
        p = ds.pressure.sel(probe="bottom")
        # P = rho g (y_s - y), y_s the surface particles' height (P = 0 there)
        y_s = 0.5 - dx / 2
        assert float(p[-1]) == pytest.approx(1000 * 9.81 * (y_s - 0.05), rel=0.02)
        assert np.isnan(ds.pressure.sel(probe="air")).all()      # dry
        assert float(np.abs(ds.u).max()) < 1e-4 and float(np.abs(ds.v).max()) < 1e-4


def test_gauge_file_layout_is_the_contract(still):
    res, path = still
    with xr.open_dataset(path) as ds:
        assert ds.time.attrs["units"] == "s"
        assert np.allclose(ds.time, np.arange(0.0, 0.3 + 1e-9, 0.02))
        assert list(ds.gauge.values) == ["left", "middle"]
        assert list(ds.gauge_x.values) == [0.25, 0.5] and ds.gauge_x.attrs["units"] == "m"
        assert ds.eta.dims == ("time", "gauge") and ds.eta.attrs["units"] == "m"
        assert list(ds.probe.values) == ["bottom", "air"]
        assert ds.probe_y.attrs["units"] == "m" and ds.pressure.attrs["units"] == "Pa"
        assert ds.pressure.dims == ("time", "probe")
        assert ds.u.dims == ("time", "velocity_probe") and ds.u.attrs["units"] == "m/s"
        for v in ds.variables.values():
            assert "units" in v.attrs or v.dtype.kind in "OSU", v.name
            assert "long_name" in v.attrs, v.name
        assert "[gauges.left]" in ds.attrs["case"]
        assert ds.attrs["sphframe_version"] == sphframe.__version__


@pytest.mark.parametrize("table, key", [
    ({"type": "elevation", "x_m": 5.0}, "gauges.g.x_m"),
    ({"type": "pressure_probe", "x_m": -2.0, "y_m": 0.2}, "gauges.g.x_m"),
    ({"type": "velocity_probe", "x_m": 0.5, "y_m": -3.0}, "gauges.g.y_m"),
])
def test_a_gauge_outside_the_domain_is_refused_with_its_key(table, key):
    # the still tank's particles span x = -0.05 to 1.05 m, y from -0.05 m (an open top)
    with pytest.raises(sphframe.CaseError, match=rf"{key}.*outside the domain"):
        sphframe.prepare("still_tank", {"gauges": {"g": table}})
    sphframe.prepare("still_tank", {"gauges": {"g": {"type": "pressure_probe", "x_m": 0.5,
                                                     "y_m": 3.0}}})   # above: a splash's


def test_a_gauge_table_without_a_known_type_is_refused(tmp_path):
    with pytest.raises(sphframe.CaseError, match=r"gauges\.g1.*unknown gauge type 'g1'"):
        sphframe.prepare("still_tank", {"gauges": {"g1": {"x_m": 0.3}}})
    with pytest.raises(sphframe.CaseError, match=r"gauges\.g1\.x_m.*missing|required"):
        sphframe.prepare("still_tank", {"gauges": {"g1": {"type": "elevation"}}})


def test_open_run_gives_frames_fields_gauges_and_summary(tmp_path):
    out = tmp_path / "r"
    sphframe.run("still_tank", out=str(out), time__end_s=0.1, output__interval_s=0.05,
                 output__progress=False,
                 gauges={"middle": {"type": "elevation", "x_m": 0.5}})
    with sphframe.open_run(out) as run:
        assert np.allclose(run.times, [0.0, 0.05, 0.1])
        mesh = run.frame(0.06)
        assert float(mesh.field_data["time_s"][0]) == 0.05
        fluid = run.field("pressure", 0.1, kind="fluid")
        assert len(fluid) == run.summary["fluid_particles"] and fluid.max() > 0
        assert run.select("wall", 0.1).n_points + run.select("dummy", 0.1).n_points \
            + len(fluid) == run.summary["particles"]
        assert list(run.gauges.gauge.values) == ["middle"]
        assert run.case["case"]["name"] == "still_tank"
    with pytest.raises(sphframe.CaseError, match="no results folder"):
        sphframe.open_run(tmp_path / "nothing")
