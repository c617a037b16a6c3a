"""The plain flight loop: one flight at a time, none of ``fpid_jax.rollout``'s speed tricks.

:func:`fly_one` is the loop as the style guide writes it: one flight's ``lax.scan`` over its
chunks of ticks, the chunk's noise drawn by ``jax.random.normal`` from the keys of
``fpid_jax.streams``, the wind generated for this flight alone, the tick of
``fpid_jax.tick`` with (3,) leaves, no scratch buffer, no look-ahead, no copies per seed; batch
it with ``jax.vmap``. It flies the same flights as :func:`fpid_jax.simulate` (to float32
rounding: XLA compiles the two layouts differently), which makes it the test oracle of the
fast path and the baseline ``fpid bench sim`` compares the fast path against.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .control import controller_init, controller_valid
from .metrics import Metrics, metrics_init
from .plant import plant_init
from .rollout import finish, loop_init, loop_setup, tick_inputs
from .streams import N_SENSOR_NOISE, chunk_keys, flight_keys
from .tick import tick
from .wind import N_WIND_NOISE, wind_init, wind_series

__all__ = ["fly_one", "simulate_plain"]


def fly_one(sc, gains, seed, record: bool = False):
    """One flight of the unbatched scenario ``sc`` (scalar and (3,) leaves) with unbatched
    ``gains`` and an integer ``seed``: its ``Metrics`` (and ``Trajectory`` with ``record``)."""
    dtype = sc.reference.p.dtype
    dt = sc.dt
    sched, h_len, static_read, chunk, every = loop_setup(sc)
    wind_key, noise_key = flight_keys(seed)
    x0 = plant_init(sc.reference.p[0], sc.reference.v[0], sc.vehicle, dtype)
    state = loop_init(
        sc, x0, h_len, controller_init(gains, dtype), metrics_init(dtype, controller_valid(gains))
    )
    wind0 = wind_init(sc.wind, wind_key, sc.duration, sc.max_gusts)

    def chunk_body(carry, xs):
        state, wind_state = carry
        i, inp = xs
        sensor_key, turb_key = chunk_keys(noise_key, i)
        noise = jax.random.normal(sensor_key, (chunk, N_SENSOR_NOISE), jnp.float32)
        turb = jax.random.normal(turb_key, (chunk // every, N_WIND_NOISE), jnp.float32)
        t0 = (i * chunk).astype(dtype) * dt
        wind_state, wind = wind_series(sc.wind, wind_state, turb.astype(dtype), t0, dt, every)

        def tick_body(state, xs):
            inp_k, noise_k, wind_k = xs
            state, _, row = tick(
                sc,
                gains,
                state,
                inp_k,
                noise_k.astype(dtype),
                wind_k,
                static_read,
                record=record,
                jet=sc.wind.jet,
            )
            return state, row

        state, rows = jax.lax.scan(tick_body, state, (inp, noise, wind))
        return (state, wind_state), rows

    (state, _), rows = jax.lax.scan(
        chunk_body, (state, wind0), tick_inputs(sc, sched, chunk, dtype, False)
    )
    return finish(sc, state, rows, record)


def simulate_plain(sc, gains, seeds) -> Metrics:
    """:func:`fly_one` of every seed (S,) with one unbatched scenario and gains, vmapped:
    leaves of shape (S,). Jit it at the call site."""
    return jax.vmap(lambda s: fly_one(sc, gains, s))(jnp.asarray(seeds))
