"""``sphframe plot``: snapshots, surge front and hydrostatic plots of a real (tiny) run."""

from __future__ import annotations

import shutil

import meshio
import numpy as np
import pytest
from matplotlib.colors import to_rgb

import sphframe
from sphframe import plot
from sphframe.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
DX = 0.05


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """A results folder from a real run: still_tank at dx = 0.05 m for 20 steps (2 frames),
    a run.log line every 5 steps (with the case's 100, run.log has one line, and the vmax
    plot's line of one point draws nothing)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.delenv("SPHFRAME_DISABLE_PLUGINS", raising=False)
        out = tmp_path_factory.mktemp("plot") / "r"
        res = sphframe.run("still_tank", dx=DX, tf=0.01, out=str(out),
                           output__interval_s=0.005, output__progress=False,
                           output__log_every=5)
    assert res.summary["status"] == "completed"
    return res


def _is_png(path):
    return path.is_file() and path.stat().st_size > 1000 and path.read_bytes()[:8] == PNG_MAGIC


def _drawn(fig, dpi, png, ax, xy, rgb, radius=2):
    """Share of the data points ``xy`` (data coordinates of ``ax``) at whose pixel in the PNG,
    or within ``radius`` pixels of it, the image has the colour ``rgb`` (per point or one for
    all, each channel within 0.08)."""
    fig.dpi = dpi                               # the saved image's pixels
    disp = ax.transData.transform(np.asarray(xy, float))
    h, w = png.shape[:2]
    assert (h, w) == (round(fig.get_figheight() * dpi), round(fig.get_figwidth() * dpi))
    rgb = np.broadcast_to(np.asarray(rgb, float)[..., :3], (len(disp), 3))
    hits = 0
    for (cx, cy), c in zip(disp, rgb):
        col, row = int(round(cx - 0.5)), int(round(h - cy - 0.5))
        r0, c0 = max(row - radius, 0), max(col - radius, 0)
        patch = png[r0:row + radius + 1, c0:col + radius + 1, :3]
        hits += patch.size > 0 and np.abs(patch - c).max(axis=-1).min() < 0.08
    return hits / len(disp)


def _share_of_colour(png, rgb, tol=0.08):
    return float((np.abs(png[..., :3] - np.asarray(rgb)[:3]).max(axis=-1) < tol).mean())


def _frame(results, k):
    f = meshio.read(results.out_dir / "frames" / f"particles_{k:05d}.vtu")
    fluid = f.point_data["kind"] == sphframe.FLUID
    return f.points[:, :2], fluid, np.linalg.norm(f.point_data["velocity"][:, :2], axis=1)


def _check_snapshots(results, fig, dpi, png, frames):
    # every particle of each panel's frame is drawn where the frame file puts it: walls grey,
    # fluid in viridis at its speed over the largest speed of the panels shown
    from matplotlib import colormaps

    panels = [ax for ax in fig.axes if ax.get_visible() and ax.get_label() != "<colorbar>"
              and ax.get_title()]
    assert len(panels) == len(frames)
    data = [_frame(results, k) for k in frames]
    vmax = max(v[fluid].max() for _, fluid, v in data)
    assert vmax > 0.0
    for ax, (xy, fluid, v) in zip(panels, data):
        assert _drawn(fig, dpi, png, ax, xy[~fluid], (0.6, 0.6, 0.6), radius=1) > 0.95
        colours = colormaps["viridis"](np.clip(v[fluid] / vmax, 0.0, 1.0))
        assert _drawn(fig, dpi, png, ax, xy[fluid], colours, radius=1) > 0.95


def _check_front(results, fig, dpi, png):
    # the sphframe curve (C0) passes through every front position of the frames, in
    # Martin & Moyce's units
    (ax,) = fig.axes
    t, x = plot.front_series(results.out_dir)
    blk = results.case["fluid"]["blocks"][0]
    a = blk["hi_m"][0] - blk["lo_m"][0]
    T, Z = t * np.sqrt(2 * 9.81 / a), (x - blk["lo_m"][0]) / a
    assert _drawn(fig, dpi, png, ax, np.c_[T, Z], to_rgb("C0")) == 1.0


def _check_hydrostatic(results, fig, dpi, png):
    # every fluid particle (C0) at its (pressure, depth) of the last frame file; the frame is
    # hydrostatic with P = 0 on the surface layer, dx/2 below H (so a plot of the wrong field
    # or the wrong frame would show elsewhere)
    (ax,) = fig.axes
    xy, fluid, _ = _frame(results, 2)
    f = meshio.read(results.out_dir / "frames" / "particles_00002.vtu")
    p = f.point_data["pressure"][fluid]
    depth = results.case["fluid"]["blocks"][0]["hi_m"][1] - xy[fluid, 1]
    assert np.all(np.abs(p - 1000.0 * 9.81 * (depth - DX / 2)) < 1e-3 * 1000.0 * 9.81 * 0.5)
    assert _drawn(fig, dpi, png, ax, np.c_[p, depth], to_rgb("C0")) == 1.0


def _check_energy(results, fig, dpi, png):
    (ax,) = fig.axes
    e = plot.read_summary(results.out_dir)["energy"]
    assert _drawn(fig, dpi, png, ax, np.c_[e["t_s"], e["E_over_E0"]], to_rgb("C0")) == 1.0


def _check_vmax(results, fig, dpi, png):
    (ax,) = fig.axes
    log = plot.read_log(results.out_dir)
    y = log["vmax_m_s"] / np.sqrt(9.81 * 0.5)
    assert ax.get_yscale() == "log" and np.all(y > 0)
    assert _drawn(fig, dpi, png, ax, np.c_[log["t_s"], y], to_rgb("C0")) > 0.95


CHECKS = {"snapshots": lambda r, *a: _check_snapshots(r, *a, frames=[0, 1, 2]),
          "front": _check_front, "hydrostatic": _check_hydrostatic, "energy": _check_energy,
          "vmax": _check_vmax}


@pytest.mark.parametrize("args", [
    ["snapshots"],
    ["snapshots", "--times", "0", "0.004", "1.0"],
    ["front"],
    ["hydrostatic"],
    ["energy"],
    ["vmax"],
])
def test_each_plot_draws_the_data_where_it_is(results, tmp_path, args, capsys, monkeypatch):
    # the PNG itself is read back: at the pixel of every data point (from the frame files,
    # summary.json and run.log, not from the figure) it has the colour that point is drawn in;
    # a blank, empty, shifted or mis-scaled plot fails
    import matplotlib.image as mpimg

    saved = []
    save = plot._save
    monkeypatch.setattr(plot, "_save", lambda fig, output, dpi: saved.append((fig, dpi))
                        or save(fig, output, dpi))
    out = tmp_path / "sub" / "plot.png"
    assert main(["plot", args[0], str(results.out_dir), *args[1:], "-o", str(out)]) == 0
    assert _is_png(out)
    assert not [p for p in out.parent.iterdir() if p.name != "plot.png"]   # no temp files left
    assert str(out) in capsys.readouterr().err
    (fig, dpi), = saved
    png = mpimg.imread(out)
    assert _share_of_colour(png, (1.0, 1.0, 1.0)) < 0.985     # not a blank page (vmax: 0.972)
    CHECKS[args[0]](results, fig, dpi, png)


def test_a_vmax_plot_of_a_one_line_log_shows_its_point(results, tmp_path, monkeypatch):
    # a short run with the default log_every has one run.log line: a line plot of one point
    # draws nothing, so the samples of a short log are marked
    import shutil

    import matplotlib.image as mpimg

    short = tmp_path / "short"
    shutil.copytree(results.out_dir, short)
    log = (short / "run.log").read_text().splitlines()
    header = [k for k, line in enumerate(log) if not line.startswith("#")][0]
    (short / "run.log").write_text("\n".join(log[:header + 1]) + "\n")
    assert len(plot.read_log(short)["t_s"]) == 1
    saved = []
    save = plot._save
    monkeypatch.setattr(plot, "_save", lambda fig, output, dpi: saved.append((fig, dpi))
                        or save(fig, output, dpi))
    out = tmp_path / "vmax.png"
    assert main(["plot", "vmax", str(short), "-o", str(out)]) == 0
    (fig, dpi), = saved
    _check_vmax(type("R", (), {"out_dir": short})(), fig, dpi, mpimg.imread(out))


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
