"""Standard normal draws of many flights at once, batch-last, the same numbers as
``jax.random.normal``.

Each flight has its own PRNG key (derived from its seed); :func:`normal_batch_last` draws
``jax.random.normal(key, shape)`` for every key at once and returns the flights on the
trailing axis, bit for bit the numbers that ``jax.vmap`` of ``jax.random.normal`` gives
(with JAX's default ``jax_threefry_partitionable = True``), so a seed keeps its noise.

Why not vmap ``jax.random.normal``: on the CPU, JAX lowers its Threefry-2x32 primitive to a
rolled XLA loop over the rounds, which does not vectorise; here the 20 rounds are unrolled
into plain uint32 adds, rotations and xors over the (draw, flight) grid, which XLA fuses
into one vectorised loop (``python -m lab rng``, ``results/bench/rng.json``).

The stream: Threefry-2x32 with 20 rounds (Salmon et al., "Parallel random numbers: as easy
as 1, 2, 3", SC 2011) keyed by the flight's key, on the counter pair (0, i) for the i-th
draw in row-major order of ``shape``; the 32-bit word is the xor of the two output words;
its top 23 bits fill the mantissa of a float in [1, 2), which gives a uniform in
(-1, 1) and then ``sqrt(2) erfinv(u)``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["normal_batch_last", "threefry2x32"]

_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))
_PARITY = 0x1BD11BDA  # Threefry key-schedule constant


def threefry2x32(k0, k1, x0, x1):
    """Threefry-2x32-20 of the counter words ``(x0, x1)`` under the key ``(k0, k1)``.

    All four are uint32 arrays that broadcast together; returns the two output words.
    Equal to ``jax.extend.random.threefry2x32_p`` (tested), unrolled so XLA vectorises it.
    """
    u = jnp.uint32
    ks = (k0, k1, k0 ^ k1 ^ u(_PARITY))
    x0, x1 = x0 + ks[0], x1 + ks[1]
    for block in range(5):
        for rot in _ROTATIONS[block % 2]:
            x0 = x0 + x1
            x1 = (x1 << u(rot)) | (x1 >> u(32 - rot))
            x1 = x1 ^ x0
        x0 = x0 + ks[(block + 1) % 3]
        x1 = x1 + ks[(block + 2) % 3] + u(block + 1)
    return x0, x1


def normal_batch_last(keys, shape: tuple[int, ...]) -> jax.Array:
    """Float32 standard normals ``shape + (B,)`` for the ``(B,)`` typed PRNG keys ``keys``:
    ``[..., b]`` is ``jax.random.normal(keys[b], shape, jnp.float32)``."""
    size = math.prod(shape)
    if size >= 2**32:
        raise ValueError(f"normal_batch_last: {size} draws per key; at most 2**32 - 1")
    words = jax.random.key_data(keys)  # (B, 2) uint32
    lead = (1,) * len(shape)  # the keys on the trailing axis of the draws
    k0, k1 = words[:, 0].reshape(lead + (-1,)), words[:, 1].reshape(lead + (-1,))
    count = jnp.arange(size, dtype=jnp.uint32).reshape(shape + (1,))
    y0, y1 = threefry2x32(k0, k1, jnp.zeros_like(count), count)
    bits = y0 ^ y1
    # jax.random.uniform(key, shape, float32, lo, 1) with lo the float just above -1, as
    # jax.random.normal draws it, then its sqrt(2) erfinv(u).
    f32 = np.float32
    lo = np.nextafter(f32(-1.0), f32(0.0))
    one_bits = np.array(1.0, f32).view(np.uint32)
    floats = jax.lax.bitcast_convert_type((bits >> jnp.uint32(9)) | one_bits, jnp.float32)
    u = jnp.maximum(lo, (floats - f32(1.0)) * (f32(1.0) - lo) + lo)
    return f32(math.sqrt(2.0)) * jax.lax.erf_inv(u)
