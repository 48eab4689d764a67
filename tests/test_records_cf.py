"""CF attributes of the two netCDF records a run writes (issue #29): ``gauges.nc`` (one run,
sphframe/gauges.py) and ``sweep.nc`` (a sweep, sphframe/sweeps.py), read with netCDF4 as
stored, not as xarray decodes them.

The convention the files follow, and these tests state:

* every variable and coordinate has a non-empty ``long_name``;
* every numeric one has ``units`` that UDUNITS-2 parses (``cf_units.Unit``): "1" for a count,
  a ratio or another dimensionless number; a case key or summary number takes its unit from
  its name's suffix (``dx_m`` "m", ``end_s`` "s", ``vmax_m_s`` "m s-1", ``rate_1_s`` "s-1",
  ``mu_Pa_s`` "Pa s" ..., no suffix "1");
* exempt from ``units``: a variable whose stored dtype is a string (a vlen ``str`` or a
  ``char``/``S1`` array: gauge names, ``status``, ``error``, ``folder``, a case key with text
  values), and a name ending ``_Pa_sn`` (the power-law consistency, Pa s^n: UDUNITS cannot
  write a non-integer power), which says so in its ``comment`` instead;
* counts (steps, frames, particles ...) are stored as integers; a member that never reported
  has the variable's ``_FillValue`` there.
"""

from __future__ import annotations

import json

import cf_units
import netCDF4
import numpy as np
import pytest
import xarray as xr

import sphframe
from sphframe import Gauge, Param, REQUIRED, hookimpl

# the counts of summary.json, gathered into sweep.nc
COUNTS = ["steps", "frames", "particles", "fluid_particles", "dim", "sessions", "threads",
          "neighbour_builds", "fluid_outside_walls", "wall_corrections",
          "boundaries.tank.wall_corrections", "checkpoints.written"]


def _is_string(v) -> bool:
    return v.dtype is str or np.dtype(v.dtype).kind in "SUO"


def _check_cf(path) -> dict:
    """Assert the convention above on every variable of ``path``; {name: (units, dtype)}."""
    seen = {}
    with netCDF4.Dataset(path) as nc:
        assert nc.variables, path
        for name, v in nc.variables.items():
            attrs = {k: v.getncattr(k) for k in v.ncattrs()}
            assert str(attrs.get("long_name", "")).strip(), f"{path.name}: {name} has no long_name"
            if _is_string(v):
                seen[name] = (attrs.get("units"), "string")
                continue
            if name.endswith("_Pa_sn"):
                assert "units" not in attrs and "Pa s^n" in attrs["comment"], name
                continue
            assert "units" in attrs, f"{path.name}: {name} ({v.dtype}) has no units"
            unit = cf_units.Unit(attrs["units"])      # raises for what UDUNITS cannot parse
            assert not unit.is_unknown() and not unit.is_no_unit(), (name, attrs["units"])
            seen[name] = (attrs["units"], np.dtype(v.dtype))
    return seen


def _same_unit(u, ref) -> bool:
    """``u`` is ``ref`` itself: convertible and 2 u = 2 ref (UDUNITS counts a reciprocal as
    convertible, s to 1/s, so is_convertible alone would not tell 1/s from s)."""
    a, b = cf_units.Unit(u), cf_units.Unit(ref)
    return a.is_convertible(b) and a.convert(2.0, b) == pytest.approx(2.0)


# ---------------------------------------------------------------- gauges.nc
class Bare(Gauge):
    """A plugin's gauge that declares no CF attributes at all: the record names them."""

    dimension = "bare"
    variables = {"level_m": {}, "count": {}}
    params = {"x_m": Param(REQUIRED, "position [m]")}

    def coords(self):
        return {"bare_x_m": (float(self.p["x_m"]), {})}

    def sample(self, p, nbrs):
        return (0.25, 3.0)


class BarePlugin:
    @hookimpl
    def sphframe_register_gauges(self, registry):
        registry.add("bare", Bare)


@pytest.fixture(scope="module")
def gauges_nc(tmp_path_factory):
    """The still tank, coarse and a few steps long, with a piston (paddle_x), a gauge of each
    bundled type and the plugin's bare one."""
    out = tmp_path_factory.mktemp("cf_gauges") / "r"
    sphframe.run("still_tank", plugins=[BarePlugin()], out=str(out), dx=0.1, time__end_s=0.04,
                 output__progress=False, output__writers=[], output__gauge_interval_s=0.02,
                 boundaries__tank={"origin_m": [-0.3, 0.0], "size_m": [1.3, 0.8]},
                 boundaries__paddle={"type": "piston", "x_m": 0.0, "wave_height_m": 0.01,
                                     "period_s": 1.0, "water_depth_m": 0.5},
                 gauges={"middle": {"type": "elevation", "x_m": 0.5},
                         "bottom": {"type": "pressure_probe", "x_m": 0.5, "y_m": 0.1},
                         "inside": {"type": "velocity_probe", "x_m": 0.5, "y_m": 0.25},
                         "front": {"type": "front"},
                         "odd": {"type": "bare", "x_m": 0.5}})
    return out / "gauges.nc"


def test_every_gauges_nc_variable_has_cf_units_and_a_long_name(gauges_nc):
    seen = _check_cf(gauges_nc)
    assert {"time", "gauge", "gauge_x", "eta", "probe", "probe_x", "probe_y", "pressure",
            "velocity_probe", "u", "v", "front", "front_x", "paddle_x", "bare", "bare_x_m",
            "level_m", "count"} <= set(seen)
    assert seen["gauge"][1] == seen["probe"][1] == "string"
    for name, unit in [("time", "s"), ("eta", "m"), ("pressure", "Pa"), ("u", "m/s"),
                       ("paddle_x", "m"), ("front_x", "m"), ("level_m", "m"),
                       ("bare_x_m", "m"), ("count", "1")]:
        assert _same_unit(seen[name][0], unit), (name, seen[name])
    with netCDF4.Dataset(gauges_nc) as nc:
        assert "bare" in nc["level_m"].long_name   # named after its gauge's dimension
        assert nc.Conventions == "CF-1.8"


# ---------------------------------------------------------------- sweep.nc
@pytest.fixture(scope="module")
def sweep_nc(tmp_path_factory):
    """Two zipped members of a coarse, short dam break: the first runs, the second's spacing
    is refused (it never runs, so it reports no counts); the other zipped keys are a number
    without a unit suffix (an integer) and a text."""
    out = tmp_path_factory.mktemp("cf_sweep") / "s"
    ds = sphframe.sweep("dam_break", {"particles.dx_m": [0.1, -1.0], "time.end_s": [0.04, 0.05],
                                      "output.log_every": [10, 20],
                                      "case.description": ["small", "refused"]},
                        zipped=True, out=out, workers=1, progress=False,
                        overrides={"output.writers": [], "output.interval_s": 0.02})
    assert ds.status.values.tolist() == ["completed", "invalid"]
    return out, ds


def test_every_sweep_nc_variable_has_cf_units_and_a_long_name(sweep_nc):
    out, _ = sweep_nc
    seen = _check_cf(out / "sweep.nc")
    # the varied keys' coordinates, by their names' suffixes
    assert _same_unit(seen["particles.dx_m"][0], "m")
    assert _same_unit(seen["time.end_s"][0], "s")
    assert seen["output.log_every"] == ("1", np.dtype("int64"))
    assert seen["case.description"][1] == "string"
    for name in ("status", "error", "folder", "probe"):
        assert seen[name][1] == "string", name
    # summary.json's numbers
    u = seen["particle_steps_per_s"][0]
    assert _same_unit(u, "1/s") and not _same_unit(u, "s"), u
    assert (cf_units.Unit(u) * cf_units.Unit("s")).is_dimensionless()
    assert _same_unit(seen["fluid_mass"][0], "kg m-1")        # per metre of depth in 2-D
    assert _same_unit(seen["energy.E0_J"][0], "J m-1")
    for name, unit in [("dx_m", "m"), ("wall_s", "s"), ("t_end_s", "s"), ("vmax_m_s", "m/s"),
                       ("member_wall_s", "s"), ("pressure", "Pa"), ("time", "s"),
                       ("checkpoints.last_bytes", "byte"), ("energy.max_E_over_E0", "1"),
                       ("boundaries.tank.deepest_penetration_over_dx", "1")]:
        assert _same_unit(seen[name][0], unit), (name, seen[name])


def test_sweep_nc_stores_counts_as_integers_with_a_fill_value(sweep_nc):
    out, ds = sweep_nc
    summary = json.loads((out / "members" / "000_dx_m=0.1_end_s=0.04_log_every=10_"
                          "description=small" / "summary.json").read_text())
    with netCDF4.Dataset(out / "sweep.nc") as nc:
        for name in COUNTS:
            v = nc[name]
            assert np.dtype(v.dtype).kind == "i", (name, v.dtype)
            assert v.units == "1", name
            # the refused member reported nothing: the fill value, not a NaN in a float
            fill = v.getncattr("_FillValue")
            v.set_auto_mask(False)
            raw = v[:]
            assert raw.dtype.kind == "i" and raw[1] == fill, (name, raw)
            key = name.split(".")
            want = summary
            for k in key:
                want = want[k]
            assert raw[0] == want, name
        assert np.dtype(nc["t_end_s"].dtype).kind == "f"
    # xarray masks the fill value (as NaN, in floats); the returned Dataset is the same
    with xr.open_dataset(out / "sweep.nc") as f:
        assert f.steps.values[0] == summary["steps"] and np.isnan(f.steps.values[1])
        np.testing.assert_array_equal(f.particles.values, ds.particles.values)
        assert f["output.log_every"].values.tolist() == [10, 20]
