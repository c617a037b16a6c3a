"""Tests of the fuzzy core: eqs. (8)-(9), the IT2 rule base, Theorems 1-3, Remark 2."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fpid_jax import fuzzy
from fpid_jax.fuzzy import (
    ALPHA_C1,
    ALPHA_C2,
    crossover,
    curve_class,
    dphi_dsigma,
    k_gain,
    paper_rule_base,
    phi,
    rule_base_output,
    type1_rule_base,
    type_reduce,
)

alphas = st.floats(1e-3, 1 - 1e-3)
sigmas = st.floats(-1.0, 1.0)


def test_named_critical_values():
    assert ALPHA_C1 == pytest.approx((3 - math.sqrt(5)) / 2, abs=0)
    assert ALPHA_C2 == pytest.approx((math.sqrt(5) - 1) / 2, abs=0)
    assert ALPHA_C1 + ALPHA_C2 == pytest.approx(1.0, abs=1e-15)


def test_removable_points_exact(dtype):
    a = jnp.concatenate(
        [jnp.array([1e-6, 1 - 1e-6], dtype), jnp.linspace(0.001, 0.999, 999, dtype=dtype)]
    )
    for s, want in [(0.0, 0.0), (1.0, 1.0), (-1.0, -1.0)]:
        out = phi(jnp.asarray(s, dtype), a)
        assert out.dtype == dtype
        assert np.all(np.asarray(out) == want)


def test_clipping(dtype):
    a = jnp.asarray(0.3, dtype)
    assert phi(jnp.asarray(3.0, dtype), a) == 1.0
    assert phi(jnp.asarray(-7.0, dtype), a) == -1.0


def test_k_gain_endpoints(dtype):
    a = jnp.linspace(0.01, 0.99, 50, dtype=dtype)
    np.testing.assert_allclose(k_gain(jnp.zeros((), dtype), a), (1 / a + 1 - a) / 2, rtol=1e-6)
    assert np.all(np.asarray(k_gain(jnp.ones((), dtype), a)) == 1.0)


def test_k_gain_matches_paper_form(x64):
    # eq. (9) literally, away from its 0/0 point.
    a = np.linspace(0.05, 0.95, 19)[:, None]
    x = np.linspace(0.0, 0.999, 101)[None, :]
    paper = 0.5 * (1 / (a + x - a * x) + (a - 1) / (a * x - 1))
    np.testing.assert_allclose(k_gain(x, a), paper, rtol=1e-13)


def test_broadcasting(dtype):
    s = jnp.zeros((4, 1, 5), dtype)
    a = jnp.full((3, 1), 0.4, dtype)
    assert phi(s, a).shape == (4, 3, 5)


@pytest.mark.parametrize("s", [-1.0, -0.5, 0.0, 0.5, 1.0])
@pytest.mark.parametrize("a", [1e-6, 1e-3, ALPHA_C1, 0.5, ALPHA_C2, 1 - 1e-3, 1 - 1e-6])
def test_gradients_finite_everywhere(dtype, s, a):
    g = jax.grad(phi, argnums=(0, 1))(jnp.asarray(s, dtype), jnp.asarray(a, dtype))
    assert all(np.isfinite(np.asarray(x)) for x in g)
    assert g[0] > 0
    gr = jax.grad(lambda s_, a_: rule_base_output(paper_rule_base(a_), s_), argnums=(0, 1))(
        jnp.asarray(s, dtype), jnp.asarray(a, dtype)
    )
    assert all(np.isfinite(np.asarray(x)) for x in gr)


def test_gradient_matches_analytic_and_fd(x64):
    s = jnp.linspace(-0.99, 0.99, 41)
    for a in [0.1, 0.3, 0.5, 0.7, 0.9]:
        g = jax.vmap(jax.grad(phi), in_axes=(0, None))(s, a)
        np.testing.assert_allclose(g, dphi_dsigma(s, a), rtol=1e-12)
        h = 1e-6
        fd_a = (phi(s, a + h) - phi(s, a - h)) / (2 * h)
        ga = jax.vmap(jax.grad(phi, argnums=1), in_axes=(0, None))(s, a)
        np.testing.assert_allclose(ga, fd_a, rtol=1e-6, atol=1e-9)


def test_bad_alpha_raises():
    for bad in [0.0, 1.0, -0.1, 1.5, float("nan"), float("inf")]:
        with pytest.raises(ValueError, match=r"alpha=.*\(0, 1\)"):
            phi(0.2, bad)
    with pytest.raises(ValueError, match="alpha"):
        phi(0.2, jnp.array([0.5, 1.2]))
    with pytest.raises(ValueError, match="alpha"):
        curve_class(0.0)
    with pytest.raises(ValueError, match="alpha"):
        paper_rule_base(1.0)


def test_traced_alpha_is_not_checked():
    # Inside jit the value cannot be inspected; the documented behaviour is no exception.
    out = jax.jit(phi)(0.5, 0.5)
    assert np.isfinite(out)


# --- the rule base against the closed form -------------------------------------------------


def test_rule_base_equals_closed_form_float32():
    s = jnp.linspace(-1, 1, 20001, dtype=jnp.float32)
    a = jnp.linspace(0.05, 0.95, 91, dtype=jnp.float32)[:, None]
    err = jnp.abs(rule_base_output(paper_rule_base(a), s) - phi(s, a))
    assert float(err.max()) <= 1e-6
    # Towards alpha -> 0 or 1 the slope of phi grows like 1/alpha, 1/(1 - alpha), and any
    # float32 evaluation loses accuracy in proportion (conditioning, not the algorithm).
    a = jnp.linspace(0.01, 0.99, 99, dtype=jnp.float32)[:, None]
    err = jnp.abs(rule_base_output(paper_rule_base(a), s) - phi(s, a))
    slope = 0.5 * (1 / a + 1 / (1 - a))
    assert float((err / slope).max()) <= 2.5e-7  # a few float32 ulps of the input


def test_rule_base_equals_closed_form_float64(x64):
    s = jnp.linspace(-1, 1, 20001, dtype=jnp.float64)
    a = jnp.linspace(1e-6, 1 - 1e-6, 101, dtype=jnp.float64)[:, None]
    err = jnp.abs(rule_base_output(paper_rule_base(a), s) - phi(s, a))
    assert float(err.max()) <= 1e-12


def test_type1_rule_base_is_identity(dtype):
    s = jnp.linspace(-1, 1, 2001, dtype=dtype)
    for n in (3, 5, 7):
        tol = 1e-6 if dtype == jnp.float32 else 1e-13
        np.testing.assert_allclose(rule_base_output(type1_rule_base(n, dtype), s), s, atol=tol)


def _km_numpy(f_lo, f_hi, y):
    """Karnik-Mendel iterations, written independently in NumPy (the oracle)."""

    def endpoint(left):
        f = (f_lo + f_hi) / 2
        yy = np.dot(f, y) / f.sum()
        for _ in range(len(y) + 2):
            k = np.searchsorted(y, yy, side="right") - 1
            idx = np.arange(len(y))
            if left:
                f = np.where(idx <= k, f_hi, f_lo)
            else:
                f = np.where(idx <= k, f_lo, f_hi)
            new = np.dot(f, y) / f.sum()
            if abs(new - yy) < 1e-15:
                break
            yy = new
        return yy

    return endpoint(True), endpoint(False)


def test_type_reduce_against_karnik_mendel_oracle(x64):
    rng = np.random.default_rng(0)
    for _ in range(200):
        r = rng.integers(2, 9)
        y = np.sort(rng.normal(size=r))
        f_hi = rng.uniform(0.05, 1.0, r)
        f_lo = f_hi * rng.uniform(0.0, 1.0, r)
        want = _km_numpy(f_lo, f_hi, y)
        got = type_reduce(jnp.asarray(f_lo), jnp.asarray(f_hi), jnp.asarray(y))
        np.testing.assert_allclose([float(got[0]), float(got[1])], want, rtol=1e-12, atol=1e-12)


def test_type_reduce_vectorised_equals_loop(x64):
    rng = np.random.default_rng(1)
    f_hi = rng.uniform(0.1, 1, (64, 5))
    f_lo = f_hi * rng.uniform(0, 1, (64, 5))
    y = np.linspace(-1, 1, 5)
    yl, yr = type_reduce(jnp.asarray(f_lo), jnp.asarray(f_hi), jnp.asarray(y))
    for i in range(64):
        li, ri = type_reduce(jnp.asarray(f_lo[i]), jnp.asarray(f_hi[i]), jnp.asarray(y))
        assert float(li) == float(yl[i]) and float(ri) == float(yr[i])


def test_fire_tnorms(x64):
    lo = jnp.array([[0.2, 0.5], [0.4, 0.1]])
    hi = jnp.array([[0.6, 0.9], [0.8, 0.3]])
    f_lo, f_hi = fuzzy.fire(lo, hi, "product")
    np.testing.assert_allclose(f_lo, [0.08, 0.05])
    np.testing.assert_allclose(f_hi, [0.48, 0.27])
    f_lo, f_hi = fuzzy.fire(lo, hi, "min")
    np.testing.assert_allclose(f_lo, [0.2, 0.1])
    np.testing.assert_allclose(f_hi, [0.6, 0.3])
    with pytest.raises(ValueError, match="tnorm"):
        fuzzy.fire(lo, hi, "max")


def test_memberships_fully_overlapping(x64):
    rb = paper_rule_base(0.3)
    s = jnp.linspace(-1, 1, 101)
    lo, up = fuzzy.memberships(rb, s)
    np.testing.assert_allclose(up.sum(-1), 1.0, atol=1e-14)  # a partition of unity
    assert np.all(np.asarray((up > 0).sum(-1)) <= 2)  # at most two sets fire
    assert np.all(np.asarray(lo <= up))


# --- Theorems 1-3, Corollary 1 (property tests) -------------------------------------------


@given(s=sigmas, a=alphas)
def test_theorem1_odd(s, a):
    assert float(phi(-s, a)) == -float(phi(s, a))


@given(s=st.floats(-1.0, 1.0 - 1e-4), h=st.floats(1e-7, 1e-4), a=alphas)
def test_theorem2_continuous(s, h, a):
    with jax.enable_x64(True):
        b = 1 - a
        lipschitz = 0.5 * (1 / a + 1 / b)  # bound on the slope
        assert abs(float(phi(s + h, a) - phi(s, a))) <= lipschitz * h * (1 + 1e-9) + 1e-15


@given(s=sigmas, a=alphas)
def test_theorem3_strictly_increasing(s, a):
    with jax.enable_x64(True):
        g = float(jax.grad(phi)(jnp.float64(s), a))
        assert g > 0
        assert g == pytest.approx(float(dphi_dsigma(s, a)), rel=1e-12)


@given(s=st.floats(-1.0, 1.0 - 1e-4), h=st.floats(1e-7, 1e-4), a=alphas)
def test_corollary1_derivative_continuous(s, h, a):
    with jax.enable_x64(True):
        b = 1 - a
        curvature = b / a**2 + a / b**2  # bound on |d2 phi / d sigma2|
        d = jax.grad(phi)
        assert abs(float(d(s + h, a) - d(s, a))) <= curvature * h * (1 + 1e-9) + 1e-12


def test_corollary1_at_the_kink(x64):
    d = jax.grad(phi)
    for a in [0.1, 0.5, 0.9]:
        left, mid, right = (float(d(x, a)) for x in (-1e-12, 0.0, 1e-12))
        assert left == pytest.approx(mid, rel=1e-9) and right == pytest.approx(mid, rel=1e-9)


# --- Remark 2 ---------------------------------------------------------------------------------


def _eps(s, a):
    return float(phi(s, a)) - s


@given(a=st.floats(1e-3, ALPHA_C1), s=st.floats(1e-3, 1 - 1e-3))
def test_remark2_aggressive_above_identity(a, s):
    with jax.enable_x64(True):
        assert curve_class(a) == "aggressive"
        assert _eps(s, a) > 0


@given(a=st.floats(ALPHA_C2, 1 - 1e-3), s=st.floats(1e-3, 1 - 1e-3))
def test_remark2_smooth_below_identity(a, s):
    with jax.enable_x64(True):
        assert curve_class(a) == "smooth"
        assert _eps(s, a) < 0


@given(a=st.floats(ALPHA_C1 + 1e-6, ALPHA_C2 - 1e-6), u=st.floats(1e-3, 1 - 1e-3))
def test_remark2_moderate_crosses_identity_once(a, u):
    with jax.enable_x64(True):
        assert curve_class(a) == "moderate"
        x_star = float(crossover(a))
        assert 0 < x_star < 1
        assert _eps(u * x_star, a) > 0  # above the identity before the crossing
        assert _eps(x_star + u * (1 - x_star), a) < 0  # below it after
        assert abs(_eps(x_star, a)) < 1e-12


def test_remark2_moderate_interval_as_stated_holds_at_half(x64):
    # The paper's [0, 0.5) / [0.5, 1) split is exact for alpha = 0.5.
    assert float(crossover(0.5)) == 0.5
    s = np.linspace(1e-3, 1 - 1e-3, 999)
    e = np.asarray(phi(s, 0.5)) - s
    assert np.all(e[s < 0.5 - 1e-9] > 0) and np.all(e[s > 0.5 + 1e-9] < 0)


@pytest.mark.parametrize("delta", [1e-9, 1e-6, 1e-3])
def test_remark2_either_side_of_critical_values(x64, delta):
    assert curve_class(ALPHA_C1) == "aggressive" and curve_class(ALPHA_C2) == "smooth"
    assert curve_class(ALPHA_C1 - delta) == "aggressive"
    assert curve_class(ALPHA_C1 + delta) == "moderate"
    assert curve_class(ALPHA_C2 - delta) == "moderate"
    assert curve_class(ALPHA_C2 + delta) == "smooth"
    # Just below ALPHA_C1 the curve stays above the identity; just above, it crosses it
    # close to sigma = 1 (and mirror-wise near 0 for ALPHA_C2).
    assert float(crossover(ALPHA_C1 - delta)) > 1 > float(crossover(ALPHA_C1 + delta))
    assert float(crossover(ALPHA_C2 + delta)) < 0 < float(crossover(ALPHA_C2 - delta))
    s = np.linspace(1e-2, 0.9, 200)
    assert np.all(np.asarray(phi(s, ALPHA_C1 - delta)) - s > 0)
    assert np.all(np.asarray(phi(s, ALPHA_C2 + delta)) - s < 0)


def test_curve_class_arrays():
    out = curve_class(np.array([0.25, 0.5, 0.75]))
    assert list(out) == ["aggressive", "moderate", "smooth"]


def test_jit_no_recompile_and_vmap_equals_loop(dtype):
    f = jax.jit(phi)
    s = jnp.linspace(-1, 1, 33, dtype=dtype)
    a = jnp.linspace(0.1, 0.9, 33, dtype=dtype)
    f(s, a)
    with jax.log_compiles(False):
        before = f._cache_size()
        f(s * 0.5, a)
        assert f._cache_size() == before
    v = jax.vmap(phi)(s, a)
    loop = jnp.stack([phi(si, ai) for si, ai in zip(s, a, strict=True)])
    np.testing.assert_array_equal(v, loop)
