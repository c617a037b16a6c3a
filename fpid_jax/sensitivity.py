"""Derivatives of flights, for row-wise objectives of many parameter sets: exact, in forward
mode (tangents carried through the scan with the state) or reverse mode (the checkpointed
adjoint), or smoothed (central differences flown in the same batched call).

The exact modes are plain JAX transformations of :func:`fpid_jax.simulate`; what this module
adds is the two things that make them pay on many flights:

- Block size. A derivative's working set per flight is several times a forward flight's (P
  tangents, or the adjoint's residuals), so the flights of one device are flown in smaller
  blocks, one after another, which keeps a tick's arrays in cache: :func:`for_gradients`
  sets ``Scenario.block_flights`` to ``GRADIENT_BLOCK_FLIGHTS``, the best of the block sizes
  ``fpid bench gradient`` measures.
- Row-wise Jacobians. An optimiser evaluates W points at once and wants each point's
  derivatives with respect to its own n coordinates. Since point w's objectives depend on row
  w only, n tangents (the k-th unit vector in every row at once) give all W Jacobians in
  forward mode, and m cotangents (one per objective) in reverse mode: the cost depends on n
  or on m, never on W.

Noise and wind do not depend on any controller parameter: JAX carries no tangent and no
cotangent through them (symbolic zeros), whatever mode.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from .batch import flights
from .metrics import Metrics

__all__ = [
    "DEFAULT_SMOOTHING_STEP",
    "GRADIENT_BLOCK_FLIGHTS",
    "MODES",
    "for_gradients",
    "simulate_jvp",
    "value_and_jacobian",
]

MODES = ("forward", "reverse", "smoothed")

#: Step of the ``'smoothed'`` mode's central differences, in the unconstrained coordinates of
#: ``optimise.SearchSpace`` (``python -m lab gradient-quality`` compares 0.01 and 0.1).
DEFAULT_SMOOTHING_STEP = 0.1

#: Flights per device per block when derivatives are taken (``fpid bench gradient``
#: measures the time per flight of value and gradient against this block size).
GRADIENT_BLOCK_FLIGHTS = 256


def for_gradients(scenario, **derivative):
    """``scenario`` flown in blocks of at most ``GRADIENT_BLOCK_FLIGHTS`` flights per device:
    the same flights and results (to float rounding), faster derivatives. ``derivative``
    sets how they are taken (``tangent_window_s``, ``soft_bound``: ``fpid_jax.surrogates``;
    the values unchanged); the scenario's own settings otherwise."""
    unknown = set(derivative) - {"tangent_window_s", "soft_bound"}
    if unknown:
        raise TypeError(f"for_gradients() got unknown options {sorted(unknown)}")
    return scenario.replace(
        block_flights=min(scenario.block_flights, GRADIENT_BLOCK_FLIGHTS), **derivative
    )


def simulate_jvp(scenario, controller, seeds, tangents) -> tuple[Metrics, Metrics]:
    """``simulate``'s metrics and their derivatives along P directions of the controller.

    Args:
      scenario, controller, seeds: as for :func:`fpid_jax.simulate`.
      tangents: a pytree like ``controller`` whose every leaf has a leading axis P (the
        directions), the rest broadcastable to that leaf.

    Returns:
      ``(metrics, d_metrics)``: ``d_metrics`` leaves have a leading axis P, then the metrics'
      shape (the status leaf's tangent is float0, as for any integer output). Not jitted:
      call it inside your own ``jax.jit``.
    """
    seeds = jnp.asarray(seeds)

    def fly(c):
        return flights(scenario, c, seeds, record=False)

    def one(t):
        t = jax.tree.map(
            lambda d, c: jnp.broadcast_to(jnp.asarray(d, jnp.result_type(c)), jnp.shape(c)),
            t,
            controller,
        )
        return jax.jvp(fly, (controller,), (t,))

    return jax.vmap(one, out_axes=(None, 0))(tangents)


def value_and_jacobian(
    f: Callable,
    z,
    *args,
    mode: str = "forward",
    has_aux: bool = False,
    step: float = DEFAULT_SMOOTHING_STEP,
):
    """Values and row-wise Jacobians of ``f(z, *args)``.

    ``f`` maps ``z`` of shape ``(..., n)`` to ``(..., m)`` with row ``i`` of its output
    depending on row ``i`` of ``z`` only (as an objective of many parameter sets does).

    Args:
      f: the function; its output is floating.
      z: ``(..., n)`` points.
      *args: further arguments of ``f`` (not differentiated).
      mode: ``'forward'`` (n tangents through the flights, no stored trajectory: memory does
        not grow with the flight's length) or ``'reverse'`` (m cotangents through the
        checkpointed adjoint): exact derivatives; or ``'smoothed'``: central differences
        at ``step`` along each coordinate, the 2n shifted copies of every row flown in the
        same call as the rows themselves (2n + 1 evaluations), the derivative of the
        objective averaged over the step. Over long flights the exact derivative of a flight
        follows its chaotic detail, and the smoothed one is what a descent needs
        (``python -m lab gradient-quality``).
      has_aux: ``f`` returns ``(values, aux)``; ``aux`` is returned as it is.

    Returns:
      ``(values (..., m), jacobian (..., m, n))`` (and ``aux`` with ``has_aux``); the
      Jacobian is 0 in every row whose values are not all finite (a failed flight has no
      derivative), and finite elsewhere unless the flights' derivatives overflow.

    Raises:
      ValueError: on an unknown ``mode``.
    """
    if mode not in MODES:
        raise ValueError(f"mode={mode!r} is not one of {', '.join(MODES)}")
    z = jnp.asarray(z)
    n = z.shape[-1]

    def fz(z):
        return f(z, *args) if has_aux else (f(z, *args), None)

    if mode == "smoothed":
        shifts = step * jnp.concatenate([jnp.eye(n, dtype=z.dtype), -jnp.eye(n, dtype=z.dtype)])
        shifts = shifts.reshape((1,) * (z.ndim - 1) + shifts.shape)
        batch = jnp.concatenate([z[..., None, :], z[..., None, :] + shifts], axis=-2)
        out, aux_all = fz(batch.reshape((-1, n)))
        out = out.reshape(z.shape[:-1] + (2 * n + 1,) + out.shape[1:])
        values = out[..., 0, :]
        jac = jnp.swapaxes((out[..., 1 : n + 1, :] - out[..., n + 1 :, :]) / (2 * step), -1, -2)
        batch_axis = z.ndim - 1  # the axis of the 2n + 1 copies after the reshape

        def centre(a):
            a = a.reshape(z.shape[:-1] + (2 * n + 1,) + a.shape[1:])
            return jnp.take(a, 0, axis=batch_axis)

        aux = None if aux_all is None else jax.tree.map(centre, aux_all)
    elif mode == "forward":
        basis = jnp.broadcast_to(
            jnp.eye(n, dtype=z.dtype).reshape((n,) + (1,) * (z.ndim - 1) + (n,)), (n,) + z.shape
        )
        values, d, aux = jax.vmap(
            lambda t: jax.jvp(fz, (z,), (t,), has_aux=True), out_axes=(None, 0, None)
        )(basis)
        jac = jnp.moveaxis(d, 0, -1)  # (n, ..., m) -> (..., m, n)
    else:
        values, pullback, aux = jax.vjp(fz, z, has_aux=True)
        m = values.shape[-1]
        eye = jnp.eye(m, dtype=values.dtype).reshape((m,) + (1,) * (values.ndim - 1) + (m,))
        (d,) = jax.vmap(pullback)(jnp.broadcast_to(eye, (m,) + values.shape))
        jac = jnp.moveaxis(d, 0, -2)  # (m, ..., n) -> (..., m, n)
    finite = jnp.all(jnp.isfinite(values), axis=-1)[..., None, None]
    jac = jnp.where(finite & jnp.isfinite(jac), jac, 0.0)
    return (values, jac, aux) if has_aux else (values, jac)
