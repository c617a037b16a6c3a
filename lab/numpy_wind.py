"""The wind of the NumPy oracle (``lab.numpy_model``): mean wind, the Dryden turbulence's
exact discretisation and 1-cosine gusts, restated in float64 NumPy from the documentation of
``fpid_jax.wind``, one ``(B,)`` row per scalar component."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fpid_jax.fan import CORE_B, SPREAD_S
from fpid_jax.wind import V_MIN_MPS

__all__ = ["WindInit", "jet_factor_numpy", "wind_init_numpy"]

# Constants of fpid_jax.wind, restated from its documentation.
_C1 = math.sqrt(1.5)
_C2 = (1.0 - math.sqrt(3.0)) / math.sqrt(2.0)
_H_MAX = 30.0
_TINY2 = 1e-12


class WindInit(NamedTuple):
    """Initial wind state of every flight.

    Attributes:
      turb: (5, B) normalised Dryden states ``[x_u, z1_v, z2_v, z1_w, z2_w]``.
      start: (G, B) s, gust start times (the flight duration for unused slots).
      amplitude: (G, B) m/s, gust peaks (0 for unused slots).
    """

    turb: np.ndarray
    start: np.ndarray
    amplitude: np.ndarray


def _sinh_rem(h):
    """(sinh h - h) / h^3 for h >= 0 (series below 1, as fpid_jax.wind)."""
    small = h < 1.0
    hs = np.where(small, 1.0, h)
    direct = (np.sinh(hs) - hs) / hs**3
    h2 = h * h
    series = 0.0
    for k in range(8, 0, -1):
        series = series * h2 + 1.0 / math.factorial(2 * k + 1)
    return np.where(small, series, direct)


def _dryden2(h):
    """Exact transition ``a [[1, 0], [h, 1]]`` and Cholesky factor entries of the v/w filter."""
    a = np.exp(-h)
    hc = np.minimum(h, _H_MAX)
    ac = np.exp(-hc)
    q = _sinh_rem(hc)
    sinhc = 1.0 + hc * hc * q
    l11 = np.sqrt(2.0 * ac * hc * sinhc)
    q12 = ac * hc * (hc * hc * q - np.expm1(-hc))
    l21 = q12 / l11
    l22 = np.sqrt(ac * hc**3 * q * (2.0 + hc * hc * q) / (2.0 * sinhc))
    return a, l11, l21, l22


def _norm_safe(n2):
    zero = n2 < _TINY2
    return np.where(zero, 0.0, np.sqrt(np.where(zero, 1.0, n2))), zero


class _Wind:
    """Per-flight wind constants and the step of fpid_jax.wind (exact discretisation)."""

    def __init__(self, P, dt):
        mean, sigma, length = P.wind_mean, P.wind_turb_sigma, P.wind_turb_length  # (3, B)
        self.mean, self.sigma = mean, sigma
        speed, _ = _norm_safe(mean[0] * mean[0] + mean[1] * mean[1] + mean[2] * mean[2])
        h = dt * np.maximum(speed, V_MIN_MPS) / length  # (3, B)
        n, zero = _norm_safe(mean[0] * mean[0] + mean[1] * mean[1])
        n_safe = np.where(zero, 1.0, n)
        self.c = np.where(zero, 1.0, mean[0] / n_safe)
        self.s = np.where(zero, 0.0, mean[1] / n_safe)
        self.a_u = np.exp(-h[0])
        self.g_u = np.sqrt(-np.expm1(-2.0 * h[0]))
        self.h_vw = h[1:]
        self.a_vw, self.l11, self.l21, self.l22 = _dryden2(h[1:])
        self.turb_on = bool(np.any(sigma != 0.0))
        self.peak = P.wind_gust_peak
        self.duration, self.direction = P.wind_gust_duration, P.wind_gust_direction
        self.rate = P.wind_gust_rate

    def step(self, turb, start, amp, noise, t):
        """Wind (3, B) at ``t`` and the turbulence state (5, B) at ``t + dt``."""
        if self.turb_on:
            x = turb
            yu = x[0]
            yv = _C1 * x[1] + _C2 * x[2]
            yw = _C1 * x[3] + _C2 * x[4]
            su, sv, sw = self.sigma[0] * yu, self.sigma[1] * yv, self.sigma[2] * yw
            turb_w = (self.c * su - self.s * sv, self.s * su + self.c * sv, sw)
            new = np.empty_like(x)
            new[0] = self.a_u * x[0] + self.g_u * noise[0]
            for i, (j1, j2) in enumerate(((1, 2), (3, 4))):
                a, h = self.a_vw[i], self.h_vw[i]
                z1, z2 = x[j1], x[j2]
                new[j1] = a * z1 + self.l11[i] * noise[j1]
                new[j2] = (a * h * z1 + a * z2) + (
                    self.l21[i] * noise[j1] + self.l22[i] * noise[j2]
                )
        else:
            turb_w, new = (0.0, 0.0, 0.0), turb
        T = self.duration
        pos = T > 0
        phase = (t - start) / np.where(pos, T, 1.0)  # (G, B)
        active = pos & (phase >= 0.0) & (phase <= 1.0)
        val = 0.5 * amp * (1.0 - np.cos((2.0 * math.pi) * phase))
        gust = np.sum(np.where(active, val, 0.0), axis=0)
        wind = [self.mean[i] + turb_w[i] + gust * self.direction[i] for i in range(3)]
        return np.stack(wind), new


def wind_init_numpy(P, rng, duration, max_gusts) -> WindInit:
    """Stationary initial turbulence and a Poisson gust schedule, as fpid_jax.wind.wind_init,
    from a NumPy generator; exactly calm (zeros, no gusts) when there is no turbulence and
    no gust anywhere in the batch."""
    B = P.B
    if not np.any(P.wind_turb_sigma != 0.0) and not np.any(P.wind_gust_peak != 0.0):
        return WindInit(
            np.zeros((5, B)), np.full((max_gusts, B), float(duration)), np.zeros((max_gusts, B))
        )
    n = rng.standard_normal((5, B))
    turb = np.stack([n[0], n[1], 0.5 * (n[1] + n[2]), n[3], 0.5 * (n[3] + n[4])])
    arrivals = np.cumsum(rng.standard_exponential((max_gusts, B)), axis=0)
    rate = P.wind_gust_rate
    pos = rate > 0
    start = arrivals / np.where(pos, rate, 1.0)
    used = pos & (start < duration)
    amp = P.wind_gust_peak * (0.5 + 0.5 * rng.random((max_gusts, B)))
    return WindInit(turb, np.where(used, start, float(duration)), np.where(used, amp, 0.0))


def jet_factor_numpy(P, pos):
    """(B,) the round jet's mean speed at ``pos`` (3, B) over its exit speed, restated from
    ``fpid_jax.fan``: ``x`` along the axis from the exit, ``r`` from the axis,
    ``xi = max(x, B D)``, ``(B D / xi) exp(-ln 2 (r / (S xi))^2)``, 0 for ``x <= 0``."""
    d = pos - P.jet_exit
    x = np.sum(d * P.jet_axis, axis=0)
    r2 = np.maximum(np.sum(d * d, axis=0) - x * x, 0.0)
    core = CORE_B * P.jet_diameter
    xi = np.maximum(x, core)
    return np.where(x > 0, core / xi * np.exp(-math.log(2.0) * r2 / (SPREAD_S * xi) ** 2), 0.0)
