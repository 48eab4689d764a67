"""``sphframe plot``: snapshots, surge front and hydrostatic plots of a real (tiny) run."""

from __future__ import annotations

import shutil

import meshio
import numpy as np
import pytest

import sphframe
from sphframe import plot
from sphframe.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
DX = 0.05


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """A results folder from a real run: still_tank at dx = 0.05 m for 20 steps (2 frames)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.delenv("SPHFRAME_DISABLE_PLUGINS", raising=False)
        out = tmp_path_factory.mktemp("plot") / "r"
        res = sphframe.run("still_tank", dx=DX, tf=0.01, out=str(out),
                           output__interval_s=0.005, output__progress=False)
    assert res.summary["status"] == "completed"
    return res


def _is_png(path):
    return path.is_file() and path.stat().st_size > 1000 and path.read_bytes()[:8] == PNG_MAGIC


@pytest.mark.parametrize("args", [
    ["snapshots"],
    ["snapshots", "--times", "0", "0.004", "1.0"],
    ["front"],
    ["hydrostatic"],
    ["energy"],
    ["vmax"],
])
def test_each_plot_writes_a_png(results, tmp_path, args, capsys):
    out = tmp_path / "sub" / "plot.png"
    assert main(["plot", args[0], str(results.out_dir), *args[1:], "-o", str(out)]) == 0
    assert _is_png(out)
    assert not [p for p in out.parent.iterdir() if p.name != "plot.png"]   # no temp files left
    assert str(out) in capsys.readouterr().err


def test_front_with_reference_points(results, tmp_path):
    ref = tmp_path / "ref.csv"
    ref.write_text("# Martin & Moyce style points\nT,Z\n0.0, 1.0\n0.5, 1.2\n# end\n1.0 1.5\n")
    T, Z = plot.read_reference(ref)
    assert T.tolist() == [0.0, 0.5, 1.0] and Z.tolist() == [1.0, 1.2, 1.5]
    out = tmp_path / "front.png"
    assert main(["plot", "front", str(results.out_dir), "--reference", str(ref),
                 "-o", str(out)]) == 0
    assert _is_png(out)


def test_front_series_is_max_fluid_x_plus_half_dx(results):
    t, x = plot.front_series(results.out_dir)
    assert len(t) == len(x) == 3                       # t = 0, 0.005, 0.01 s
    assert np.all(np.diff(t) > 0) and t[0] == 0.0
    hi = results.case["fluid"]["blocks"][0]["hi_m"]
    assert abs(x[0] - hi[0]) < 1e-9                    # cell-centred lattice: hi - dx/2 + dx/2
    first = meshio.read(results.out_dir / "frames" / "particles_00000.vtu")
    fluid = first.point_data["kind"] == sphframe.FLUID
    assert x[0] == pytest.approx(first.points[fluid, 0].max() + DX / 2, abs=1e-12)
    last = results.particles
    assert x[-1] == pytest.approx(last.position[: last.n_fluid, 0].max() + DX / 2, abs=1e-9)


def test_hydrostatic_profile_of_the_last_frame(results):
    prof = plot.hydrostatic_profile(results.out_dir)
    assert prof["t_s"] == pytest.approx(0.01)
    assert prof["H_m"] == 0.5 and prof["g_m_s2"] == pytest.approx(9.81)
    assert len(prof["depth_m"]) == results.particles.n_fluid
    # the default scheme holds the hydrostatic state exactly, with P = 0 on the surface layer
    # (at H - dx/2): the bottom layer (at dx/2) carries rho g (H - dx), not the continuum's
    # rho g (H - dx/2). Measured 0.9473692 against 0.9473684 (21 December 2026).
    H = prof["H_m"]
    assert prof["bottom_ratio"] == pytest.approx((H - DX) / (H - DX / 2), rel=1e-5)


def test_ritter_front_in_martin_moyce_units():
    # H0 = 2a (n^2 = 2): Z = 1 + 2T; H0 = a/2: Z = 1 + T
    assert np.allclose(plot.ritter_front([0.0, 1.0, 2.5], 0.6, 0.3), [1.0, 3.0, 6.0])
    assert np.allclose(plot.ritter_front([2.0], 0.25, 0.5), [3.0])


def test_missing_folder_is_exit_2(tmp_path, capsys):
    missing = tmp_path / "nope"
    assert main(["plot", "front", str(missing), "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such results folder" in err and str(missing) in err
    assert not (tmp_path / "x.png").exists()


def test_folder_without_frames_is_exit_2(results, tmp_path, capsys):
    d = tmp_path / "noframes"
    d.mkdir()
    shutil.copy(results.out_dir / "case.toml", d / "case.toml")
    assert main(["plot", "snapshots", str(d), "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "particles.pvd" in err and err.count("\n") == 1


def test_broken_frame_is_exit_2(results, tmp_path, capsys):
    d = tmp_path / "broken"
    shutil.copytree(results.out_dir, d)
    (d / "frames" / "particles_00002.vtu").write_text("<VTKFile>truncated")
    assert main(["plot", "hydrostatic", str(d), "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "particles_00002.vtu" in err and "cannot read the frame" in err
    (d / "frames" / "particles_00001.vtu").unlink()
    assert main(["plot", "front", str(d), "-o", str(tmp_path / "x.png")]) == 2
    assert "missing frame file" in capsys.readouterr().err


def test_option_for_another_plot_is_exit_2(results, tmp_path, capsys):
    assert main(["plot", "hydrostatic", str(results.out_dir), "--times", "0.1",
                 "-o", str(tmp_path / "x.png")]) == 2
    assert "--times" in capsys.readouterr().err


def test_energy_and_log_readers_match_the_run(results, tmp_path):
    s = plot.read_summary(results.out_dir)
    assert s["energy"]["t_s"][0] == 0.0 and s["energy"]["E_over_E0"][0] == 1.0
    log = plot.read_log(results.out_dir)
    assert log["step"][-1] == results.summary["steps"]
    assert log["t_s"][-1] == pytest.approx(results.summary["t_end_s"], abs=1e-6)
    out = tmp_path / "energy.png"
    assert main(["plot", "energy", str(results.out_dir), "--compare", str(results.out_dir),
                 "-o", str(out)]) == 0
    assert _is_png(out)


def test_compare_only_for_energy(results, tmp_path, capsys):
    assert main(["plot", "vmax", str(results.out_dir), "--compare", str(results.out_dir),
                 "-o", str(tmp_path / "x.png")]) == 2
    assert "--compare" in capsys.readouterr().err
