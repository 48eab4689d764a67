"""Paddle signals: the displacement X(t) [m] of a wavemaker from its rest position, with its
velocity and acceleration, continuous in position and velocity.

* :class:`Regular` — first-order waves of a target height and period: the stroke from
  Biesel's transfer function, ramped in over a number of periods by 0.5 (1 - cos(pi t/T_r)).
* :class:`Composed` — segments of sinusoids, each ``cycles`` periods of ``period_s`` with a full
  stroke ``stroke_m``, one after another, under the cosine ramp of :class:`Regular` over the
  first ``ramp_s`` and its mirror image over the last ``ramp_s`` (from rest and back to rest:
  an impulsive start would need an infinite acceleration, and a 0.1 s bridge from rest to
  the paper's first segment took 7.5 m/s^2, which threw the water up the paddle). Each
  junction between segments is bridged over ``blend_s`` by the cubic that matches position
  and velocity on both sides, so the paddle never jumps in velocity.
* :class:`Table` — a time series (t, X) interpolated by a cubic spline; held at its first
  value before it and at its last after it.
"""

from __future__ import annotations

import math

import numpy as np

from sphframe.analysis import piston_stroke


class Signal:
    """X(t) [m], V(t) [m/s], A(t) [m/s^2] of a paddle; ``max_speed`` [m/s] over the signal."""

    max_speed = 0.0

    def state(self, t: float) -> tuple[float, float, float]:
        raise NotImplementedError


def _ramp(t, t_ramp):
    """r(t) = 0.5 (1 - cos(pi t / t_ramp)) up to t_ramp, then 1, with r' and r''."""
    if t_ramp <= 0.0 or t >= t_ramp:
        return 1.0, 0.0, 0.0
    a = math.pi / t_ramp
    return 0.5 * (1.0 - math.cos(a * t)), 0.5 * a * math.sin(a * t), 0.5 * a * a * math.cos(a * t)


class Regular(Signal):
    """X = (S/2) r(t) sin(omega t), S = H / (H/S)_Biesel (first-order piston theory)."""

    def __init__(self, wave_height_m, period_s, ramp_periods, depth_m):
        self.stroke_m = piston_stroke(wave_height_m, period_s, depth_m)
        self.omega = 2.0 * math.pi / period_s
        self.t_ramp = ramp_periods * period_s
        self.max_speed = 0.5 * self.stroke_m * self.omega * 1.2   # the ramp's overshoot

    def state(self, t):
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        a, w = 0.5 * self.stroke_m, self.omega
        r, dr, ddr = _ramp(t, self.t_ramp)
        s, c = math.sin(w * t), math.cos(w * t)
        return (a * r * s, a * (dr * s + r * w * c),
                a * (ddr * s + 2.0 * dr * w * c - r * w * w * s))


def _hermite(t, t0, t1, x0, v0, x1, v1):
    """The cubic through (t0, x0, v0) and (t1, x1, v1): its value, slope and curvature at t."""
    h = t1 - t0
    s = (t - t0) / h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    e00, e10, e01, e11 = 12 * s - 6, 6 * s - 4, -12 * s + 6, 6 * s - 2
    x = h00 * x0 + h10 * h * v0 + h01 * x1 + h11 * h * v1
    v = (d00 * x0 + d10 * h * v0 + d01 * x1 + d11 * h * v1) / h
    a = (e00 * x0 + e10 * h * v0 + e01 * x1 + e11 * h * v1) / (h * h)
    return x, v, a


class Composed(Signal):
    """Sinusoid segments one after another, ramped in and out, bridged at each junction."""

    def __init__(self, segments, blend_s, ramp_s):
        self.segments = []   # (t_start, t_end, amplitude, omega)
        t = 0.0
        for seg in segments:
            period = seg["period_s"]
            end = t + seg["cycles"] * period
            self.segments.append((t, end, 0.5 * seg["stroke_m"], 2.0 * math.pi / period))
            t = end
        self.t_end = t
        self.blend = blend_s
        self.ramp = ramp_s
        self.stroke_m = max(2.0 * a for _, _, a, _ in self.segments)   # the largest
        self.max_speed = 1.5 * max(a * w for _, _, a, w in self.segments)

    def _sines(self, t):
        """The segments' sinusoids alone (0 outside them)."""
        if t <= 0.0 or t >= self.t_end:
            return 0.0, 0.0, 0.0
        for t0, t1, a, w in self.segments:
            if t < t1:
                p = w * (t - t0)
                return a * math.sin(p), a * w * math.cos(p), -a * w * w * math.sin(p)
        return 0.0, 0.0, 0.0

    def _bridged(self, t):
        b = self.blend
        for k, (t0, t1, _, _) in enumerate(self.segments[:-1]):
            lo, hi = t1 - 0.5 * b, t1 + 0.5 * b
            if b > 0.0 and lo <= t < hi:
                x0, v0, _ = self._sines(lo)
                x1, v1, _ = self._sines(hi)
                return _hermite(t, lo, hi, x0, v0, x1, v1)
        return self._sines(t)

    def state(self, t):
        if t <= 0.0 or t >= self.t_end:
            return 0.0, 0.0, 0.0
        x, v, a = self._bridged(t)
        # the envelope: up over the first ramp_s, down over the last (mirror image)
        if t < self.ramp:
            r, dr, ddr = _ramp(t, self.ramp)
        elif t > self.t_end - self.ramp:
            r, dr, ddr = _ramp(self.t_end - t, self.ramp)
            dr = -dr
        else:
            return x, v, a
        return r * x, dr * x + r * v, ddr * x + 2.0 * dr * v + r * a


class Table(Signal):
    """X(t) from samples, by a cubic spline (C2); constant outside the samples."""

    def __init__(self, t, x):
        from scipy.interpolate import CubicSpline

        self.t0, self.t1 = float(t[0]), float(t[-1])
        self.stroke_m = float(np.max(x) - np.min(x))
        self.spline = CubicSpline(t, x)
        self.d1, self.d2 = self.spline.derivative(1), self.spline.derivative(2)
        fine = np.linspace(self.t0, self.t1, 20 * len(t))
        self.max_speed = float(np.abs(self.d1(fine)).max())

    def state(self, t):
        if t <= self.t0:
            return float(self.spline(self.t0)), 0.0, 0.0
        if t >= self.t1:
            return float(self.spline(self.t1)), 0.0, 0.0
        return float(self.spline(t)), float(self.d1(t)), float(self.d2(t))
