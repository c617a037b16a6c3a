"""Tests for fpid_jax.wind: Dryden statistics, exact discretisation, gusts, dtypes, grads."""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

from fpid_jax import wind as W

# Test turbulence: V = |mean| = 1 m/s, L = 0.5 m -> T = L / V = 0.5 s for u, v, w.
T_TEST = 0.5
E_U = np.array([0.6, 0.8, 0.0])  # horizontal mean direction
E_V = np.array([-0.8, 0.6, 0.0])
E_W = np.array([0.0, 0.0, 1.0])


def _params(
    dtype=jnp.float32,
    mean=(0.6, 0.8, 0.0),
    sigma=(1.0, 0.7, 0.4),
    length=(T_TEST,) * 3,
    peak=0.0,
    rate=0.0,
    duration=2.0,
    direction=(0.6, 0.8, 0.0),
):
    a = partial(jnp.asarray, dtype=dtype)
    return W.WindParams(a(mean), a(sigma), a(length), a(peak), a(rate), a(duration), a(direction))


def _rollout_from(params, state, noise, dt):
    """Scan wind_step over ``noise`` ``(n, N_WIND_NOISE)``; returns winds ``(n, 3)``."""
    dtype = params.mean.dtype
    dt = jnp.asarray(dt, dtype)
    ts = jnp.arange(noise.shape[0], dtype=dtype) * dt

    def body(s, xs):
        n, t = xs
        return W.wind_step(params, s, n, t, dt)

    return jax.lax.scan(body, state, (noise, ts))[1]


def _rollout(params, key, n_steps, dt, max_gusts=4):
    k_init, k_noise = jax.random.split(key)
    state = W.wind_init(params, k_init, n_steps * dt, max_gusts)
    noise = jax.random.normal(k_noise, (n_steps, W.N_WIND_NOISE), params.mean.dtype)
    return _rollout_from(params, state, noise, dt)


@partial(jax.jit, static_argnums=(2,))
def _batch_rollout(params, keys, n_steps, dt):
    return jax.vmap(lambda k: _rollout(params, k, n_steps, dt))(keys)


def _autocorr(x, max_lag):
    """Empirical autocorrelation (known zero mean) of ``x`` ``(B, N)`` for lags 0..max_lag."""
    n = x.shape[1]
    f = np.fft.rfft(x, 2 * n, axis=1)
    c = np.fft.irfft(f * np.conj(f), axis=1)[:, : max_lag + 1].sum(0)
    c /= x.shape[0] * (n - np.arange(max_lag + 1))
    return c / c[0]


@pytest.mark.parametrize("dt", [pytest.param(0.01, marks=pytest.mark.slow), 0.05])
def test_dryden_statistics(dt):
    params = _params()
    keys = jax.random.split(jax.random.key(0), 64)
    w = np.asarray(_batch_rollout(params, keys, 20_000, dt), np.float64)
    d = w - np.asarray(params.mean)
    comps = [d @ E_U, d @ E_V, d @ E_W]  # (64, N) each
    sigma = np.asarray(params.turb_sigma)
    lag_max = int(round(3 * T_TEST / dt))
    for i, x in enumerate(comps):
        std = np.sqrt(np.mean(x**2))
        assert abs(std / sigma[i] - 1) < 0.03, (i, std, sigma[i])
        rho = _autocorr(x, lag_max)
        if i == 0:
            k = int(np.argmax(rho < math.exp(-1)))
            lag = dt * (k - 1 + (rho[k - 1] - math.exp(-1)) / (rho[k - 1] - rho[k]))
            assert abs(lag / T_TEST - 1) < 0.05, lag
        else:
            for tau in (0.25, 0.5, 1.0, 1.5):
                r = tau / T_TEST
                expected = (1 - r / 2) * math.exp(-r)
                assert abs(rho[int(round(tau / dt))] - expected) < 0.03, (i, tau)


def _ref_chol(h):
    f = lambda s, k: 2 * np.exp(-2 * s) * s**k  # noqa: E731
    g = lambda k: quad(f, 0, h, args=(k,), epsabs=0, epsrel=1e-13)[0]  # noqa: E731
    return np.linalg.cholesky(np.array([[g(0), g(1)], [g(1), g(2)]]))


@pytest.mark.parametrize("h", [1e-6, 1e-3, 0.02, 0.5, 1.0, 3.0, 12.0, 40.0])
def test_v_w_discretisation_exact(h):
    ref = _ref_chol(h)
    phi_ref = math.exp(-h) * np.array([[1.0, 0.0], [h, 1.0]])
    mask = ref != 0
    with jax.enable_x64(True):
        phi, lmat = W._dryden2_discrete(jnp.asarray(h, jnp.float64))
        np.testing.assert_allclose(phi, phi_ref, rtol=1e-13, atol=1e-300)
        assert np.max(np.abs(lmat - ref)[mask] / np.abs(ref)[mask]) < 1e-12
        phi32, l32 = W._dryden2_discrete(jnp.asarray(h, jnp.float32))
    assert l32.dtype == jnp.float32 and phi32.dtype == jnp.float32
    assert np.max(np.abs(l32 - ref)[mask] / np.abs(ref)[mask]) < 2e-6


def _loss(params, key, n_steps=50, dt=0.02):
    w = _rollout(params, key, n_steps, dt)
    return jnp.sum(w**2) + jnp.sum(w)


@pytest.mark.parametrize("mean", [(0.0, 0.0, 0.0), (1.5, -0.5, 0.2)])
def test_calm_gives_exact_mean_and_finite_grads(mean):
    params = _params(mean=mean, sigma=(0.0, 0.0, 0.0), peak=0.0, rate=0.5)
    key = jax.random.key(3)
    w = jax.jit(_rollout, static_argnums=(2,))(params, key, 200, 0.01)
    np.testing.assert_array_equal(np.asarray(w), np.broadcast_to(params.mean, w.shape))
    for p in (params, W.no_wind()):
        g = jax.jit(jax.grad(_loss))(p, key)
        for leaf in jax.tree.leaves(g):
            assert np.all(np.isfinite(leaf))
    calm = jax.jit(_rollout, static_argnums=(2,))(W.no_wind(), key, 20, 0.01)
    assert np.all(np.asarray(calm) == 0)


def test_grads_finite_turbulent_zero_mean():
    params = _params(mean=(0.0, 0.0, 0.0), peak=1.0, rate=0.5)
    g = jax.jit(jax.grad(_loss))(params, jax.random.key(4))
    for leaf in jax.tree.leaves(g):
        assert np.all(np.isfinite(leaf))
    assert np.any(np.asarray(g.turb_sigma) != 0)


def test_gust_shape():
    sched = W.GustSchedule(jnp.asarray([1.0, 10.0]), jnp.asarray([2.0, 0.0]))
    T = 2.0
    assert float(W.gust_speed(sched, T, 2.0)) == pytest.approx(2.0, rel=1e-6)
    ts = jnp.linspace(-1.0, 6.0, 7001)
    g = np.asarray(jax.vmap(lambda t: W.gust_speed(sched, T, t))(ts))
    ts = np.asarray(ts)
    outside = (ts < 1.0) | (ts > 3.0)
    assert np.all(g[outside] == 0)
    assert np.max(g) == pytest.approx(2.0, rel=1e-6) and abs(ts[np.argmax(g)] - 2.0) < 2e-3
    assert np.max(np.abs(np.diff(g))) <= 2.0 * math.pi / T * 1e-3 * 1.01  # continuous
    assert float(W.gust_speed(sched, T, 1.0)) == 0
    assert abs(float(W.gust_speed(sched, T, 3.0))) < 1e-6
    both = W.GustSchedule(jnp.asarray([1.0, 2.0]), jnp.asarray([2.0, 1.0]))
    expected = 1.0 + 0.5 * (1 - math.cos(math.pi / 2))
    assert float(W.gust_speed(both, T, 2.5)) == pytest.approx(expected)
    assert float(W.gust_speed(sched, 0.0, 2.0)) == 0  # zero duration disables


def test_gust_schedule_seeding():
    params = _params(peak=2.0, rate=0.5)
    s1 = W.wind_init(params, jax.random.key(1), 20.0, 16)
    s1b = W.wind_init(params, jax.random.key(1), 20.0, 16)
    s2 = W.wind_init(params, jax.random.key(2), 20.0, 16)
    for a, b in zip(jax.tree.leaves(s1), jax.tree.leaves(s1b), strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(s1.gusts.start, s2.gusts.start)
    rollout = jax.jit(_rollout, static_argnums=(2,))
    w1 = rollout(params, jax.random.key(7), 300, 0.01)
    np.testing.assert_array_equal(w1, rollout(params, jax.random.key(7), 300, 0.01))
    assert not np.array_equal(w1, rollout(params, jax.random.key(8), 300, 0.01))
    # Poisson counts, bounds and ordering over many flights.
    params = _params(peak=2.0, rate=0.2)
    init = jax.jit(jax.vmap(lambda k: W.wind_init(params, k, 20.0, 32)))
    g = init(jax.random.split(jax.random.key(5), 4000)).gusts
    start, amp = np.asarray(g.start), np.asarray(g.amplitude)
    used = amp > 0
    assert abs(used.sum(1).mean() - 4.0) < 0.15 and abs(used.sum(1).var() - 4.0) < 0.5
    assert np.all(start[used] >= 0) and np.all(start[used] < 20.0) and np.all(start[~used] == 20.0)
    assert np.all(amp[used] >= 1.0) and np.all(amp[used] <= 2.0)
    assert np.all(used[:, 1:] <= used[:, :-1])  # used slots come first
    assert np.all(np.diff(start, axis=1)[used[:, 1:]] > 0)  # in time order


def test_rotation_and_min_speed():
    for mean, e in [
        ((0.0, 3.0, 0.0), (0.0, 1.0, 0.0)),
        ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
        ((0.0, 0.0, 2.0), (1.0, 0.0, 0.0)),
    ]:
        params = _params(mean=mean, sigma=(1.0, 0.0, 0.0))
        d = np.asarray(_rollout(params, jax.random.key(0), 100, 0.01)) - np.asarray(mean)
        assert np.allclose(np.cross(d, np.asarray(e)), 0, atol=1e-6) and np.any(d != 0)


def test_float32_float64_agree_and_no_promotion():
    with jax.enable_x64(True):
        p64 = _params(jnp.float64, sigma=(0.5, 0.4, 0.3), peak=2.0, rate=0.5)
        p32 = jax.tree.map(lambda x: x.astype(jnp.float32), p64)
        s64 = W.wind_init(p64, jax.random.key(11), 10.0, 8)
        s32 = jax.tree.map(lambda x: x.astype(jnp.float32), s64)
        noise = jax.random.normal(jax.random.key(12), (1000, W.N_WIND_NOISE), jnp.float64)
        rollout = jax.jit(_rollout_from)
        w64 = rollout(p64, s64, noise, 0.01)
        w32 = rollout(p32, s32, noise.astype(jnp.float32), 0.01)
        assert w64.dtype == jnp.float64 and w32.dtype == jnp.float32
        np.testing.assert_allclose(w32, w64, rtol=0, atol=2e-5)
        # float32 inputs stay float32 with x64 enabled (no float64 constants sneak in).
        f32 = jnp.float32
        new, w = W.wind_step(
            p32, W.wind_init(p32, jax.random.key(0), 10.0), noise[0].astype(f32), 0.3, 0.01
        )
        leaves = [
            w,
            *jax.tree.leaves(new),
            *jax.tree.leaves(W.paper_wind(f32)),
            *jax.tree.leaves(W.no_wind(f32)),
            *W.dryden_low_altitude(5.0, 3.0, f32),
            W.gust_speed(new.gusts, p32.gust_duration, 1.0),
        ]
        assert all(x.dtype == f32 for x in leaves)
        assert all(x.dtype == jnp.float64 for x in jax.tree.leaves(W.paper_wind(jnp.float64)))


def test_grad_matches_finite_differences():
    with jax.enable_x64(True):
        params = _params(
            jnp.float64,
            mean=(2.0, 0.5, 0.1),
            sigma=(0.5, 0.4, 0.3),
            length=(2.0, 2.0, 1.0),
            peak=1.5,
            rate=3.0,
        )
        key = jax.random.key(21)

        def speed(p):
            return jnp.mean(jnp.linalg.norm(_rollout(p, key, 300, 0.01), axis=-1))

        f = jax.jit(speed)
        g = jax.jit(jax.grad(speed))(params)
        eps = 1e-6
        for name in ("turb_sigma", "mean", "turb_length"):
            for i in range(3):
                x = getattr(params, name)
                hi = params._replace(**{name: x.at[i].add(eps)})
                lo = params._replace(**{name: x.at[i].add(-eps)})
                fd = (f(hi) - f(lo)) / (2 * eps)
                np.testing.assert_allclose(getattr(g, name)[i], fd, rtol=1e-6, atol=1e-9)
        fd = (
            f(params._replace(gust_peak=params.gust_peak + eps))
            - f(params._replace(gust_peak=params.gust_peak - eps))
        ) / (2 * eps)
        np.testing.assert_allclose(g.gust_peak, fd, rtol=1e-6, atol=1e-9)
        assert np.all(np.asarray(g.turb_sigma) != 0) and float(g.gust_peak) != 0


@pytest.mark.parametrize(
    "alt_m, w20, sigma_u, sigma_w, l_u, l_w",
    [
        (30.48, 10.0, 1.71585, 1.0, 153.976, 30.48),  # 100 ft
        (152.4, 6.0, 0.741742, 0.6, 287.932, 152.4),  # 500 ft
        (1.0, 2.0, 0.392596, 0.2, 23.0548, 3.048),  # below 10 ft: clamped to 10 ft
        (0.0, 2.0, 0.392596, 0.2, 23.0548, 3.048),
    ],
)
def test_dryden_low_altitude(alt_m, w20, sigma_u, sigma_w, l_u, l_w):
    sigma, length = W.dryden_low_altitude(alt_m, w20, jnp.float32)
    np.testing.assert_allclose(sigma, [sigma_u, sigma_u, sigma_w], rtol=2e-5)
    np.testing.assert_allclose(length, [l_u, l_u, l_w], rtol=2e-5)


def test_paper_preset_and_vmap_sweep():
    p = W.paper_wind()
    assert float(p.turb_sigma[0]) == pytest.approx(W.PAPER_TURB_SIGMA_U_MPS, rel=1e-6)
    peak = float(jnp.linalg.norm(p.mean) + p.gust_peak + p.turb_sigma[0])
    assert peak == pytest.approx(4.5, rel=1e-6)
    np.testing.assert_allclose(p.turb_length, [23.0548, 23.0548, 3.048], rtol=2e-5)
    # vmap over a sigma sweep (batched parameters): std scales with sigma.
    scales = jnp.asarray([0.0, 1.0, 2.0])
    ps = jax.vmap(lambda s: p._replace(turb_sigma=p.turb_sigma * s, gust_peak=0.0 * s))(scales)
    w = jax.jit(jax.vmap(lambda q: _rollout(q, jax.random.key(0), 500, 0.01)))(ps)
    d = np.asarray(w) - np.asarray(p.mean)
    assert np.all(d[0] == 0)
    np.testing.assert_allclose(d[2], 2 * d[1], rtol=1e-5, atol=1e-6)


def test_wind_series_equals_stepping(x64):
    p = W.paper_wind(jnp.float64)
    st = W.wind_init(p, jax.random.key(0), 80.0)
    noise = jax.random.normal(jax.random.key(1), (100, W.N_WIND_NOISE), jnp.float64)
    s_series, w_series = W.wind_series(p, st, noise, 3.0, 0.01, 1)
    s, ws = st, []
    step = jax.jit(W.wind_step)
    for i in range(100):
        s, w = step(p, s, noise[i], 3.0 + 0.01 * i, 0.01)
        ws.append(w)
    np.testing.assert_allclose(w_series, np.stack(ws), atol=1e-13)
    np.testing.assert_allclose(s_series.turb, s.turb, atol=1e-13)


@pytest.mark.slow  # ~15 s of statistics; test_wind_series_equals_stepping checks the series
def test_wind_series_interpolated_statistics():
    p = W.paper_wind()._replace(
        mean=jnp.array([2.0, 0.0, 0.0]),
        gust_peak=jnp.asarray(0.0),
        turb_length=jnp.array([1.0, 1.0, 1.0]),
    )  # T = 0.5 s
    every, m = 5, 8000

    def one(key):
        st = W.wind_init(p, key, 400.0)
        noise = jax.random.normal(jax.random.fold_in(key, 1), (m, W.N_WIND_NOISE))
        return W.wind_series(p, st, noise, 0.0, 0.01, every)[1]

    w = jax.vmap(one)(jax.random.split(jax.random.key(3), 32)) - p.mean[None, None]
    std = np.asarray(jnp.std(w, axis=(0, 1)))
    # Linear interpolation lowers the variance by about every*dt/(3T) = 3.3 % (std 1.7 %).
    np.testing.assert_allclose(std, np.asarray(p.turb_sigma), rtol=0.04)
    assert np.all(std < np.asarray(p.turb_sigma))


def test_wind_series_batch_last_equals_one_flight_at_a_time():
    """Flights on the trailing axis of every leaf (how fpid_jax.rollout calls it) give each
    flight's own series: same formulas, elementwise over the flights."""
    b = 6
    p = W.paper_wind()
    scale = jnp.linspace(0.5, 1.5, b)
    ps = p._replace(
        mean=p.mean[:, None] * scale[None],
        turb_sigma=p.turb_sigma[:, None] * scale[None],
        gust_peak=p.gust_peak * scale,
        gust_rate=jnp.full((b,), 0.5),
        gust_direction=jnp.broadcast_to(p.gust_direction[:, None], (3, b)),
        turb_length=jnp.broadcast_to(p.turb_length[:, None], (3, b)),
        gust_duration=jnp.broadcast_to(p.gust_duration, (b,)),
    )
    keys = jax.random.split(jax.random.key(4), b)
    states = jax.vmap(lambda q, k: W.wind_init(q, k, 20.0), in_axes=(-1, 0), out_axes=-1)(ps, keys)
    noise = jax.random.normal(jax.random.key(5), (40, W.N_WIND_NOISE, b))
    s_all, w_all = jax.jit(W.wind_series, static_argnums=5)(ps, states, noise, 1.5, 0.01, 5)
    assert w_all.shape == (200, 3, b) and s_all.turb.shape == (5, b)
    one = jax.jit(
        jax.vmap(lambda q, s, n: W.wind_series(q, s, n, 1.5, 0.01, 5), in_axes=-1, out_axes=-1)
    )
    s_one, w_one = one(ps, states, noise)
    np.testing.assert_allclose(w_all, w_one, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(s_all.turb, s_one.turb, rtol=1e-6, atol=1e-6)
    assert float(jnp.abs(w_all[..., 0] - w_all[..., -1]).max()) > 0.1  # flights differ
