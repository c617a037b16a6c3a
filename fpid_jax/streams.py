"""A flight's random numbers: which key draws which numbers, so that every way of flying a
flight (batched, blocked, sharded, one at a time) sees the same wind and sensor noise.

A flight's seed alone fixes them (common random numbers: flights with one seed share wind
and noise whatever the controller). The seed's key splits into a wind key (the gust
schedule, :func:`fpid_jax.wind.wind_init`) and a noise key. The flight's ticks are cut into
chunks of at most ``MAX_CHUNK``; chunk ``i``'s key, ``fold_in(noise key, i)``, splits into the
keys of its ``(chunk, 3)`` sensor normals and its ``(chunk // every, N_WIND_NOISE)`` turbulence
normals (one row per step of the Dryden filter, stepped every ``every`` ticks), drawn as
``jax.random.normal`` draws them, in float32 (a seed gives the same noise in float64).
"""

from __future__ import annotations

import jax

__all__ = ["MAX_CHUNK", "N_SENSOR_NOISE", "chunk_keys", "chunking", "flight_keys"]

N_SENSOR_NOISE = 3  # normals per sensor sample (x, y, z)
MAX_CHUNK = 100  # ticks of noise and wind generated at once


def flight_keys(seed):
    """``(wind key, noise key)`` of a flight's integer seed."""
    keys = jax.random.split(jax.random.key(seed))
    return keys[0], keys[1]


def chunk_keys(noise_key, i):
    """``(sensor key, turbulence key)`` of chunk ``i`` of a flight."""
    sub = jax.random.split(jax.random.fold_in(noise_key, i))
    return sub[0], sub[1]


def chunking(n: int, every: int) -> tuple[int, int]:
    """(ticks per chunk, ticks per turbulence step) of a flight of ``n`` ticks whose
    turbulence is asked to step every ``every`` ticks: the chunk divides ``n`` and is a
    multiple of the turbulence step, which falls back to a divisor of ``every`` that divides
    ``n`` if ``every`` does not."""
    for e in range(every, 0, -1):
        if every % e == 0 and n % e == 0:
            break
    chunk = max(c for c in range(e, min(n, max(MAX_CHUNK, e)) + 1, e) if n % c == 0)
    return chunk, e
