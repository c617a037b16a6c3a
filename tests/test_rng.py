"""Tests for fpid_jax.rng: the batch-last normals are jax.random.normal's, bit for bit."""

from __future__ import annotations

import jax
import jax.extend.random as jex_random
import jax.numpy as jnp
import numpy as np
import pytest

from fpid_jax.rng import normal_batch_last, threefry2x32


def test_threefry_equals_jax_primitive():
    rng = np.random.default_rng(0)
    k0, k1, x0, x1 = (
        jnp.asarray(rng.integers(0, 2**32, 4096, dtype=np.uint64).astype(np.uint32))
        for _ in range(4)
    )
    want = jex_random.threefry2x32_p.bind(k0, k1, x0, x1)
    got = jax.jit(threefry2x32)(k0, k1, x0, x1)
    for w, g in zip(want, got, strict=True):
        np.testing.assert_array_equal(np.asarray(w), np.asarray(g))


@pytest.mark.parametrize("shape", [(100, 3), (20, 5), (7,), (3, 2, 5)])
def test_normal_batch_last_is_jax_random_normal(shape):
    # Keys as the simulator derives them: seed -> split -> fold_in(chunk) -> split.
    seeds = jnp.arange(-3, 61)
    keys = jax.vmap(
        lambda s: jax.random.split(jax.random.fold_in(jax.random.split(jax.random.key(s))[1], 5))[0]
    )(seeds)
    want = jax.vmap(lambda k: jax.random.normal(k, shape, jnp.float32), out_axes=-1)(keys)
    got = jax.jit(normal_batch_last, static_argnums=1)(keys, shape)
    assert got.shape == shape + (seeds.shape[0],) and got.dtype == jnp.float32
    np.testing.assert_array_equal(np.asarray(got).view(np.uint32), np.asarray(want).view(np.uint32))


def test_normal_batch_last_statistics():
    z = np.asarray(normal_batch_last(jax.random.split(jax.random.key(0), 256), (1000,)))
    assert abs(z.mean()) < 0.01 and abs(z.std() - 1.0) < 0.01
    # Neighbouring draws and neighbouring flights are uncorrelated.
    assert abs(np.corrcoef(z[:-1].ravel(), z[1:].ravel())[0, 1]) < 0.01
    assert abs(np.corrcoef(z[:, :-1].ravel(), z[:, 1:].ravel())[0, 1]) < 0.01
    assert np.isfinite(z).all()


def test_normal_batch_last_rejects_too_many_draws():
    with pytest.raises(ValueError, match="at most 2\\*\\*32"):
        normal_batch_last(jax.random.split(jax.random.key(0), 2), (2**16, 2**16))
