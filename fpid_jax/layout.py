"""The flight loop's layout, said where a flight's scalar meets its vectors.

In the flight loop (``fpid_jax.rollout``) every leaf carries the flights on its trailing
axes: a scalar parameter or state is ``batch``, a 3-vector ``(3, *batch)``, the rotors
``(4, *batch)``; one flight is ``batch = ()``. A scalar meets a vector of the same flights
with unit axes in front of its flight axes; :func:`per_flight` puts them there, where
NumPy's implicit rank promotion would (the tests make that promotion an error: it broadcasts
a wrong shape as readily as a right one).
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["per_flight"]


def per_flight(s, like):
    """The per-flight scalar ``s`` (``batch``) shaped to meet ``like`` (``(n, *batch)``): unit
    axes in front of its own, to ``like``'s rank (the broadcast rank promotion makes, so the
    same program). ``s`` as it is without axes (one flight, or a Python number: a scalar
    broadcasts without rank promotion) or at ``like``'s rank."""
    extra = jnp.ndim(like) - jnp.ndim(s)
    if jnp.ndim(s) == 0 or extra <= 0:
        return s
    return jnp.expand_dims(s, tuple(range(extra)))
