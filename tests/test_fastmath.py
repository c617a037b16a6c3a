"""The simulator's sine/cosine against NumPy, in both dtypes, with derivatives."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fpid_jax.fastmath import sincos


@pytest.mark.parametrize("scale", [0.5, np.pi, 10.0, 1e3])
def test_sincos_accuracy(dtype, scale):
    x = np.random.default_rng(0).uniform(-scale, scale, 100_000)
    x = np.asarray(x, dtype)
    s, c = sincos(jnp.asarray(x))
    assert s.dtype == dtype and c.dtype == dtype
    ref = x.astype(np.float64)
    tol = 2e-7 if dtype == jnp.float32 else 5e-16
    tol *= 1 + scale / 100  # range-reduction error grows with |x| / pi
    np.testing.assert_allclose(np.asarray(s, np.float64), np.sin(ref), atol=tol, rtol=0)
    np.testing.assert_allclose(np.asarray(c, np.float64), np.cos(ref), atol=tol, rtol=0)


def test_sincos_special_points(x64):
    x = jnp.array([0.0, np.pi / 2, -np.pi / 2, np.pi, -np.pi, 2 * np.pi, 1e-300])
    s, c = sincos(x)
    np.testing.assert_allclose(s, np.sin(np.asarray(x)), atol=1e-15)
    np.testing.assert_allclose(c, np.cos(np.asarray(x)), atol=1e-15)
    assert float(s[0]) == 0.0 and float(c[0]) == 1.0


def test_sincos_derivatives(x64):
    x = jnp.linspace(-4, 4, 33)
    ds = jax.vmap(jax.grad(lambda t: sincos(t)[0]))(x)
    dc = jax.vmap(jax.grad(lambda t: sincos(t)[1]))(x)
    np.testing.assert_allclose(ds, np.cos(np.asarray(x)), atol=1e-15)
    np.testing.assert_allclose(dc, -np.sin(np.asarray(x)), atol=1e-15)
    d2 = jax.grad(jax.grad(lambda t: sincos(t)[0]))(0.7)
    assert float(d2) == pytest.approx(-np.sin(0.7), abs=1e-15)


def test_sin_reduced(dtype):
    from fpid_jax.fastmath import sin_reduced

    x = jnp.linspace(-np.pi / 2, np.pi / 2, 10001, dtype=dtype)
    tol = 2e-7 if dtype == jnp.float32 else 5e-16
    np.testing.assert_allclose(
        np.asarray(sin_reduced(x), np.float64), np.sin(np.asarray(x, np.float64)), atol=tol
    )
    assert float(sin_reduced(jnp.zeros((), dtype))) == 0.0
