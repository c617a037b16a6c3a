"""Tests of the objectives: seed statistics (mean, CVaR) on hand-built metric arrays, failure
handling, gradients, scalarisations, simplex weights, and one tiny real simulation."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import fpid_jax as fj
from fpid_jax import trajectory as tr
from fpid_jax.metrics import STATUS_CRASHED, STATUS_DIVERGED, STATUS_OK
from optimise import (
    SearchSpace,
    evaluate,
    from_params,
    objectives_from_metrics,
    scalarise,
    seed_statistic,
    to_params,
    weights_on_simplex,
)


def _metrics(rmse, tv, status):
    """Hand-built Metrics with leaves (..., S); failed flights get inf as simulate gives."""
    rmse, tv, status = (np.asarray(a) for a in (rmse, tv, status))
    ok = status == STATUS_OK
    rmse, tv = np.where(ok, rmse, np.inf), np.where(ok, tv, np.inf)
    return fj.Metrics(
        rmse=jnp.asarray(rmse, jnp.float32),
        tv=jnp.asarray(tv, jnp.float32),
        rmse_axis=jnp.asarray(np.stack([rmse] * 3, -1), jnp.float32),
        max_error=jnp.asarray(rmse, jnp.float32),
        saturated_fraction=jnp.zeros(rmse.shape),
        status=jnp.asarray(status, jnp.int32),
    )


def _cvar_oracle(x, alpha):
    """CVaR by Rockafellar-Uryasev: min over t of t + E[(X - t)+] / (1 - alpha)."""
    x = np.asarray(x, np.float64)
    return min(t + np.mean(np.maximum(x - t, 0.0)) / (1.0 - alpha) for t in x)


def test_mean_and_failures_hand_built():
    rmse = [[0.1, 0.2, 0.3, 0.4], [0.5, 0.6, 0.7, 0.8], [1.0, 1.0, 1.0, 1.0]]
    tv = [[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0], [9.0, 9.0, 9.0, 9.0]]
    status = [[0, 0, 0, 0], [0, STATUS_DIVERGED, 0, 0], [STATUS_CRASHED] * 4]
    objs, n_failed = objectives_from_metrics(_metrics(rmse, tv, status))
    assert objs.shape == (3, 2) and n_failed.shape == (3,) and n_failed.dtype == jnp.int32
    np.testing.assert_allclose(objs[0], [0.25, 2.5], rtol=1e-6)
    assert np.all(np.isinf(objs[1])) and np.all(np.isinf(objs[2]))
    np.testing.assert_array_equal(n_failed, [0, 1, 4])


def test_cvar_hand_built():
    rmse = [[0.4, 0.1, 0.3, 0.2]]
    tv = [[1.0, 4.0, 2.0, 3.0]]
    m = _metrics(rmse, tv, [[0, 0, 0, 0]])
    # worst half of four seeds: the two largest of each column separately
    np.testing.assert_allclose(objectives_from_metrics(m, tail=0.5)[0], [[0.35, 3.5]], rtol=1e-6)
    # worst 20% of four seeds (0.8 of a seed): the largest
    np.testing.assert_allclose(objectives_from_metrics(m, tail=0.8)[0], [[0.4, 4.0]], rtol=1e-6)
    # worst 60% (2.4 seeds): (0.4 + 0.3 + 0.4 * 0.2) / 2.4
    np.testing.assert_allclose(
        objectives_from_metrics(m, tail=0.4)[0][0, 0], (0.4 + 0.3 + 0.4 * 0.2) / 2.4, rtol=1e-6
    )
    np.testing.assert_allclose(
        objectives_from_metrics(m, tail=0.0)[0], objectives_from_metrics(m)[0], rtol=1e-6
    )


@given(
    st.lists(st.floats(0.0, 10.0, allow_subnormal=False), min_size=1, max_size=12),
    st.floats(0.0, 0.99),
)
def test_cvar_matches_rockafellar_uryasev(x, alpha):
    with jax.enable_x64(True):
        values = jnp.asarray(np.stack([x, x[::-1]], -1), jnp.float64)
        stat, n_failed = seed_statistic(values, jnp.ones(len(x), bool), tail=alpha)
        assert int(n_failed) == 0
        np.testing.assert_allclose(stat, [_cvar_oracle(x, alpha)] * 2, rtol=1e-9, atol=1e-12)
    assert float(stat[0]) >= np.mean(x) - 1e-9 and float(stat[0]) <= max(x) + 1e-9


def test_nan_counts_as_failure_and_shapes():
    values = jnp.asarray([[[0.1, 1.0], [np.nan, 1.0]], [[0.2, 2.0], [0.3, 3.0]]])
    ok = jnp.asarray([[True, True], [True, False]])
    stat, n_failed = seed_statistic(values, ok)
    np.testing.assert_array_equal(n_failed, [1, 1])
    assert np.all(np.isinf(stat))
    stat, n_failed = seed_statistic(values[:, :1], ok[:, :1], tail=0.5)
    np.testing.assert_allclose(stat, [[0.1, 1.0], [0.2, 2.0]], rtol=1e-6)
    with pytest.raises(ValueError, match=r"tail=1.0 is outside its range \[0, 1\)"):
        seed_statistic(values, ok, tail=1.0)
    with pytest.raises(ValueError, match=r"tail=-0.1"):
        seed_statistic(values, ok, tail=-0.1)
    with pytest.raises(ValueError, match=r"shapes"):
        seed_statistic(values, ok[:, :1])
    with pytest.raises(ValueError, match=r"no seeds"):
        seed_statistic(values[:, :0], ok[:, :0])


@pytest.mark.parametrize("tail", [None, 0.5])
def test_gradient_finite_with_failed_seeds(tail):
    ok = jnp.asarray([[True, True, True], [True, False, True]])

    def f(v):
        stat, _ = seed_statistic(v, ok, tail)
        return jnp.sum(jnp.where(jnp.isfinite(stat), stat, 0.0))

    v = jnp.asarray(
        [[[0.1, 1.0], [0.2, 2.0], [0.3, 3.0]], [[0.4, 4.0], [np.inf, np.inf], [0.6, 6.0]]]
    )
    g = jax.grad(f)(v)
    assert np.all(np.isfinite(g))
    np.testing.assert_array_equal(g[1], 0.0)
    # CVaR_0.5 of three seeds: the worst 1.5 seeds, weights (0, 1/3, 2/3) on the sorted values
    expect = np.full((3, 2), 1 / 3) if tail is None else np.array([[0, 0], [1, 1], [2, 2]]) / 3
    np.testing.assert_allclose(g[0], expect, rtol=1e-6)
    np.testing.assert_allclose(
        jax.jit(seed_statistic, static_argnums=2)(v, ok, tail)[0],
        seed_statistic(v, ok, tail)[0],
        rtol=1e-6,
    )


def test_scalarise_hand_computed():
    ideal, nadir = jnp.asarray([0.0, 10.0]), jnp.asarray([2.0, 30.0])
    objs = jnp.asarray([[1.0, 20.0], [2.0, 10.0], [0.5, 25.0]])
    w = jnp.asarray([0.5, 0.5])
    # normalised: (0.5, 0.5), (1, 0), (0.25, 0.75)
    np.testing.assert_allclose(
        scalarise(objs, w, ideal, nadir, "weighted_sum"), [0.5, 0.5, 0.5], rtol=1e-6
    )
    np.testing.assert_allclose(
        scalarise(objs, w, ideal, nadir, rho=0.0), [0.25, 0.5, 0.375], rtol=1e-6
    )
    np.testing.assert_allclose(
        scalarise(objs, w, ideal, nadir), np.array([0.25, 0.5, 0.375]) + 1e-4, rtol=1e-6
    )
    # per-point weights broadcast
    ws = jnp.asarray([[1.0, 0.0], [0.0, 1.0], [0.2, 0.8]])
    np.testing.assert_allclose(
        scalarise(objs, ws, ideal, nadir, rho=0.0), [0.5, 0.0, 0.6], rtol=1e-6
    )


def test_scalarise_inf_and_errors():
    objs = jnp.asarray([[np.inf, np.inf], [1.0, 1.0]])
    for method in ("chebyshev", "weighted_sum"):
        out = scalarise(objs, jnp.asarray([0.0, 1.0]), jnp.zeros(2), jnp.ones(2), method)
        assert np.isinf(out[0]) and out[0] > 0 and np.isfinite(out[1])
        g = jax.grad(
            lambda o, m=method: scalarise(o, jnp.asarray([0.3, 0.7]), jnp.zeros(2), jnp.ones(2), m)[
                1
            ]
        )(objs)
        assert np.all(np.isfinite(g))
    # a zero span does not divide by zero
    assert np.isfinite(
        scalarise(
            jnp.asarray([1.0, 2.0]),
            jnp.asarray([0.5, 0.5]),
            jnp.asarray([1.0, 0.0]),
            jnp.asarray([1.0, 4.0]),
        )
    )
    with pytest.raises(ValueError, match="method='l2' is not one of chebyshev, weighted_sum"):
        scalarise(objs, jnp.ones(2), jnp.zeros(2), jnp.ones(2), "l2")


def test_chebyshev_reaches_non_convex_front_weighted_sum_does_not():
    # a concave (non-convex) front on [0, 1]^2: f2 = 1 - f1^2; its middle is dominated by
    # nothing but lies above the segment between the extremes
    f1 = np.linspace(0.0, 1.0, 101)
    front = jnp.asarray(np.stack([f1, 1.0 - f1**2], -1))
    mid = []
    for method in ("chebyshev", "weighted_sum"):
        picks = {
            int(jnp.argmin(scalarise(front, w, jnp.zeros(2), jnp.ones(2), method)))
            for w in jnp.asarray(weights_on_simplex(21))
        }
        mid.append(any(20 < i < 80 for i in picks))
    assert mid == [True, False]


def test_weights_on_simplex():
    for n in (2, 3, 7, 50):
        w = weights_on_simplex(n)
        assert w.shape == (n, 2) and w.dtype == np.float64
        assert np.all(w >= 0)
        np.testing.assert_allclose(w.sum(1), 1.0, rtol=1e-15)
        np.testing.assert_array_equal(w[0], [0.0, 1.0])
        np.testing.assert_array_equal(w[-1], [1.0, 0.0])
        # Chebyshev rays w1 f1 = w2 f2 at equal angles from the f1 axis
        angles = np.arctan2(w[:, 0], w[:, 1])
        np.testing.assert_allclose(np.diff(angles), math.pi / 2 / (n - 1), rtol=1e-12)
    np.testing.assert_array_equal(weights_on_simplex(1), [[0.5, 0.5]])
    n3 = weights_on_simplex(3)
    np.testing.assert_allclose(n3[1], [0.5, 0.5])
    for bad in (0, -1, 2.5):
        with pytest.raises(ValueError, match="must be an integer >= 1"):
            weights_on_simplex(bad)


# --- one tiny real simulation ---------------------------------------------------------------


@pytest.mark.slow  # ~20 s; the pareto job flies the same chain in the default suite
def test_evaluate_matches_simulate():
    """Evaluate two parameter sets on a 1 s hover in wind with three seeds."""
    sc = fj.make_scenario(tr.hover([0.0, 0.0, 1.0], 1.0), True)
    space = SearchSpace(frozen={"alpha_i": 0.5})
    z0 = from_params(space, fj.paper_fpid(0.25, 0.75))
    z = jnp.stack([z0, z0 + 0.3])
    seeds = jnp.arange(3)
    objs, n_failed = evaluate(sc, space, z, seeds)
    m = fj.simulate(sc, to_params(space, z), seeds)
    assert objs.shape == (2, 2) and n_failed.shape == (2,)
    np.testing.assert_array_equal(n_failed, 0)
    np.testing.assert_array_equal(m.status, STATUS_OK)
    np.testing.assert_allclose(objs[:, 0], np.mean(m.rmse, -1), rtol=1e-5)
    np.testing.assert_allclose(objs[:, 1], np.mean(m.tv, -1), rtol=1e-5)
    assert np.all(np.isfinite(objs)) and np.all(objs > 0)
    worst = objectives_from_metrics(m, tail=0.5)[0]  # worst 1.5 of 3 seeds
    r = np.sort(np.asarray(m.rmse), -1)
    np.testing.assert_allclose(worst[:, 0], (r[:, 2] + 0.5 * r[:, 1]) / 1.5, rtol=1e-5)
    assert np.all(worst >= objs - 1e-6)
    # a second call with new values and the same shapes does not recompile
    before = evaluate._cache_size()
    evaluate(sc, space, z - 0.1, seeds)[0].block_until_ready()
    assert evaluate._cache_size() == before


@pytest.mark.slow  # ~25 s of compiles; the driver's float64 check covers the same chain tighter
def test_evaluate_gradient_matches_finite_differences():
    """d(RMSE + TV)/dz through the simulator, against central differences flown in the same
    batch (h = 0.01; float32 flights, so the comparison is to about 1%)."""
    sc = fj.make_scenario(tr.hover([0.0, 0.0, 1.0], 1.0), True)
    space = SearchSpace(frozen={"alpha_i": 0.5})
    z = from_params(space, fj.paper_fpid(0.25, 0.75))
    n, h = space.n_free, 1e-2
    zs = jnp.concatenate([z[None], z[None] + h * jnp.eye(n), z[None] - h * jnp.eye(n)])

    def f(zs):
        objs, _ = evaluate(sc, space, zs, jnp.arange(2))
        return jnp.sum(objs[0]), objs

    g, objs = jax.grad(f, has_aux=True)(zs)
    assert np.all(np.isfinite(g)) and np.all(np.isfinite(objs))
    np.testing.assert_array_equal(g[1:], 0.0)
    fd = (objs[1 : n + 1].sum(-1) - objs[n + 1 :].sum(-1)) / (2 * h)
    np.testing.assert_allclose(g[0], fd, rtol=2e-2, atol=2e-3)
