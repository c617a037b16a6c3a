"""Seeded wind field for one flight: mean wind + Dryden turbulence + 1-cosine gusts.

Everything is written for ONE flight (batch with ``jax.vmap``), except that
:func:`wind_series` and :func:`gust_speed` also take many flights at once on trailing axes
(components and gust slots on the leading axes), as the simulator calls them. All functions
are pure, work under ``jit``/``vmap``/``grad`` and keep the dtype of the parameters
(float32 or float64; Python-scalar constants only, which never promote).

Frames and units: world frame, z up; velocities in m/s, lengths in m, times in s.

Turbulence (MIL-F-8785C Dryden, Taylor frozen turbulence advected by the mean
wind at ``V = max(|mean|, V_MIN_MPS)``, time scales ``T_i = L_i / V``). Each
component has variance exactly ``sigma_i**2``; the PSDs are one-sided in
``omega`` (variance = integral over ``omega`` from 0 to inf):

* u (longitudinal): ``Phi_u = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u omega / V)^2)``,
  ``R_u(tau) = sigma_u^2 exp(-tau / T_u)``.
* v, w: ``H(s) = sigma sqrt(L / (pi V)) (1 + sqrt(3) T s) / (1 + T s)^2``, i.e.
  ``Phi = sigma^2 (L / (pi V)) (1 + 3 x^2) / (1 + x^2)^2``,
  ``x = L omega / V``, and
  ``R(tau) = sigma^2 (1 - tau / (2 T)) exp(-tau / T)``.

The filters are kept in a normalised, dimensionless form and ``sigma`` multiplies
the output, so ``sigma = 0`` gives exactly zero turbulence. With ``r = tau / T``:

* u: one Ornstein-Uhlenbeck state ``x`` with unit variance, ``R_x = exp(-r)``.
* v, w: two states ``z1' = (-z1 + sqrt(2) xi) / T``, ``z2' = (z1 - z2) / T``
  (``xi`` unit white noise in units of ``T``), stationary covariance
  ``P = [[1, 1/2], [1/2, 1/2]]``; output ``y = C1 z1 + C2 z2`` with
  ``C1 = sqrt(3/2)``, ``C2 = (1 - sqrt(3)) / sqrt(2)`` gives ``Var y = 1`` and
  ``R_y = (1 - r/2) exp(-r)``.

Both are discretised exactly (no Euler): with ``h = dt / T`` and ``a = exp(-h)``,
``x+ = a x + sqrt(1 - a^2) n`` and ``z+ = a [[1, 0], [h, 1]] z + L n`` where ``L``
is the closed-form Cholesky factor of the exact step covariance
``Q = P - Phi P Phi^T`` (``det Q = a^2 (sinh^2 h - h^2)``), evaluated with a
series for small ``h`` so float32 is accurate down to ``h ~ 1e-6``. The step
covariance of a 2-state filter has full rank, so each step takes
``N_WIND_NOISE = 5`` standard normals ``[n_u, n_v1, n_v2, n_w1, n_w2]``.

Gusts: a Poisson process of 1-cosine gusts along ``gust_direction``, drawn once
per flight by :func:`wind_init` (first ``max_gusts`` arrivals kept).

Caveat: the advection speed uses the mean wind only (vehicle near hover); the
vehicle's own ground speed is not added to the frozen-field sweep speed.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .fastmath import sin_reduced

Array = jax.Array

__all__ = [
    "N_WIND_NOISE",
    "PAPER_ALTITUDE_M",
    "PAPER_GUST_DURATION_S",
    "PAPER_GUST_PEAK_MPS",
    "PAPER_GUST_RATE_HZ",
    "PAPER_MEAN_WIND_MPS",
    "PAPER_TURB_SIGMA_U_MPS",
    "V_MIN_MPS",
    "GustSchedule",
    "WindParams",
    "WindState",
    "dryden_low_altitude",
    "gust_speed",
    "no_wind",
    "calm",
    "paper_wind",
    "wind_init",
    "wind_series",
    "wind_step",
]

N_WIND_NOISE = 5  # normals per step: 1 (u) + 2 (v) + 2 (w); an exact 2-state step needs 2
V_MIN_MPS = 0.5  # m/s, floor on the advection speed (keeps T = L / V finite in calm air)

# Paper-like preset (indoor fan-induced wind, "maximum wind speed is 4.5 m/s"):
# mean 2.0 + gust peak 2.0 + ~1 sigma_u (0.5) of turbulence = 4.5 m/s.
PAPER_MEAN_WIND_MPS = 2.0  # m/s along +x
PAPER_ALTITUDE_M = 1.0  # m; below 10 ft, so the Dryden formulas use the 10 ft clamp
PAPER_TURB_SIGMA_U_MPS = 0.5  # m/s; Dryden sigmas at 1 m are rescaled so sigma_u is this
PAPER_GUST_PEAK_MPS = 2.0  # m/s, largest 1-cosine gust amplitude
PAPER_GUST_RATE_HZ = 1.0 / 15.0  # 1/s, one gust every 15 s on average
PAPER_GUST_DURATION_S = 2.0  # s, duration of each gust

_FT = 0.3048  # m per ft
_C1 = math.sqrt(1.5)  # v/w output weight on z1
_C2 = (1.0 - math.sqrt(3.0)) / math.sqrt(2.0)  # v/w output weight on z2
_H_MAX = 30.0  # clamp of h = dt/T inside the noise gains (error ~ exp(-60))
_TINY2 = 1e-12  # (m/s)^2; horizontal mean wind below 1e-6 m/s counts as zero


class WindParams(NamedTuple):
    """Wind parameters of one flight (all float leaves; sweep or differentiate any).

    Attributes:
        mean: ``(3,)`` m/s. Mean wind, world frame (x, y, z up).
        turb_sigma: ``(3,)`` m/s. Std of turbulence (u along the horizontal mean
            wind, v horizontal to its left, w vertical); 0 disables.
        turb_length: ``(3,)`` m. Dryden scale lengths ``L_u, L_v, L_w`` (> 0).
        gust_peak: ``()`` m/s. Largest 1-cosine gust amplitude (0 disables gusts).
        gust_rate: ``()`` 1/s. Mean number of gusts per second (>= 0).
        gust_duration: ``()`` s. Duration of each 1-cosine gust (> 0 to have gusts).
        gust_direction: ``(3,)`` unit vector, world frame; gusts blow along it.
        jet: None for a wind uniform in space, or a :class:`fpid_jax.fan.FanJet`: the wind
            above is then the fan's exit air, scaled at the vehicle by the jet's profile
            (``fpid_jax.fan.jet_factor``); None or not changes the program.
    """

    mean: Array  # (3,) m/s, mean wind, world frame
    turb_sigma: Array  # (3,) m/s, std of u (along mean), v (lateral), w (vertical)
    turb_length: Array  # (3,) m, Dryden scale lengths L_u, L_v, L_w
    gust_peak: Array  # () m/s, largest gust amplitude (0 disables)
    gust_rate: Array  # () 1/s, mean number of gusts per second
    gust_duration: Array  # () s, duration of each gust
    gust_direction: Array  # (3,) unit vector, world frame
    jet: object = None  # None (uniform) or fpid_jax.fan.FanJet


class GustSchedule(NamedTuple):
    """Discrete gusts of one flight, ``G = max_gusts`` slots.

    Attributes:
        start: ``(G,)`` s. Start time of each gust (flight duration for unused slots).
        amplitude: ``(G,)`` m/s. Peak of each gust (0 for unused slots).
    """

    start: Array  # (G,) s, gust start times
    amplitude: Array  # (G,) m/s, gust peaks (0 for unused slots)


class WindState(NamedTuple):
    """Wind state of one flight.

    Attributes:
        turb: ``(5,)`` dimensionless normalised Dryden states
            ``[x_u, z1_v, z2_v, z1_w, z2_w]`` (see module docstring; turbulence in
            m/s is ``sigma`` times the filter outputs).
        gusts: the flight's :class:`GustSchedule`.
    """

    turb: Array  # (5,) dimensionless, [x_u, z1_v, z2_v, z1_w, z2_w]
    gusts: GustSchedule  # gust schedule drawn at init


def no_wind(dtype=jnp.float32) -> WindParams:
    """Calm air: zero mean, sigma 0, gust peak and rate 0 (lengths 1 m, duration 1 s).

    Args:
        dtype: float dtype of all leaves.

    Returns:
        :class:`WindParams` that make :func:`wind_step` return exactly zero wind.
    """
    z3 = jnp.zeros(3, dtype)
    zero = jnp.zeros((), dtype)
    return WindParams(
        z3,
        z3,
        jnp.ones(3, dtype),
        zero,
        zero,
        jnp.ones((), dtype),
        jnp.asarray([1.0, 0.0, 0.0], dtype),
    )


def calm(params: WindParams) -> WindParams:
    """The same wind model with no air moving: zero mean, turbulence and gusts (a jet keeps
    its place), so a calm flight and a windy one batch together and the calm one flies
    exactly as in :func:`no_wind`."""
    jet = params.jet
    if jet is not None:  # no air, no buffeting
        jet = jet._replace(jitter=jnp.zeros_like(jet.jitter))
    return params._replace(
        mean=jnp.zeros_like(params.mean),
        turb_sigma=jnp.zeros_like(params.turb_sigma),
        gust_peak=jnp.zeros_like(params.gust_peak),
        jet=jet,
    )


def dryden_low_altitude(altitude_m, wind20_mps, dtype=jnp.float32) -> tuple[Array, Array]:
    """MIL-F-8785C low-altitude (h < 1000 ft) Dryden turbulence intensities and scales.

    ``sigma_w = 0.1 W20``, ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``,
    ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2`` with ``h`` in ft. ``h`` is
    clamped to ``>= 10 ft``, the spec's lower validity limit; above 1000 ft the
    formulas are outside the spec (not enforced).

    Args:
        altitude_m: ``()`` m, altitude above ground.
        wind20_mps: ``()`` m/s, wind speed at 20 ft (6.1 m).
        dtype: float dtype of the outputs.

    Returns:
        ``(sigma, length)``: ``(3,)`` m/s std of (u, v, w), ``(3,)`` m scale lengths.
    """
    h = jnp.maximum(jnp.asarray(altitude_m, dtype) / _FT, 10.0)  # ft
    base = 0.177 + 0.000823 * h
    sigma_w = 0.1 * jnp.asarray(wind20_mps, dtype)
    sigma_uv = sigma_w / base**0.4
    l_uv = h / base**1.2 * _FT
    return (jnp.stack([sigma_uv, sigma_uv, sigma_w]), jnp.stack([l_uv, l_uv, h * _FT]))


def paper_wind(dtype=jnp.float32) -> WindParams:
    """Paper-like preset: fan-induced indoor wind peaking near 4.5 m/s.

    Mean 2.0 m/s along +x; Dryden sigmas/lengths at 1 m (10 ft clamp, so
    ``L_u = L_v ~ 23 m``, ``L_w ~ 3.05 m``) rescaled to ``sigma_u = 0.5`` m/s
    (``sigma_v = 0.5``, ``sigma_w ~ 0.25``); gusts of peak 2.0 m/s along +x, one
    per 15 s on average, 2 s long.

    Args:
        dtype: float dtype of all leaves.

    Returns:
        :class:`WindParams` of the preset.
    """
    sigma, length = dryden_low_altitude(PAPER_ALTITUDE_M, PAPER_MEAN_WIND_MPS, dtype)
    sigma = sigma * (PAPER_TURB_SIGMA_U_MPS / sigma[0])
    x = jnp.asarray([1.0, 0.0, 0.0], dtype)
    return WindParams(
        PAPER_MEAN_WIND_MPS * x,
        sigma,
        length,
        jnp.asarray(PAPER_GUST_PEAK_MPS, dtype),
        jnp.asarray(PAPER_GUST_RATE_HZ, dtype),
        jnp.asarray(PAPER_GUST_DURATION_S, dtype),
        x,
    )


def _safe_norm2(v: Array) -> tuple[Array, Array]:
    """Norm of ``v`` over its leading (component) axis with a finite gradient at 0; returns
    (norm, is_zero)."""
    n2 = sum(v[i] * v[i] for i in range(v.shape[0]))
    zero = n2 < _TINY2
    return jnp.where(zero, 0.0, jnp.sqrt(jnp.where(zero, 1.0, n2))), zero


def _rotation(mean: Array) -> Array:
    """``(3, 3, *batch)`` matrix with columns e_u (horizontal mean direction), e_v, e_w = z,
    for ``mean`` ``(3, *batch)``."""
    n, zero = _safe_norm2(mean[:2])
    n_safe = jnp.where(zero, 1.0, n)
    c = jnp.where(zero, 1.0, mean[0] / n_safe)
    s = jnp.where(zero, 0.0, mean[1] / n_safe)
    o, i = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack([jnp.stack([c, -s, o]), jnp.stack([s, c, o]), jnp.stack([o, o, i])])


def _sinh_rem(h: Array) -> Array:
    """``(sinh h - h) / h^3`` for ``h >= 0``, accurate (series below 1), grad-safe."""
    small = h < 1.0
    hs = jnp.where(small, 1.0, h)
    direct = (jnp.sinh(hs) - hs) / hs**3
    h2 = h * h
    series = 0.0
    for k in range(8, 0, -1):  # sum_{k>=1} h^(2k-2) / (2k+1)!
        series = series * h2 + 1.0 / math.factorial(2 * k + 1)
    return jnp.where(small, series, direct)


def _dryden2_discrete(h: Array) -> tuple[Array, Array]:
    """Exact one-step transition and Cholesky noise factor of the v/w filter.

    Args:
        h: ``(...)`` dimensionless step ``dt / T`` (> 0).

    Returns:
        ``(Phi, L)``, each ``(..., 2, 2)``: ``z+ = Phi z + L n`` with ``n ~ N(0, I)``.
    """
    a = jnp.exp(-h)
    zero = jnp.zeros_like(h)
    phi = a[..., None, None] * jnp.stack(
        [jnp.stack([jnp.ones_like(h), zero], -1), jnp.stack([h, jnp.ones_like(h)], -1)], -2
    )
    hc = jnp.minimum(h, _H_MAX)
    ac = jnp.exp(-hc)
    q = _sinh_rem(hc)
    sinhc = 1.0 + hc * hc * q  # sinh(h) / h
    l11 = jnp.sqrt(2.0 * ac * hc * sinhc)  # sqrt(1 - a^2)
    q12 = ac * hc * (hc * hc * q - jnp.expm1(-hc))  # a (sinh h - h a)
    l21 = q12 / l11
    l22 = jnp.sqrt(ac * hc**3 * q * (2.0 + hc * hc * q) / (2.0 * sinhc))  # sqrt(det / Q11)
    lmat = jnp.stack([jnp.stack([l11, zero], -1), jnp.stack([l21, l22], -1)], -2)
    return phi, lmat


def gust_speed(schedule: GustSchedule, duration, t) -> Array:
    """Sum of 1-cosine gusts ``A/2 (1 - cos(2 pi (t - t0) / T))`` for ``t0 <= t <= t0 + T``.

    Args:
        schedule: :class:`GustSchedule` with ``(G, *batch)`` start (s) and amplitude (m/s)
            (gust slots on the leading axis; ``(G,)`` for one flight).
        duration: ``batch`` s, gust duration ``T`` (no gusts if ``T <= 0``).
        t: s, time; any shape that broadcasts with ``batch``.

    Returns:
        m/s, gust speed along the gust direction, of the broadcast shape of ``t`` and
        ``batch``.
    """
    dtype = schedule.amplitude.dtype
    t = jnp.asarray(t, dtype)
    shape = jnp.broadcast_shapes(t.shape, schedule.start.shape[1:], jnp.shape(duration))
    T = jnp.broadcast_to(jnp.asarray(duration, dtype), shape)
    pos = T > 0
    inv_t = 1.0 / jnp.where(pos, T, 1.0)
    t = jnp.broadcast_to(t, shape)
    total = jnp.zeros_like(t)
    # The (static, small) gust axis is unrolled: elementwise terms fuse into one loop.
    for g in range(schedule.start.shape[0]):
        phase = (t - jnp.broadcast_to(schedule.start[g], shape)) * inv_t
        active = pos & (phase >= 0.0) & (phase <= 1.0)
        # (1 - cos 2 pi x) / 2 = sin^2 (pi x) = sin^2 (pi min(x, 1 - x)): the argument stays
        # in [0, pi/2] and the gust is exactly 0 at both ends.
        x = jnp.clip(phase, 0.0, 1.0)
        sn = sin_reduced(math.pi * jnp.minimum(x, 1.0 - x))
        total = total + jnp.where(
            active, jnp.broadcast_to(schedule.amplitude[g], shape) * sn * sn, 0.0
        )
    return total


def wind_init(params: WindParams, key: Array, duration_s: float, max_gusts: int = 8) -> WindState:
    """Draw the initial turbulence state (stationary) and the flight's gust schedule.

    Gust starts are the first ``max_gusts`` arrivals of a Poisson process of rate
    ``gust_rate`` (cumulative sums of exponential gaps) that fall in
    ``[0, duration_s)``; amplitudes are uniform in ``[0.5, 1] * gust_peak``.

    Args:
        params: :class:`WindParams`.
        key: PRNG key.
        duration_s: ``()`` s, flight duration.
        max_gusts: static number of gust slots ``G``.

    Returns:
        :class:`WindState` with ``turb`` ``(5,)`` and ``(G,)`` gust arrays.
    """
    dtype = params.mean.dtype
    k_turb, k_gap, k_amp = jax.random.split(key, 3)
    # Draws are made in float32 and cast, so a seed gives the same wind in both dtypes.
    n = jax.random.normal(k_turb, (5,), jnp.float32).astype(dtype)
    # Stationary draw: x_u ~ N(0, 1); (z1, z2) = chol(P) n, chol(P) = [[1, 0], [1/2, 1/2]].
    turb = jnp.stack([n[0], n[1], 0.5 * (n[1] + n[2]), n[3], 0.5 * (n[3] + n[4])])
    arrivals = jnp.cumsum(jax.random.exponential(k_gap, (max_gusts,), jnp.float32).astype(dtype))
    rate = params.gust_rate
    pos = rate > 0
    start = arrivals / jnp.where(pos, rate, 1.0)
    dur = jnp.asarray(duration_s, dtype)
    used = pos & (start < dur)
    u = jax.random.uniform(k_amp, (max_gusts,), jnp.float32).astype(dtype)
    amp = params.gust_peak * (0.5 + 0.5 * u)
    gusts = GustSchedule(jnp.where(used, start, dur), jnp.where(used, amp, 0.0))
    return WindState(turb, gusts)


def wind_step(params: WindParams, state: WindState, noise: Array, t, dt) -> tuple[WindState, Array]:
    """Wind at time ``t`` and the state advanced to ``t + dt`` (exact discretisation).

    Args:
        params: :class:`WindParams`.
        state: :class:`WindState` at time ``t``.
        noise: ``(N_WIND_NOISE,)`` iid standard normals ``[n_u, n_v1, n_v2, n_w1, n_w2]``.
        t: ``()`` s, current time.
        dt: ``()`` s, step (> 0).

    Returns:
        ``(new_state, wind)``: state at ``t + dt`` and the ``(3,)`` m/s world-frame
        wind at ``t``: ``mean + R @ (sigma * turbulence) + gust(t) * gust_direction``.
    """
    dtype = params.mean.dtype
    noise = jnp.asarray(noise, dtype)
    dt = jnp.asarray(dt, dtype)
    speed, _ = _safe_norm2(params.mean)
    h = dt * jnp.maximum(speed, V_MIN_MPS) / params.turb_length  # dt / T, (3,)
    x = state.turb
    z = x[1:].reshape(2, 2)  # rows: v, w; columns: z1, z2
    y = jnp.concatenate([x[:1], _C1 * z[:, 0] + _C2 * z[:, 1]])  # unit-variance u, v, w
    turb = _rotation(params.mean) @ (params.turb_sigma * y)
    gust = gust_speed(state.gusts, params.gust_duration, t) * params.gust_direction
    wind = params.mean + turb + gust

    a_u = jnp.exp(-h[0])
    xu = a_u * x[0] + jnp.sqrt(-jnp.expm1(-2.0 * h[0])) * noise[0]
    phi, lmat = _dryden2_discrete(h[1:])
    nz = noise[1:].reshape(2, 2)
    z_new = jnp.einsum("kij,kj->ki", phi, z) + jnp.einsum("kij,kj->ki", lmat, nz)
    new = WindState(jnp.concatenate([xu[None], z_new.reshape(4)]), state.gusts)
    return new, wind


def _turb_output(x: Array) -> Array:
    """Unit-variance (u, v, w) turbulence ``(n, 3, *batch)`` from filter states
    ``(n, 5, *batch)``."""
    return jnp.stack(
        [x[:, 0], _C1 * x[:, 1] + _C2 * x[:, 2], _C1 * x[:, 3] + _C2 * x[:, 4]], axis=1
    )


def wind_series(
    params: WindParams, state: WindState, noise: Array, t0, dt, every: int
) -> tuple[WindState, Array]:
    """The wind at ``n = len(noise) * every`` consecutive ticks, in one vectorised pass.

    The turbulence does not depend on the vehicle (it is advected by the mean wind), so a
    whole block of ticks can be generated before the vehicle flies through it. The filter is
    advanced exactly (same discretisation as :func:`wind_step`) once every ``every`` ticks,
    i.e. with step ``every * dt``, and linearly interpolated in between; mean wind and gusts
    are exact at every tick. With ``every = 1`` the result equals ``n`` calls of
    :func:`wind_step`. Interpolation lowers the turbulence variance by about
    ``every * dt / (3 T)`` (T = L / V; 0.6 % for the paper preset's vertical component at
    ``every * dt = 0.05 s``) and removes content above ``1 / (2 every dt)`` Hz.

    Many flights at once, batch-last: every leaf may carry trailing flight axes ``batch``
    after its own (``mean`` ``(3, *batch)``, ``gust_peak`` ``batch``, ``turb`` ``(5, *batch)``,
    gust slots ``(G, *batch)``, ``noise`` ``(m, 5, *batch)``); the formulas index components
    on the leading axes and stay elementwise over the flights. One flight is ``batch = ()``.

    Args:
        params: :class:`WindParams`.
        state: :class:`WindState` at ``t0``.
        noise: ``(m, N_WIND_NOISE, *batch)`` iid standard normals, one row per filter step.
        t0: ``()`` s, time of the first tick.
        dt: ``()`` s, tick period.
        every: static number of ticks per filter step.

    Returns:
        ``(state at t0 + n dt, wind (n, 3, *batch) m/s world frame at t0 + i dt)``.
    """
    dtype = params.mean.dtype
    noise = jnp.asarray(noise, dtype)
    m = noise.shape[0]
    tail = (1,) * (noise.ndim - 2)  # broadcasts a per-tick array over the flights
    dt = jnp.asarray(dt, dtype)
    speed, _ = _safe_norm2(params.mean)
    h = (every * dt) * jnp.maximum(speed, V_MIN_MPS)[None] / params.turb_length
    a_u = jnp.exp(-h[0])
    g_u = jnp.sqrt(-jnp.expm1(-2.0 * h[0]))
    phi, lmat = _dryden2_discrete(h[1:])

    # Elementwise forms of the 2x2 products (batched tiny matmuls are slow on XLA CPU).
    p00, p10, p11 = phi[..., 0, 0], phi[..., 1, 0], phi[..., 1, 1]
    l00, l10, l11 = lmat[..., 0, 0], lmat[..., 1, 0], lmat[..., 1, 1]

    def advance(x, n):
        xu = a_u * x[0] + g_u * n[0]
        z1 = jnp.stack([x[1], x[3]])
        z2 = jnp.stack([x[2], x[4]])
        n1 = jnp.stack([n[1], n[3]])
        n2 = jnp.stack([n[2], n[4]])
        z1n = p00 * z1 + l00 * n1
        z2n = p10 * z1 + p11 * z2 + l10 * n1 + l11 * n2
        return jnp.stack([xu, z1n[0], z2n[0], z1n[1], z2n[1]]), x

    x_end, xs = jax.lax.scan(advance, state.turb, noise)
    samples = _turb_output(jnp.concatenate([xs, x_end[None]]))  # (m + 1, 3, *batch)
    w = (jnp.arange(every, dtype=dtype) / every).reshape((1, every, 1) + tail)
    interp = samples[:-1, None] * (1.0 - w) + samples[1:, None] * w  # (m, every, 3, *batch)
    unit = interp.reshape((m * every,) + interp.shape[2:])
    rot = _rotation(params.mean) * params.turb_sigma[None]  # (3, 3, *batch): R_ij sigma_j
    turb = (
        unit[:, 0:1] * rot[:, 0][None]
        + unit[:, 1:2] * rot[:, 1][None]
        + unit[:, 2:3] * rot[:, 2][None]
    )
    t = jnp.asarray(t0, dtype) + dt * jnp.arange(m * every, dtype=dtype)
    gust = gust_speed(state.gusts, params.gust_duration, t.reshape((m * every,) + tail))
    wind = params.mean[None] + turb + gust[:, None] * params.gust_direction[None]
    return WindState(x_end, state.gusts), wind
