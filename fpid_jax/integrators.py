"""Explicit fixed-step integrators over pytrees: ``step(f, y, dt) -> y(t + dt)``.

``f(y)`` returns the time derivative of the pytree ``y`` (same structure); inputs that are
constant over the step (zero-order-held commands, wind) are closed over by the caller.

With ``scratch`` (any pytree of arrays): ``step(f, y, dt, scratch) -> (y(t + dt), scratch)``
where ``f(y, scratch) -> (dy/dt, scratch)``. The scratch is working memory the derivative may
overwrite (``fpid_jax.plant`` stores each stage's sines and cosines there): it is carried
through the stages, so XLA updates it in place instead of allocating it per stage.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["INTEGRATORS", "euler", "midpoint", "rk4"]


def _axpy(a, x, y):
    return jax.tree.map(lambda xi, yi: yi + a * xi, x, y)


def _with_scratch(method):
    """``method(f, y, dt, scratch) -> (y, scratch)`` as the public ``step`` of the module
    docstring (without scratch, ``f(y)`` and ``y`` alone)."""

    def step(f, y, dt, scratch=None):
        if scratch is None:
            return method(lambda y_, s: (f(y_), s), y, dt, ())[0]
        return method(f, y, dt, scratch)

    step.__name__, step.__doc__ = method.__name__, method.__doc__
    return step


@_with_scratch
def euler(f, y, dt, scratch):
    """Forward Euler, order 1."""
    k, scratch = f(y, scratch)
    return _axpy(dt, k, y), scratch


@_with_scratch
def midpoint(f, y, dt, scratch):
    """Explicit midpoint (RK2), order 2."""
    k, scratch = f(y, scratch)
    k, scratch = f(_axpy(0.5 * dt, k, y), scratch)
    return _axpy(dt, k, y), scratch


@_with_scratch
def rk4(f, y, dt, scratch):
    """Classical Runge-Kutta, order 4.

    The four stages run as one loop (``fori_loop``), so each stage's derivative is computed
    once into memory and read by the next stage and by the weighted sum. Written out in full,
    XLA fuses the last stage's derivative into the final sum: on the CPU that fusion mixes
    (3, B) arithmetic with the per-row formulas of eq. (2) and compiles to a scalar loop.
    Same operations in the same order (the same
    values, up to the sign of a zero); the derivative is also compiled once, not four times.
    """

    def stage(i, carry):
        y_stage, acc, scratch = carry
        k, scratch = f(y_stage, scratch)
        weight = jnp.where((i == 1) | (i == 2), 2.0, 1.0)  # k1 + 2 k2 + 2 k3 + k4
        step = jnp.where(i == 2, dt, 0.5 * dt)  # next stage at y + dt/2 k1, dt/2 k2, dt k3
        acc = jax.tree.map(lambda a, ki: a + weight * ki, acc, k)
        return _axpy(step, k, y), acc, scratch

    _, acc, scratch = jax.lax.fori_loop(0, 4, stage, (y, jax.tree.map(jnp.zeros_like, y), scratch))
    return jax.tree.map(lambda yi, a: yi + a * (dt / 6.0), y, acc), scratch


INTEGRATORS = {"euler": euler, "midpoint": midpoint, "rk4": rk4}
