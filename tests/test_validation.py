"""Validation against named references, at coarse resolution (full resolution: docs/validation.md).

* still tank: hydrostatics, p = rho g (H - y) (analytic), with the bundled configuration, with
  the orthogonal pressure projection and with the paper's scheme as published;
* Martin & Moyce (1952), n^2 = 2, a = 2.25 in: surge front Z(T) (experiment);
* the paper's dam break: arrival at the far wall at t sqrt(g/H) = 2.4-2.5 (experiments, see
  ../shared/reference/README.md), accepted in [2.2, 2.8]; the pressure on its far wall at
  y = 0.2 H against Buchner (2002): onset t sqrt(g/H) in [2.3, 2.7], and over 3.5 < t* < 5
  within the experiment's range +- 0.1 rho g H.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import sphframe

pytestmark = pytest.mark.validation  # long runs: left out by -m "not validation"

DATA = Path(__file__).parent / "data"
G = 9.81


class Recorder:
    """Test plugin: records per-step front position and wall statistics through the hooks."""

    def __init__(self):
        self.t, self.front, self.outside, self.vmax, self.energy = [], [], [], [], []
        self.e0 = None

    @sphframe.hookimpl
    def sphframe_step_end(self, sim):
        p = sim.particles
        self.t.append(sim.t)
        self.front.append(p.position[: p.n_fluid, 0].max() + 0.5 * sim.ctx.dx_m)
        self.outside.append(sim.boundaries.outside(p))
        self.vmax.append(sim.stats["vmax"])
        self.energy.append(sim.energy() / self.e0)

    @sphframe.hookimpl
    def sphframe_run_start(self, sim):
        self.e0 = sim.energy()


def _run(case, tmp_path, **over):
    rec = Recorder()
    res = sphframe.run(case, plugins=[rec], out=str(tmp_path / "out"), output__writers=[],
                       output__progress=False, **over)
    return res, rec


def surface_elevation(res, xs):
    """Free-surface elevation at stations ``xs`` [m]: the highest point on the vertical line
    where the kernel-interpolated fluid fraction sum_j (m_j/rho_j) W is still >= 0.5 (what a
    wave gauge measures)."""
    from sphframe.kernels import Kernel

    p = res.particles
    nf, dx = p.n_fluid, res.case["particles"]["dx_m"]
    ker = Kernel(res.case["particles"]["kernel"], 2, res.case["particles"]["h_over_dx"] * dx)
    ys = np.arange(p.position[:nf, 1].max() + 2 * dx, 0.0, -dx / 20)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel()], axis=1)
    r = np.linalg.norm(pts[:, None, :] - p.position[None, :nf, :], axis=2)
    frac = (ker.w_array(r) * (p.mass[:nf] / p.density[:nf])).sum(axis=1).reshape(X.shape)
    return np.array([ys[np.argmax(row >= 0.5)] for row in frac])


def _bottom_layer(res):
    """(mean pressure [Pa], mean height [m]) of the fluid's bottom layer (y < dx) at the end."""
    p, dx = res.particles, res.case["particles"]["dx_m"]
    y = p.position[: p.n_fluid, 1]
    bottom = y < dx
    return p.pressure[: p.n_fluid][bottom].mean(), y[bottom].mean()


# ---------------------------------------------------------------- still tank
# The bundled `still_tank` (the default scheme: implicit orthogonal projection with its
# summation-by-parts free-surface gradient, adaptive dt) at
# its dx = 0.02 m, to 60 s. P = 0 is imposed on the surface particles' centres y_s, dx/2 below
# H, so the hydrostatic reference at a particle is rho g (y_s - y).
@pytest.fixture(scope="module")
def still(tmp_path_factory):
    return _run("still_tank", tmp_path_factory.mktemp("still"), tf=60.0)


def test_still_tank_bottom_pressure_is_hydrostatic(still):
    res, _ = still
    p = res.particles
    y_s = p.position[: p.n_fluid, 1][p["free_surface"][: p.n_fluid] > 0.5].min()
    p_b, y_b = _bottom_layer(res)
    ratio = p_b / (1000.0 * G * (y_s - y_b))
    assert abs(ratio - 1.0) < 0.02, f"bottom-layer p / (rho g (y_s - y)) = {ratio:.4f}"


def test_still_tank_surface_flat_and_no_particle_through_a_wall(still):
    res, rec = still
    dx = res.case["particles"]["dx_m"]
    eta = surface_elevation(res, np.arange(0.05, 0.951, 0.05))
    assert eta.max() - eta.min() < dx / 2, f"surface elevations {eta.min():.4f}..{eta.max():.4f} m"
    assert max(rec.outside) == 0
    assert res.summary["wall_corrections"] == 0, "the safeguard had to put particles back"


def test_still_tank_at_rest_for_60_s(still):
    res, rec = still
    t = np.array(rec.t)
    assert t[-1] == pytest.approx(60.0)
    late = np.array(rec.vmax)[t >= 1.0].max() / np.sqrt(G * 0.5)
    assert late < 1e-3, f"max |v| / sqrt(gH) after 1 s = {late:.2e}"


# The same tank with the paper's scheme as published (symmetric gradient, Shao & Lo Laplacian,
# pressure solved on the walls), at the case's dx = 0.02 m.
@pytest.fixture(scope="module")
def still_paper(tmp_path_factory):
    return _run("still_tank_paper", tmp_path_factory.mktemp("still_paper"), tf=2.0)


def test_still_tank_paper_scheme_pressure_and_walls(still_paper):
    res, rec = still_paper
    ratio = _bottom_layer(res)[0] / (1000.0 * G * 0.5)
    assert abs(ratio - 1.0) < 0.03, f"bottom-layer p / (rho g H) = {ratio:.4f}"
    assert max(rec.outside) == 0


def test_still_tank_paper_scheme_velocity_regression_guard(still_paper):
    # Guards what the paper's scheme achieves (docs/validation.md: with the symmetric pressure
    # gradient the square lattice rearranges under the hydrostatic load): 6.36 % of sqrt(gH)
    # at dx = 0.02 m, the largest from 1 s to 2 s (measured 21 December 2026, `sphframe run
    # still_tank_paper --tf 2`; `python bench/scheme_numbers.py still_paper`); the bundled
    # still_tank meets 1e-3 (above).
    res, rec = still_paper
    t = np.array(rec.t)
    late = np.array(rec.vmax)[t >= 1.0].max() / np.sqrt(G * 0.5)
    assert late < 0.068, f"max |v| / sqrt(gH) after 1 s = {late:.4f}"


# ---------------------------------------------------------------- Martin & Moyce
# The default scheme, and the paper's at the fixed step it was validated with.
PAPER_MM = {"scheme.name": "paper", "time.step": "fixed", "time.dt_s": 2.5e-4}


# The default's summation-by-parts gradient lets the column collapse freely: 8.4 % at
# dx = 0.02 m (17 December 2026). The paper's scheme meets 10 % at this spacing through its
# start-up lag. (The plain projection's front leads the experiment by 13 %: a number on
# docs/validation.md, `python bench/scheme_numbers.py martin_moyce`, not a test.)
@pytest.mark.parametrize("over", [pytest.param({}, id="default"),
                                  pytest.param(PAPER_MM, id="paper")])
def test_martin_moyce_front(tmp_path, over):
    res, rec = _run("martin_moyce", tmp_path, dx=0.02, tf=0.35, **{k.replace(".", "__"): v
                                                                 for k, v in over.items()})
    blk = res.case["fluid"]["blocks"][0]
    a, H0 = blk["hi_m"][0] - blk["lo_m"][0], blk["hi_m"][1] - blk["lo_m"][1]
    T = np.array(rec.t) * np.sqrt(2 * G / a)
    Z = np.array(rec.front) / a
    ref = np.loadtxt(DATA / "martin_moyce_1952_n2_a2.25in.csv", delimiter=",", comments="#")
    sel = (ref[:, 0] >= 0.5) & (ref[:, 0] <= 2.5)
    assert sel.sum() >= 3 and T[-1] >= ref[sel, 0].max()
    Zs = np.interp(ref[sel, 0], T, Z)
    err = np.mean(np.abs(Zs - ref[sel, 1]) / ref[sel, 1])
    assert err < 0.10, f"mean relative error {err:.3f} against Martin & Moyce a = 2.25 in"
    # Ritter's frictionless front, x = a + 2 sqrt(g H0) t, is an upper bound at every time
    ideal = 1.0 + 2.0 * np.sqrt(G * H0) * np.array(rec.t) / a
    assert np.all(Z <= ideal), f"front ahead of the ideal by {np.max(Z - ideal):.3f} a"


# ---------------------------------------------------------------- the paper's dam break
def _dam_break_checks(res, rec, n_fluid):
    H, L, dx = 0.6, 3.22, res.case["particles"]["dx_m"]
    front = np.array(rec.front)
    hit = np.argmax(front >= L)
    assert front[hit] >= L, "the front never reached the far wall"
    t_star = rec.t[hit] * np.sqrt(G / H)
    assert 2.2 <= t_star <= 2.8, f"arrival at t sqrt(g/H) = {t_star:.3f}"
    # no particle left the tank or crossed a wall at any step, and the safeguard never found one
    # past the wall particles' centre line (dx/2 behind the wall surface)
    assert max(rec.outside) == 0
    tank = res.summary["boundaries"]["tank"]
    assert tank["deepest_penetration_over_dx"] < 0.5, tank
    # mass: no particle created or lost, no mass changed
    p = res.particles
    assert p.n_fluid == n_fluid
    assert np.all(p.mass[: p.n_fluid] == 1000.0 * dx ** 2)
    assert sorted(p.id[: p.n_fluid]) == list(range(p.n_fluid))


# The default scheme at dx = 0.02 m to t = 3 s: the collapse, the run-up on the far wall, the
# overturning wave, its plunge and the second impact on the left wall.
@pytest.fixture(scope="module")
def dam_break(tmp_path_factory):
    return _run("dam_break", tmp_path_factory.mktemp("dam"), dx=0.02, tf=3.0)


def test_dam_break_arrival_walls_and_mass(dam_break):
    res, rec = dam_break
    assert res.summary["status"] == "completed"
    assert res.summary["t_end_s"] == pytest.approx(3.0, abs=1e-9)
    _dam_break_checks(res, rec, 60 * 30)


def test_dam_break_energy_never_rises(dam_break):
    # kinetic + potential energy of the fluid: gravity only converts it, viscosity, the
    # impacts and the projection dissipate; a scheme that puts energy in fails here
    res, rec = dam_break
    e = res.summary["energy"]
    assert e["t_s"][-1] == pytest.approx(3.0) and len(e["t_s"]) >= 100
    assert e["max_E_over_E0"] <= 1.005, e["max_E_over_E0"]
    assert max(rec.energy) <= 1.005
    assert e["E_over_E0"][-1] < 0.9  # and it does lose energy in the impacts


def _buchner(res):
    """(t sqrt(g/H), p/(rho g H)) of the far-wall probe at y = 0.2 H (the case's "buchner")."""
    import xarray as xr

    with xr.open_dataset(res.out_dir / "gauges.nc") as ds:
        p = ds.pressure.sel(probe="buchner").values / (1000.0 * G * 0.6)
        return ds.time.values * np.sqrt(G / 0.6), p


def _reference_buchner():
    """Buchner (2002): (t sqrt(g/H), p/(rho g H)) at the far wall, y = 0.2 H."""
    return np.loadtxt(DATA / "buchner_2002_wall_pressure_y0.2H.csv", delimiter=",",
                      comments="#")


@pytest.mark.xfail(strict=True, reason="the default scheme's front is a tongue one or two "
                   "particles thick at dx = 0.02 m (and 0.01 m): the water reaches 0.2 H on "
                   "the far wall late, at t sqrt(g/H) = 3.15 (2.95 at dx = 0.01 m), where "
                   "Buchner's probe rises at 2.5-2.6 (docs/validation.md)")
def test_dam_break_wall_pressure_onset_is_buchners(dam_break):
    # onset: the first sample at or above 0.1 rho g H (the experiment: 0.15 at t* = 2.49)
    t, p = _buchner(dam_break[0])
    wet = np.flatnonzero(np.nan_to_num(p) >= 0.1)
    assert wet.size and 2.3 <= t[wet[0]] <= 2.7, t[wet[0]] if wet.size else None


@pytest.mark.xfail(strict=True, reason="at dx = 0.02 m the probe reads 0.30-0.49 rho g H over "
                   "4.2 < t* < 5 and swings by 0.2 between samples, where the experiment "
                   "holds 0.51-0.56 (docs/validation.md)")
def test_dam_break_wall_pressure_within_buchners_band(dam_break):
    # every sample over 3.5 < t* < 5 within the experiment's range over t* +- 0.25, +- 0.1
    t, p = _buchner(dam_break[0])
    ref = _reference_buchner()
    for ts, ps in zip(t[(t > 3.5) & (t < 5.0)], p[(t > 3.5) & (t < 5.0)]):
        near = ref[np.abs(ref[:, 0] - ts) <= 0.25, 1]
        assert near.min() - 0.1 <= ps <= near.max() + 0.1, (ts, ps, near.min(), near.max())


def test_dam_break_steps_at_dx_0_01(tmp_path):
    # The adaptive step: the dam break at dx = 0.01 m to t = 1.5 s (SPlisHSPlasH DFSPH,
    # CFL-limited: 1 650; the paper's scheme at 4e-4 s: 3 750). Measured 1 249 steps on
    # 25 December 2026 (`python bench/scheme_numbers.py dam_break_steps`, this run); 1 183 to
    # 1 296 across the changes of 18-21 December (docs/design/0005, 0006). At most 1 400:
    # 12 % above the measured, 8 % above the most seen; a step limit that halves the step
    # somewhere in the run fails it (2 000 did not).
    res, rec = _run("dam_break", tmp_path, dx=0.01, tf=1.5)
    assert res.summary["status"] == "completed"
    assert res.summary["t_end_s"] == pytest.approx(1.5, abs=1e-9)
    assert res.summary["steps"] <= 1400, res.summary["steps"]
    assert max(rec.outside) == 0 and max(rec.energy) <= 1.005


def test_dam_break_paper_scheme(tmp_path):
    res, rec = _run("dam_break_paper", tmp_path, dx=0.04)
    assert res.summary["t_end_s"] == pytest.approx(1.6, abs=1e-6)
    _dam_break_checks(res, rec, 30 * 15)


# ---------------------------------------------------------------- free fall
# A 0.4 m x 0.4 m block released in mid-air falls freely: v = -g t everywhere and no pressure
# (the reference is Newton). The paper's scheme does this exactly, and so does the default
# through its summation-by-parts correction (vertical speeds spread 3.1e-4 with the shipped
# regularisation, |P| <= 2.2 Pa), and so does the ppe scheme. (The plain projection's
# divergence, the adjoint of the corrected gradient, is not zero for a uniform velocity next to
# a free surface, so it builds up +-5 kPa and the block's speeds spread by 25 % after 0.1 s:
# numbers on docs/validation.md, `python bench/scheme_numbers.py free_fall`, not a test.)
FREE_FALL = {"fluid.blocks": [{"lo_m": [0.3, 0.5], "hi_m": [0.7, 0.9]}],
             "boundaries.tank.size_m": [1.0, 1.2], "fluid.initial_pressure": "zero"}


@pytest.mark.parametrize("over", [
    pytest.param({}, id="default"),
    pytest.param({"scheme.name": "paper", "time.step": "fixed", "time.dt_s": 5e-4}, id="paper"),
    pytest.param({"scheme.name": "ppe"}, id="ppe")])
def test_block_in_free_fall(tmp_path, over):
    t = 0.1
    res, _ = _run("still_tank", tmp_path, tf=t, **{k.replace(".", "__"): v
                                                   for k, v in {**FREE_FALL, **over}.items()})
    p = res.particles
    nf = p.n_fluid
    assert np.allclose(p.velocity[:nf, 1], -G * t, rtol=0.01)
    assert np.abs(p.velocity[:nf, 0]).max() < 0.01 * G * t
    assert np.abs(p.pressure[:nf]).max() < 0.01 * 1000.0 * G * 0.4


# ---------------------------------------------------------------- standing wave
# The still tank's first sloshing mode (1 m wide, 0.5 m deep, dx = 0.02 m), started from linear
# theory's velocity field at the instant of zero elevation, amplitude a = 0.01 m (ka = 0.03, so
# linear): the horizontal centroid of the fluid oscillates with the mode. Its period must be
# that of the dispersion relation w^2 = g k tanh(k d) (../shared/reference/README.md, "Linear
# waves") within 5 %, and it must keep more than 90 % of its amplitude from one period to the
# next (water's viscous damping takes about 1e-4 per period here). The wave flume (issue #11)
# needs both. Measured (docs/validation.md), each scheme at its own steps: the ppe scheme
# (consistent divergence) +0.7 % and 2 %; the default, with its summation-by-parts correction,
# +2.5 % and none measurable (21 December). The paper's scheme and the plain projection miss
# both; their numbers are on docs/validation.md (`python bench/standing_wave.py --schemes
# projection paper`), not tests.
class StandingWave:
    """Test plugin: starts mode 1 of a rectangular tank and records the fluid's centroid."""

    def __init__(self, width_m, depth_m, amplitude_m):
        self.L, self.d, self.a = width_m, depth_m, amplitude_m
        self.k = np.pi / width_m
        self.omega = np.sqrt(G * self.k * np.tanh(self.k * depth_m))
        self.t, self.xc = [], []

    @sphframe.hookimpl
    def sphframe_run_start(self, sim):
        # eta = a cos(kx) cos(wt) at wt = pi/2: eta = 0 and the potential flow at its fastest
        p = sim.particles
        nf, k = p.n_fluid, self.k
        x, y = p.position[:nf, 0], p.position[:nf, 1]
        amp = self.a * G * k / (self.omega * np.cosh(k * self.d))
        p.velocity[:nf, 0] = amp * np.cosh(k * y) * np.sin(k * x)
        p.velocity[:nf, 1] = -amp * np.sinh(k * y) * np.cos(k * x)

    @sphframe.hookimpl
    def sphframe_step_end(self, sim):
        p = sim.particles
        self.t.append(sim.t)
        self.xc.append(p.position[:p.n_fluid, 0].mean() - 0.5 * self.L)

    def period_and_decay(self):
        """(mean period between zero up-crossings [s], mean ratio of successive peaks)."""
        t, s = np.array(self.t), np.array(self.xc)
        up = np.flatnonzero((s[:-1] < 0.0) & (s[1:] >= 0.0))
        tz = t[up] - s[up] * (t[up + 1] - t[up]) / (s[up + 1] - s[up])
        period = float(np.diff(tz).mean())
        peaks = np.array([s[(t >= a) & (t < b)].max() for a, b in zip(tz[:-1], tz[1:])])
        return period, float(np.mean(peaks[1:] / peaks[:-1]))


@pytest.fixture(scope="module")
def standing_wave(tmp_path_factory):
    """scheme name -> its StandingWave record over 4.5 s (3.8 periods), each run once."""
    waves = {}

    def get(scheme):
        if scheme not in waves:
            wave = StandingWave(1.0, 0.5, 0.01)
            case = "still_tank_paper" if scheme == "paper" else "still_tank"
            sphframe.run(case, plugins=[wave], out=str(tmp_path_factory.mktemp(scheme)),
                         output__writers=[], output__progress=False, tf=4.5,
                         **({} if scheme in ("default", "paper") else {"scheme__name": scheme}))
            waves[scheme] = wave
        return waves[scheme]

    return get


@pytest.mark.parametrize("scheme", ["default", "ppe"])
def test_standing_wave_period_matches_linear_dispersion(standing_wave, scheme):
    wave = standing_wave(scheme)
    period, _ = wave.period_and_decay()
    assert period == pytest.approx(2.0 * np.pi / wave.omega, rel=0.05)


@pytest.mark.parametrize("scheme", ["default", "ppe"])
def test_standing_wave_keeps_its_amplitude(standing_wave, scheme):
    _, decay = standing_wave(scheme).period_and_decay()
    assert decay > 0.9


# ---------------------------------------------------------------- 3-D without a rewrite
def test_three_d_still_tank_holds_hydrostatic_pressure(tmp_path):
    # The core and the standard plugins are dimension-generic: a coarse 3-D tank runs through
    # the same code (the paper's scheme); after 0.05 s (100 steps) the bottom layer carries its
    # hydrostatic load rho g (H - z) within 6 % (measured +4.7 %, 21 December 2026) and the
    # fluid moves at under 5 % of sqrt(gH) (measured 3.4 %).
    import tomllib

    case = tomllib.loads((Path(__file__).parents[1] / "cases" / "still_tank_paper.toml")
                         .read_text())
    case["particles"].update(dim=3, dx_m=0.05)
    case["physics"] = {"gravity_m_s2": [0.0, 0.0, -G]}
    case["fluid"]["blocks"] = [{"lo_m": [0.0, 0.0, 0.0], "hi_m": [0.4, 0.4, 0.3]}]
    case["boundaries"]["tank"] = {"size_m": [0.4, 0.4, 0.5], "layers": 3,
                                  "origin_m": [0.0, 0.0, 0.0]}
    case["time"]["end_s"] = 0.05
    res, rec = _run(case, tmp_path)
    p = res.particles
    nf, dx = p.n_fluid, 0.05
    assert nf == 8 * 8 * 6
    z = p.position[:nf, 2]
    bottom = z < dx
    expected = (1000.0 * G * (0.3 - z[bottom])).mean()
    assert abs(p.pressure[:nf][bottom].mean() / expected - 1.0) < 0.06
    assert np.linalg.norm(p.velocity[:nf], axis=1).max() < 0.05 * np.sqrt(G * 0.3)
    assert max(rec.outside) == 0


def test_three_d_still_tank_bundled_configuration(tmp_path):
    # The bundled still_tank's configuration (corrected gradient, consistent Laplacian,
    # extrapolated walls, shifting) in 3-D: after 0.5 s the pressure is linear with depth and
    # vanishes on the surface particles' centres, dx/2 below H (where P = 0 is imposed; at this
    # coarse dx that is 8 % of H), within 3 % on every layer below the surface.
    import tomllib

    case = tomllib.loads((Path(__file__).parents[1] / "cases" / "still_tank.toml").read_text())
    dx, H = 0.05, 0.3
    case["particles"].update(dim=3, dx_m=dx)
    case["physics"] = {"gravity_m_s2": [0.0, 0.0, -G]}
    case["fluid"]["blocks"] = [{"lo_m": [0.0, 0.0, 0.0], "hi_m": [0.4, 0.4, H]}]
    case["boundaries"]["tank"].update(size_m=[0.4, 0.4, 0.5], origin_m=[0.0, 0.0, 0.0])
    case["time"]["end_s"] = 0.5
    res, rec = _run(case, tmp_path)
    p = res.particles
    nf = p.n_fluid
    z = p.position[:nf, 2]
    for layer in range(int(round(H / dx)) - 1):
        sel = np.abs(z - (layer + 0.5) * dx) < 0.4 * dx
        expected = 1000.0 * G * (H - dx / 2 - (layer + 0.5) * dx)
        ratio = p.pressure[:nf][sel].mean() / expected
        assert abs(ratio - 1.0) < 0.03, f"layer {layer}: p / expected = {ratio:.4f}"
    assert max(rec.outside) == 0
    assert np.linalg.norm(p.velocity[:nf], axis=1).max() < 0.05 * np.sqrt(G * H)
