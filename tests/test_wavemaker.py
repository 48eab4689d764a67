"""The piston wavemaker (plugins/sphframe_walls/piston.py, signals.py) and linear wave theory
(sphframe.analysis) against ../shared/reference/README.md."""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

import sphframe
from sphframe import analysis as wa
from sphframe_walls.signals import Composed, Regular, Table

H0 = 0.65


@pytest.mark.parametrize("period,k,length,hs", [(1.0, 4.0653, 1.5456, 1.8792),
                                                (1.5, 2.0545, 3.0583, 1.2696)])
def test_dispersion_and_biesel_match_the_reference_table(period, k, length, hs):
    assert wa.wavenumber(2 * math.pi / period, H0) == pytest.approx(k, abs=1e-4)
    assert wa.wavelength(period, H0) == pytest.approx(length, abs=1e-4)
    assert wa.biesel_height_over_stroke(period, H0) == pytest.approx(hs, abs=1e-4)
    # omega^2 = g k tanh(kh) to round-off, deep water H/S -> 2, shallow H/S -> 2kh... (kh)
    kk = wa.wavenumber(2 * math.pi / period, H0)
    assert (2 * math.pi / period) ** 2 == pytest.approx(9.81 * kk * math.tanh(kk * H0), rel=1e-12)
    assert wa.biesel_height_over_stroke(0.05, H0) == pytest.approx(2.0, rel=1e-6)


def _series(t, y):
    return xr.DataArray(y, coords={"time": t}, dims="time")


def test_linear_elevation_of_a_sinusoidal_paddle_is_biesel_and_dispersion():
    t = np.arange(0.0, 80.0, 0.01)
    stroke, period = 0.04, 1.5
    x_paddle = 0.5 * stroke * np.sin(2 * math.pi * t / period) * np.minimum(t / 4.0, 1.0)
    eta = wa.linear_elevation(t, x_paddle, [4.0, 7.0], H0)
    late = slice(3000, 5000)
    height = eta[late, 0].max() - eta[late, 0].min()
    assert height == pytest.approx(wa.biesel_height_over_stroke(period, H0) * stroke, rel=2e-3)
    a, b = _series(t[late], eta[late, 0]), _series(t[late], eta[late, 1])
    assert wa.wave_celerity(a, b, 3.0) == pytest.approx(wa.celerity(period, H0), rel=2e-3)
    waves = wa.zero_crossing_waves(a)
    assert np.allclose(waves.period, period, rtol=2e-3)
    assert np.allclose(waves.height, height, rtol=5e-3)
    # the elevation at the paddle leads its displacement by a quarter period (in phase with
    # the paddle's velocity)
    e0 = wa.linear_elevation(t, x_paddle, 0.0, H0)
    lag = (t[late][np.argmax(x_paddle[late][:150])] - t[late][np.argmax(e0[late][:150])])
    assert lag % period == pytest.approx(period / 4, abs=0.02)


def test_phase_celerity_recovers_a_wave_train_over_gauges_spanning_wavelengths():
    # a progressive wave at 0.95 of linear celerity with a second harmonic, over gauges 5 m
    # apart in all (1.6 wavelengths: the phase wraps), sampled off whole periods: the fit
    # recovers c to 0.1 %; 10 % reflected puts a ripple of period L/2 on the phase, and the
    # fit over these gauges is then within 1 %
    period, w = 1.5, 2 * math.pi / 1.5
    c_true = 0.95 * wa.celerity(period, H0)
    k = w / c_true
    t = np.arange(3.3, 17.9, 0.01)
    x = np.arange(2.0, 7.5, 1.0)
    eta = (0.025 * np.cos(k * x[None, :] - w * t[:, None])
           + 0.003 * np.cos(2 * (k * x[None, :] - w * t[:, None])))
    reflected = 0.0025 * np.cos(k * x[None, :] + w * t[:, None] + 0.4)

    def gauges(e):
        return xr.DataArray(e, dims=("time", "gauge"),
                            coords={"time": t, "gauge": [f"x{v:g}" for v in x],
                                    "gauge_x": ("gauge", x)})

    assert wa.phase_celerity(gauges(eta), period) == pytest.approx(c_true, rel=1e-3)
    da = gauges(eta + reflected)
    assert wa.phase_celerity(da, period) == pytest.approx(c_true, rel=1e-2)
    with pytest.raises(ValueError, match="no wave travels"):
        wa.phase_celerity(da.assign_coords(gauge_x=("gauge", -x)), period)
    with pytest.raises(ValueError, match="two gauges"):
        wa.phase_celerity(da.isel(gauge=[0]), period)
    with pytest.raises(ValueError, match="a whole period"):
        wa.phase_celerity(da.sel(time=slice(20.0, None)), period)


def test_phase_celerity_with_a_guess_unwraps_gauges_over_half_a_wavelength_apart():
    # T = 1.0 s (L = 1.52 m) over gauges 1 m apart: the plain unwrap aliases the phase (0.66
    # of a wavelength between gauges), unwrapped about linear theory's it is exact
    period, w = 1.0, 2 * math.pi
    c_lin = wa.celerity(period, H0)
    c_true = 0.95 * c_lin
    t = np.arange(6.0, 9.0, 0.01)
    x = np.arange(2.0, 6.5, 1.0)
    eta = xr.DataArray(0.025 * np.cos(w / c_true * x[None, :] - w * t[:, None]),
                       dims=("time", "gauge"),
                       coords={"time": t, "gauge": [f"x{v:g}" for v in x],
                               "gauge_x": ("gauge", x)})
    plain = None
    try:
        plain = wa.phase_celerity(eta, period)
    except ValueError:
        pass
    assert plain is None or abs(plain / c_true - 1) > 0.2, plain
    assert wa.phase_celerity(eta, period, guess_m_s=c_lin) == pytest.approx(c_true, rel=1e-3)


def test_goda_suzuki_recovers_a_known_reflection():
    t = np.arange(0.0, 60.0, 0.02)
    period, kr, spacing = 1.5, 0.25, 0.6
    k = wa.wavenumber(2 * math.pi / period, H0)
    w = 2 * math.pi / period
    e1 = np.cos(w * t) + kr * np.cos(w * t + 0.9)
    e2 = np.cos(w * t - k * spacing) + kr * np.cos(w * t + k * spacing + 0.9)
    ds = wa.incident_reflected(_series(t, e1), _series(t, e2), spacing, H0)
    assert ds.attrs["reflection_coefficient"] == pytest.approx(kr, abs=0.01)


def test_goda_suzuki_with_a_measured_celerity_for_slow_waves():
    # waves 5 % slower than linear theory (a coarse simulation's): with linear k the split
    # mistakes the phase error between the gauges for reflection; with the waves' own
    # celerity it recovers the reflection
    t = np.arange(0.0, 60.0, 0.02)
    period, kr, spacing = 1.5, 0.1, 1.0
    w = 2 * math.pi / period
    c = 0.95 * w / wa.wavenumber(w, H0)
    k = w / c
    e1 = np.cos(w * t) + kr * np.cos(w * t + 0.9)
    e2 = np.cos(w * t - k * spacing) + kr * np.cos(w * t + k * spacing + 0.9)
    linear = wa.incident_reflected(_series(t, e1), _series(t, e2), spacing, H0)
    own = wa.incident_reflected(_series(t, e1), _series(t, e2), spacing, H0, celerity_m_s=c)
    assert own.attrs["reflection_coefficient"] == pytest.approx(kr, abs=0.005)
    assert abs(linear.attrs["reflection_coefficient"] - kr) > 0.02


def test_regular_signal_strokes_from_biesel_and_ramps_in():
    sig = Regular(0.05, 1.5, 2.0, H0)
    assert sig.stroke_m == pytest.approx(0.05 / 1.2696, rel=1e-4)
    t = np.arange(0.0, 9.0, 1e-3)
    x = np.array([sig.state(s)[0] for s in t])
    assert np.abs(x[t < 3.0]).max() < 0.5 * sig.stroke_m       # still ramping
    assert np.abs(x[t > 4.0]).max() == pytest.approx(0.5 * sig.stroke_m, rel=1e-3)
    _check_derivatives(sig, t)


def _check_derivatives(sig, t):
    st = np.array([sig.state(s) for s in t])
    dt = t[1] - t[0]
    # velocity and acceleration are the derivatives of the position: no jumps anywhere
    assert np.abs(np.diff(st[:, 0]) / dt - 0.5 * (st[1:, 1] + st[:-1, 1])).max() < 1e-3
    assert np.abs(np.diff(st[:, 1])).max() < 20.0 * dt   # |a| < 20 m/s^2: V continuous
    return st


def test_composed_signal_is_continuous_in_position_and_velocity():
    # the paper's: 2 cycles at T = 1.0 s, then 2.5 at T = 1.5 s with a larger stroke (the
    # same paddle speed amplitude on both sides of the junction)
    sig = Composed([{"cycles": 2, "period_s": 1.0, "stroke_m": 0.1},
                    {"cycles": 2.5, "period_s": 1.5, "stroke_m": 0.15}], 0.1, 0.5)
    t = np.arange(0.0, 7.0, 1e-4)
    st = _check_derivatives(sig, t)
    assert st[0, 0] == st[0, 1] == 0.0                     # from rest
    assert np.abs(st[t > 5.75, :]).max() == 0.0            # and back to rest at the end
    # the ramps over half a period keep the acceleration within 1.5 times the sinusoids' own
    # (A w^2 = 2.0 and 1.3 m/s^2; measured 2.75): a bridge from rest over 0.1 s took 7.5
    assert np.abs(st[:, 2]).max() < 1.5 * 0.05 * (2 * math.pi) ** 2
    mid = (t > 0.3) & (t < 1.7)
    assert np.abs(st[mid, 0]).max() == pytest.approx(0.05, rel=1e-3)
    late = (t > 2.3) & (t < 5.5)
    assert np.abs(st[late, 0]).max() == pytest.approx(0.075, rel=1e-3)
    # segments of different paddle speeds: still continuous, through the bridge
    _check_derivatives(Composed([{"cycles": 2, "period_s": 1.0, "stroke_m": 0.1},
                                 {"cycles": 2, "period_s": 1.5, "stroke_m": 0.2}], 0.1, 0.5), t)


def test_table_signal_interpolates_and_holds_its_ends():
    t = np.linspace(0.0, 2.0, 41)
    sig = Table(t, 0.02 * np.sin(math.pi * t))
    assert sig.state(0.55)[0] == pytest.approx(0.02 * math.sin(math.pi * 0.55), abs=1e-6)
    assert sig.state(0.55)[1] == pytest.approx(0.02 * math.pi * math.cos(math.pi * 0.55), rel=1e-3)
    assert sig.state(5.0)[1] == 0.0 and sig.state(-1.0)[1] == 0.0


def _flume(tmp_path, **extra):
    case = {
        "case": {"name": "flume"},
        "scheme": {"name": "ppe"},
        "time": {"end_s": 1.0},
        "particles": {"dx_m": 0.04},
        "fluid": {"blocks": [{"lo_m": [0.0, 0.0], "hi_m": [3.0, 0.64]}]},
        "rheology": {"law": "newtonian", "mu_Pa_s": 1e-3},
        "boundaries": {"tank": {"origin_m": [-0.32, 0.0], "size_m": [3.32, 1.2]},
                       "paddle": {"type": "piston", "x_m": 0.0, "signal": "regular",
                                  "wave_height_m": 0.05, "period_s": 1.0,
                                  "ramp_periods": 0.5}},
        "output": {"interval_s": 0.5, "progress": False, "writers": []},
    }
    for k, v in extra.items():
        case.setdefault(k, {}).update(v)
    return case


class FollowsPaddle:
    def __init__(self):
        self.rows = []

    @sphframe.hookimpl
    def sphframe_step_end(self, sim):
        p, nf = sim.particles, sim.particles.n_fluid
        pad = next(b for b in sim.boundaries.items if b.name == "paddle")
        near = (p.position[:nf, 0] - pad.face_m < 0.06) & (p.position[:nf, 1] < 0.5)
        self.rows.append((pad._state[1], p.velocity[:nf][near, 0].mean(),
                          p.position[:nf, 0].min() - pad.face_m))


@pytest.mark.parametrize("scheme", ["default", "ppe"])
def test_the_water_moves_with_the_paddle_and_never_passes_it(tmp_path, scheme):
    probe = FollowsPaddle()
    res = sphframe.run(_flume(tmp_path, scheme={"name": scheme}), plugins=[probe],
                       out=str(tmp_path / "r"))
    s = res.summary
    assert s["status"] == "completed"
    assert s["boundaries"]["paddle"]["wall_corrections"] == 0
    assert s["fluid_outside_walls"] == 0
    u_pad, u_fluid, gap = np.array(probe.rows).T
    fast = np.abs(u_pad) > 0.5 * np.abs(u_pad).max()
    # the water beside the face moves with it (measured: within 6 % (ppe), 8 % (default))
    assert np.abs(u_fluid[fast] - u_pad[fast]).max() < 0.15 * np.abs(u_pad).max()
    assert gap.min() > 0.25 * 0.04     # never closer than a quarter dx to the face


def test_fluid_in_contact_moves_at_least_with_the_face_and_only_escapees_are_counted():
    """The piston's contact rule (piston._push_forward), on four particles, dx = 0.04 m, the
    face advancing 1 mm (from 0.0 to 0.001 m) at 0.125 m/s: a particle that started the step
    in contact (0.5 mm in front) but whose update moved it only 0.2 mm is held: it moves as
    far as the face (not counted as a wall correction); one that started out of contact
    (10 mm) keeps its own move; one above the paddle is left alone; one that started
    out of contact and ends behind the face is put back in front and counted."""
    from sphframe_walls.piston import _push_forward

    pos_n = np.array([[0.0005, 0.1], [0.010, 0.1], [0.0005, 0.9], [0.0045, 0.2]])
    pos = pos_n + np.array([[0.0002, 0.0], [0.0002, 0.0], [0.0002, 0.0], [-0.004, 0.0]])
    vel = np.array([[0.2, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    moved, held = _push_forward(pos, pos_n, vel, 4, 0.001, 0.0, 0.125, 0.0, 0.5, 0.002, 0.004)
    assert (moved, held) == (1, 1)
    assert pos[0, 0] == pytest.approx(0.0015)          # its old gap kept: 0.5 mm
    assert vel[0, 0] == 0.2                             # faster than the face: unchanged
    assert pos[1, 0] == pytest.approx(0.0102)           # out of contact: its own move
    assert pos[2, 0] == pytest.approx(0.0007)           # above the paddle (y1 = 0.5 m)
    assert pos[3, 0] == pytest.approx(0.001 + 0.002)    # put back 'gap' in front, counted
    assert vel[3, 0] == 0.125


def test_a_fluid_moving_rigidly_with_its_walls_keeps_its_velocity(tmp_path):
    """The default projection's constraint takes the walls' velocities (B^T M v = column
    sums . U_wall): give the still tank's fluid and every wall one velocity U, and the
    projection removes gravity's g dt and nothing else. Without the wall term the walls
    would stop the fluid's normal motion (measured: rms error 76 % of |U|, 1.6 % with it;
    what is left is the free surface's share of a vertical motion)."""
    sim = sphframe.prepare("still_tank", {"out": str(tmp_path), "output.writers": []})
    p, nf = sim.particles, sim.particles.n_fluid
    ops = {op.name: op for op in sim.ops}
    sim.nbrs.build(p.position)
    u, dt = np.array([0.1, 0.05]), 1e-3
    p.velocity[:] = u
    p.velocity[:nf] += np.array(sim.ctx.gravity_m_s2) * dt   # v** after the body force
    ops["pressure_projection"](p, sim.nbrs, dt)
    ops["pressure_correction"](p, sim.nbrs, dt)
    err = np.linalg.norm(p.velocity[:nf] - u, axis=1) / np.linalg.norm(u)
    assert np.sqrt(np.mean(err ** 2)) < 0.025
    x = p.position[:nf, 0]
    side = p.velocity[:nf][x - x.min() < 0.1]          # beside the left wall: its flux
    assert side[:, 0].mean() == pytest.approx(u[0], rel=0.01)


@pytest.mark.parametrize("table,match", [
    ({"signal": "composed"}, "segments.*missing"),
    ({"signal": "composed", "segments": [{"cycles": 2, "period_s": 1.0}]},
     r"segments\[0\].*exactly cycles, period_s, stroke_m"),
    ({"signal": "composed", "segments": [{"cycles": 2, "period_s": -1.0, "stroke_m": 0.1}]},
     r"segments\[0\]\.period_s.*> 0"),
    ({"signal": "file"}, "path.*missing"),
    ({"signal": "file", "path": "nope.csv"}, "cannot read"),
    ({"signal": "wobble"}, "signal.*not allowed"),
])
def test_bad_paddle_tables_name_the_key(tmp_path, table, match):
    case = _flume(tmp_path)
    case["boundaries"]["paddle"].update(table)
    with pytest.raises(sphframe.CaseError, match=match):
        sphframe.prepare(case)


def test_a_paddle_file_next_to_the_case_is_found_again_from_the_run_folder(tmp_path):
    # the path is relative to the case file; the resolved case.toml in the run folder keeps
    # it absolute, so a rerun of RUN/case.toml (and --resume, a sweep's member) finds it
    from sphframe.case import to_toml

    (tmp_path / "cases").mkdir()
    (tmp_path / "cases" / "paddle.csv").write_text("t_s,x_m\n0,0\n0.5,0.01\n1.0,0.0\n")
    case = _flume(tmp_path)
    case["boundaries"]["paddle"] = {"type": "piston", "x_m": 0.0, "signal": "file",
                                    "path": "paddle.csv"}
    (tmp_path / "cases" / "flume.toml").write_text(to_toml(case))
    res = sphframe.run(str(tmp_path / "cases" / "flume.toml"), out=str(tmp_path / "run"),
                       run__max_steps=2)
    assert res.case["boundaries"]["paddle"]["path"] == str(tmp_path / "cases" / "paddle.csv")
    again = sphframe.prepare(str(res.out_dir / "case.toml"), {"out": str(tmp_path / "again")})
    assert again.case["boundaries"]["paddle"]["path"] == str(tmp_path / "cases" / "paddle.csv")


def test_a_paddle_file_with_a_bad_line_names_the_line(tmp_path):
    csv = tmp_path / "paddle.csv"
    csv.write_text("t_s,x_m\n0,0\n0.5,0.01\n1.0,oops\n")
    case = _flume(tmp_path)
    case["boundaries"]["paddle"].update(signal="file", path=str(csv))
    with pytest.raises(sphframe.CaseError, match="line 4"):
        sphframe.prepare(case)
