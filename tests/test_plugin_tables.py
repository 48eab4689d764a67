"""Plugin tables name their type (several of one type per case); the pair table is named."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

import sphframe
from sphframe.neighbours import Pairs


def _dam_break(**tables):
    import tomllib
    from pathlib import Path
    case = tomllib.loads((Path(__file__).resolve().parents[1] / "cases" / "dam_break.toml")
                         .read_text())
    case["particles"]["dx_m"] = 0.05
    case["time"]["end_s"] = 0.02
    case["output"]["interval_s"] = 0.01
    case["output"]["progress"] = False
    case.update(tables)
    return case


def test_a_boundary_table_names_its_type_and_keeps_its_own_name(tmp_path):
    case = _dam_break()
    case["boundaries"] = {"basin": {"type": "tank", **case["boundaries"]["tank"]}}
    res = sphframe.run(case, out=str(tmp_path / "r"))
    assert res.case["boundaries"]["basin"]["type"] == "tank"
    assert set(res.summary["boundaries"]) == {"basin"}
    assert res.summary["fluid_outside_walls"] == 0


def test_two_writers_of_one_type_write_side_by_side(tmp_path):
    case = _dam_break()
    case["output"]["writers"] = ["vtu", "light"]
    case["writers"] = {"light": {"type": "vtu", "basename": "light",
                                 "exclude": ["viscosity", "shear_rate"]}}
    out = tmp_path / "r"
    sphframe.run(case, out=str(out))
    full = [d.get("file") for d in ET.parse(out / "particles.pvd").getroot().iter("DataSet")]
    light = [d.get("file") for d in ET.parse(out / "light.pvd").getroot().iter("DataSet")]
    assert len(full) == len(light) == 3
    import meshio
    a, b = meshio.read(out / full[-1]), meshio.read(out / light[-1])
    assert "viscosity" in a.point_data and "viscosity" not in b.point_data
    assert np.array_equal(a.point_data["pressure"], b.point_data["pressure"])


def test_uncompressed_frames_hold_the_same_arrays(tmp_path):
    case = _dam_break()
    case["output"]["writers"] = ["vtu", "raw"]
    case["writers"] = {"raw": {"type": "vtu", "basename": "raw", "compression": "none"}}
    out = tmp_path / "r"
    sphframe.run(case, out=str(out))
    import meshio
    zipped, raw = out / "frames" / "particles_00002.vtu", out / "frames" / "raw_00002.vtu"
    a, b = meshio.read(zipped), meshio.read(raw)
    assert a.point_data.keys() == b.point_data.keys()
    for name in a.point_data:
        assert np.array_equal(a.point_data[name], b.point_data[name]), name
    assert b"compressor" in zipped.read_bytes()[:400] and b"compressor" not in raw.read_bytes()[:400]
    assert raw.stat().st_size > zipped.stat().st_size


def test_an_unknown_type_names_the_key():
    case = _dam_break()
    case["boundaries"] = {"basin": {"type": "tnak", "size_m": [3.22, 2.0]}}
    with pytest.raises(sphframe.CaseError) as info:
        sphframe.prepare(case)
    assert "boundaries.basin.type" in str(info.value) and "did you mean 'tank'" in str(info.value)


def test_the_pair_table_is_a_named_structure():
    sim = sphframe.prepare(_dam_break())
    sim.nbrs.build(sim.particles.position)
    pairs = sim.nbrs.pairs(sim.particles.position)
    assert isinstance(pairs, Pairs)
    assert Pairs._fields == ("count", "index", "rij", "f", "w", "w0")
    i = int(np.argmax(pairs.count))
    assert pairs.count[i] > 10
    j = pairs.index[i, 0]
    r = sim.particles.position[i] - sim.particles.position[j]
    assert np.allclose(pairs.rij[i, 0], r)
    assert pairs.w[i, 0] == pytest.approx(sim.ctx.kernel.w(np.linalg.norm(r)))
