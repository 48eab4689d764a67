"""Linear water-wave theory and gauge-record analysis, shared by the wavemaker, the plots, the
tests and the notebooks. Pure functions: numbers and numpy arrays in SI units, or xarray objects
in and out for gauge records (a ``DataArray`` over the dimension ``time`` [s]).

References: the dispersion relation omega^2 = g k tanh(k h); Biesel's piston transfer function
H/S = 2 (cosh 2kh - 1) / (sinh 2kh + 2kh) (Dean & Dalrymple 1991, Sec. 6.3); zero-crossing
analysis (IAHR 1989); the incident/reflected split of Goda & Suzuki (1976).
"""

from __future__ import annotations

import math

import numpy as np

#: standard gravity [m/s^2], the default of every function that needs g
G_M_S2 = 9.81


def wavenumber(omega_rad_s, depth_m: float, g: float = G_M_S2):
    """k [1/m] with omega^2 = g k tanh(k h), for angular frequencies ``omega_rad_s`` [rad/s]
    (scalar or array; 0 gives 0), by Newton's method from Fenton & McKee's explicit guess."""
    w = np.asarray(omega_rad_s, dtype=float)
    k0 = w * w / g
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(w > 0, k0 / np.tanh((k0 * depth_m) ** 0.75) ** (2 / 3), 0.0)
        for _ in range(30):
            t = np.tanh(k * depth_m)
            f = g * k * t - w * w
            df = g * t + g * k * depth_m * (1.0 - t * t)
            k = np.where(w > 0, k - f / np.where(df > 0, df, 1.0), 0.0)
    return float(k) if np.ndim(k) == 0 else k


def wavelength(period_s: float, depth_m: float, g: float = G_M_S2) -> float:
    """L = 2 pi / k [m] of a linear wave of period ``period_s`` [s] in depth ``depth_m``."""
    return 2.0 * math.pi / wavenumber(2.0 * math.pi / period_s, depth_m, g)


def celerity(period_s: float, depth_m: float, g: float = G_M_S2) -> float:
    """Phase speed c = L / T [m/s]."""
    return wavelength(period_s, depth_m, g) / period_s


def group_velocity(period_s: float, depth_m: float, g: float = G_M_S2) -> float:
    """c_g = c/2 (1 + 2kh / sinh 2kh) [m/s]."""
    k = wavenumber(2.0 * math.pi / period_s, depth_m, g)
    kh2 = 2.0 * k * depth_m
    return 0.5 * celerity(period_s, depth_m, g) * (1.0 + kh2 / math.sinh(kh2))


def biesel_height_over_stroke(period_s, depth_m: float, g: float = G_M_S2):
    """Piston wavemaker transfer function H/S [-] (first order, far field): the wave height
    over the full stroke S (the paddle moving between -S/2 and +S/2)."""
    omega = 2.0 * np.pi / np.asarray(period_s, dtype=float)
    kh2 = np.minimum(2.0 * np.asarray(wavenumber(omega, depth_m, g)) * depth_m, 600.0)
    # deep water (2kh -> inf): H/S -> 2; the cap keeps cosh and sinh finite
    out = 2.0 * (np.cosh(kh2) - 1.0) / (np.sinh(kh2) + kh2)
    return float(out) if out.ndim == 0 else out


def piston_stroke(wave_height_m: float, period_s: float, depth_m: float,
                  g: float = G_M_S2) -> float:
    """The full stroke S [m] that makes waves of height ``wave_height_m`` (Biesel)."""
    return wave_height_m / float(biesel_height_over_stroke(period_s, depth_m, g))


def linear_elevation(t_s, paddle_x_m, x_m, depth_m: float, g: float = G_M_S2,
                     pad_factor: int = 4):
    """Linear-theory surface elevation eta(t) [m] at distances ``x_m`` (scalar or list) [m]
    from a piston's rest position, for the paddle displacement ``paddle_x_m`` [m] sampled at
    uniform times ``t_s`` [s] (from rest).

    Each frequency of the paddle's velocity U(omega) makes a progressive wave of amplitude
    (H/S)(omega) U(omega) / omega in phase with the paddle velocity at the paddle, travelling
    as exp(i (omega t - k(omega) x)); the evanescent near field is left out, so it holds from
    a few depths from the paddle. The record is zero-padded ``pad_factor`` times so that waves
    do not wrap around within it. Returns an array (len(t),) or (len(t), len(x))."""
    t = np.asarray(t_s, dtype=float)
    X = np.asarray(paddle_x_m, dtype=float) - float(np.asarray(paddle_x_m)[0])
    dt = float(t[1] - t[0])
    n = len(t) * pad_factor
    # the displacement's transform; U = i omega X, so U / omega = i X
    Xf = np.fft.rfft(X, n)
    omega = 2.0 * np.pi * np.fft.rfftfreq(n, dt)
    hs = np.zeros_like(omega)
    hs[1:] = biesel_height_over_stroke(2.0 * np.pi / omega[1:], depth_m, g)
    k = wavenumber(omega, depth_m, g)
    xs = np.atleast_1d(np.asarray(x_m, dtype=float))
    out = np.empty((len(t), len(xs)))
    for j, x in enumerate(xs):
        # amplitude (H/S) |U|/omega = (H/S) |X|... with the phase of U: i X
        eta_f = hs * 1j * Xf * np.exp(-1j * k * x)
        out[:, j] = np.fft.irfft(eta_f, n)[: len(t)]
    return out[:, 0] if np.ndim(x_m) == 0 else out


def zero_crossings(eta, direction: str = "up"):
    """Times [s] where the record ``eta`` (a DataArray over ``time``, mean removed by the
    caller if needed) crosses zero upward (``"up"``) or downward, linearly interpolated."""
    t = np.asarray(eta["time"], dtype=float)
    y = np.asarray(eta, dtype=float)
    s = np.sign(y)
    idx = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0)) if direction == "up" else \
        np.flatnonzero((s[:-1] > 0) & (s[1:] <= 0))
    return t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])


def zero_crossing_waves(eta, direction: str = "up"):
    """The individual waves of a record by zero crossings: an ``xarray.Dataset`` over the
    dimension ``wave`` with ``start`` [s], ``period`` [s] and ``height`` [m] (crest to trough
    between successive crossings). ``eta``: a DataArray over ``time`` [m]."""
    import xarray as xr

    tc = zero_crossings(eta, direction)
    t = np.asarray(eta["time"], dtype=float)
    y = np.asarray(eta, dtype=float)
    heights = []
    for a, b in zip(tc[:-1], tc[1:]):
        sel = (t >= a) & (t <= b)
        heights.append(float(y[sel].max() - y[sel].min()) if sel.any() else np.nan)
    ds = xr.Dataset(
        {"period": ("wave", np.diff(tc)), "height": ("wave", np.asarray(heights))},
        coords={"start": ("wave", tc[:-1])})
    ds["period"].attrs.update(units="s", long_name="zero-crossing period")
    ds["height"].attrs.update(units="m", long_name="zero-crossing wave height")
    ds["start"].attrs.update(units="s", long_name="time of the wave's first zero crossing")
    return ds


def wave_celerity(eta_a, eta_b, distance_m: float, direction: str = "up") -> float:
    """Celerity [m/s] from two gauges ``distance_m`` [m] apart (b downstream of a), less than
    a wavelength apart (so that a crossing at b is the one that passed a before it): the
    distance over the median delay between each zero crossing of a and the first of b
    after it."""
    ta, tb = zero_crossings(eta_a, direction), zero_crossings(eta_b, direction)
    delays = []
    for t in ta:
        later = tb[tb > t]
        if len(later):
            delays.append(later[0] - t)
    if not delays:
        raise ValueError("no matching zero crossings at the two gauges")
    return distance_m / float(np.median(delays))


def phase_celerity(eta, period_s: float, guess_m_s: float | None = None) -> float:
    """Celerity [m/s] of a regular wave from the phase of its frequency along several gauges:
    ``eta`` a DataArray over (``time``, ``gauge``) with the coordinate ``gauge_x`` [m] (as
    ``gauges.nc`` gives it), over a window the caller chooses (whole periods are taken from
    its start). The phase of each gauge's Fourier component at 2 pi / ``period_s``, unwrapped
    along x, is fitted by a straight line, -k x + phi_0, and c = omega / k. Less noisy than
    zero-crossing delays between neighbouring gauges: it uses every sample of every gauge.
    A reflected wave of relative amplitude R puts a ripple of period L/2 and size about R on
    the phase: gauges spanning a wavelength or more average it out (within 1 % at R = 0.1
    over 1.6 wavelengths). Unwrapping needs neighbouring gauges less than half a wavelength
    apart; with a ``guess_m_s`` [m/s] (linear theory's celerity, say) the phase is unwrapped
    relative to the guess's, so gauges may be further apart as long as the guess's phase is
    within half a period of the wave's at every gauge."""
    omega = 2.0 * np.pi / period_s
    t = np.asarray(eta["time"], dtype=float)
    # N samples dt apart stand for N dt of record: n whole periods are the first n T / dt
    dt = (t[-1] - t[0]) / (t.size - 1) if t.size > 1 else 0.0
    n = int(np.floor(t.size * dt / period_s + 1e-6))
    if n < 1 or eta.sizes.get("gauge", 0) < 2:
        raise ValueError("phase_celerity needs a whole period at two gauges or more")
    keep = np.arange(t.size) < int(round(n * period_s / dt))
    x = np.asarray(eta["gauge_x"], dtype=float)
    order = np.argsort(x)
    y = np.asarray(eta.transpose("time", "gauge"), dtype=float)[keep][:, order]
    y = y - y.mean(axis=0)
    k0 = omega / guess_m_s if guess_m_s else 0.0
    spectrum = (np.exp(-1j * omega * t[keep]) @ y) * np.exp(1j * k0 * x[order])
    k = k0 - np.polyfit(x[order], np.unwrap(np.angle(spectrum)), 1)[0]
    if not k > 0.0:
        raise ValueError("the phase does not advance along the gauges: no wave travels "
                         "towards larger x")
    return float(omega / k)


def incident_reflected(eta_1, eta_2, spacing_m: float, depth_m: float, g: float = G_M_S2,
                       band=(0.5, 2.0), celerity_m_s: float | None = None):
    """Goda & Suzuki (1976): split two gauge records ``spacing_m`` [m] apart (gauge 2
    downstream) into incident and reflected wave trains. Returns an ``xarray.Dataset`` with the
    incident and reflected amplitude spectra and the reflection coefficient
    ``Kr = sqrt(E_r / E_i)`` over the frequencies within ``band`` times the peak frequency,
    away from the singular spacings (k dx = n pi). The wavenumbers are linear theory's for
    ``depth_m``; with ``celerity_m_s`` [m/s] (e.g. measured by :func:`wave_celerity`) they are
    ``2 pi f / celerity`` instead: a simulation whose waves are a few per cent slow would
    otherwise put the phase error between the gauges into the split."""
    import xarray as xr

    t = np.asarray(eta_1["time"], dtype=float)
    dt = float(t[1] - t[0])
    a1 = np.fft.rfft(np.asarray(eta_1, dtype=float) - float(np.mean(eta_1)))
    a2 = np.fft.rfft(np.asarray(eta_2, dtype=float) - float(np.mean(eta_2)))
    f = np.fft.rfftfreq(len(t), dt)
    k = (wavenumber(2.0 * np.pi * f, depth_m, g) if celerity_m_s is None
         else 2.0 * np.pi * f / float(celerity_m_s))
    kd = k * spacing_m
    s = np.sin(kd)
    ok = np.abs(s) > 0.1   # k dx away from multiples of pi (Goda & Suzuki's condition)
    ai = np.zeros_like(a1)
    ar = np.zeros_like(a1)
    # eta_1 = A_i + A_r, eta_2 = A_i e^{-ikd} + A_r e^{ikd}
    ai[ok] = (a2[ok] - a1[ok] * np.exp(1j * kd[ok])) / (-2j * s[ok])
    ar[ok] = (a1[ok] * np.exp(-1j * kd[ok]) - a2[ok]) / (-2j * s[ok])
    peak = f[1:][np.argmax(np.abs(a1[1:]))]
    sel = ok & (f >= band[0] * peak) & (f <= band[1] * peak)
    ei, er = float(np.sum(np.abs(ai[sel]) ** 2)), float(np.sum(np.abs(ar[sel]) ** 2))
    ds = xr.Dataset({"incident": ("frequency", np.abs(ai) * 2 / len(t)),
                     "reflected": ("frequency", np.abs(ar) * 2 / len(t))},
                    coords={"frequency": f})
    ds["frequency"].attrs.update(units="Hz")
    ds["incident"].attrs.update(units="m", long_name="incident amplitude spectrum")
    ds["reflected"].attrs.update(units="m", long_name="reflected amplitude spectrum")
    ds.attrs["reflection_coefficient"] = math.sqrt(er / ei) if ei > 0 else float("nan")
    ds.attrs["peak_frequency_Hz"] = float(peak)
    return ds
