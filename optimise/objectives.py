"""Objectives over wind seeds: [RMSE, TV] statistics, failures, and scalarisations.

A parameter set is flown with every seed of a batch (common random numbers: a seed fixes the
wind and the sensor noise whatever the controller, see :mod:`fpid_jax.streams`). Its two
objectives, both minimised, are a statistic over the seeds of the RMSE (eq. 10, metres) and of
the total variation of the command (eq. 11, dimensionless):

- the mean (``tail=None``), or
- the conditional value at risk ``CVaR_alpha`` (``tail=alpha``): the mean of the worst
  ``1 - alpha`` fraction of the seeds, taken for each objective separately. With S seeds
  sorted ascending, order statistic i (1-based) has weight ``|[(i-1)/S, i/S] & [alpha, 1]|
  / (1 - alpha)``, the exact CVaR of the empirical distribution (Rockafellar-Uryasev); when
  ``(1 - alpha) S`` is an integer k this is the mean of the k largest values. ``alpha = 0``
  is the mean; ``alpha -> 1`` tends to the maximum.

A flight that is not ok (diverged or crashed; or any non-finite RMSE or TV) fails its
parameter set: the set's objectives are ``inf`` and it counts the failures in ``n_failed``.
Failures are never averaged away. Gradients are taken through the ok flights only (the failed
ones are masked before the statistic), so they stay finite wherever the objective is.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from fpid_jax.flight import simulate
from fpid_jax.metrics import STATUS_OK, Metrics

from .space import SearchSpace, to_params

__all__ = [
    "OBJECTIVE_NAMES",
    "SCALARISATIONS",
    "evaluate",
    "objectives_from_metrics",
    "scalarise",
    "seed_statistic",
    "simulator_objective",
    "weights_on_simplex",
]

OBJECTIVE_NAMES = ("rmse", "tv")
SCALARISATIONS = ("chebyshev", "weighted_sum")
AUGMENTATION = 1e-4  # rho of the augmented Chebyshev scalarisation (on normalised objectives)


def _check_tail(tail):
    if tail is None:
        return None
    tail = float(tail)
    if not 0.0 <= tail < 1.0:
        raise ValueError(f"tail={tail!r} is outside its range [0, 1) (CVaR level alpha)")
    return tail


def _cvar_weights(n: int, alpha: float) -> np.ndarray:
    """(n,) weights of the ascending order statistics for CVaR_alpha; they sum to 1."""
    edges = np.arange(n + 1) / n
    w = np.clip(np.minimum(edges[1:], 1.0) - np.maximum(edges[:-1], alpha), 0.0, None)
    return w / (1.0 - alpha)


def seed_statistic(values, ok, tail=None):
    """The statistic over seeds of per-flight values, with failed flights making it inf.

    Args:
      values: ``(..., S, K)`` per-flight objective values (e.g. RMSE and TV).
      ok: ``(..., S)`` bool, whether each flight is ok; flights whose values are not all finite
        are treated as failed too.
      tail: ``None`` for the mean over the S seeds, or the CVaR level ``alpha`` in [0, 1) for
        the mean of the worst ``1 - alpha`` fraction (each of the K columns separately).

    Returns:
      ``(stat (..., K), n_failed (...) int32)``; ``stat`` is ``inf`` in every column where any
      seed failed.

    Raises:
      ValueError: on ``tail`` outside [0, 1), mismatched shapes or no seeds.
    """
    tail = _check_tail(tail)
    values = jnp.asarray(values)
    values = values.astype(_float_dtype(values))
    ok = jnp.asarray(ok, bool)
    if values.ndim < 2 or ok.shape != values.shape[:-1]:
        raise ValueError(
            f"values {values.shape} and ok {ok.shape} must have shapes (..., S, K) and (..., S)"
        )
    n_seeds = values.shape[-2]
    if n_seeds == 0:
        raise ValueError("values has no seeds (S = 0); the statistic needs at least one")
    ok = ok & jnp.all(jnp.isfinite(values), axis=-1)
    n_failed = jnp.sum(~ok, axis=-1).astype(jnp.int32)
    # Mask the failed flights before the statistic, so no inf/nan reaches the gradient.
    safe = jnp.where(ok[..., None], values, 0.0)
    if tail is None:
        stat = jnp.mean(safe, axis=-2)
    else:
        w = jnp.asarray(_cvar_weights(n_seeds, tail), safe.dtype)
        stat = jnp.einsum("...sk,s->...k", jnp.sort(safe, axis=-2), w)
    stat = jnp.where((n_failed > 0)[..., None], jnp.inf, stat)
    return stat, n_failed


def objectives_from_metrics(metrics: Metrics, tail=None):
    """``[RMSE, TV]`` seed statistics of simulated flights.

    Args:
      metrics: ``fpid_jax.Metrics`` with leaves of shape ``(..., S)`` (as :func:`simulate`
        returns them).
      tail: ``None`` (mean over seeds) or the CVaR level in [0, 1).

    Returns:
      ``(objectives (..., 2), n_failed (...) int32)``: columns ``OBJECTIVE_NAMES`` (RMSE in
      metres, TV dimensionless), ``inf`` for a parameter set with any failed flight.
    """
    values = jnp.stack([metrics.rmse, metrics.tv], axis=-1)
    return seed_statistic(values, metrics.status == STATUS_OK, tail)


@partial(jax.jit, static_argnames=("tail",))
def evaluate(scenario, space: SearchSpace, z, seeds, tail=None):
    """Fly ``to_params(space, z)`` with every seed and return its objectives.

    Jitted (``tail`` static; a second call with the same shapes does not recompile).
    ``z`` may carry any batch shape (the flights are batched and sharded by
    :func:`fpid_jax.simulate`; no outer ``vmap`` is needed). Differentiable w.r.t. ``z``:
    the gradient is finite, and zero for a parameter set with a failed flight.

    Args:
      scenario: ``fpid_jax.Scenario`` (e.g. :func:`fpid_jax.paper_scenario`).
      space: the search space.
      z: ``(..., n_free)`` unconstrained coordinates.
      seeds: ``(S,)`` integer seeds (wind and sensor noise).
      tail: ``None`` for the mean over seeds, or the CVaR level ``alpha`` in [0, 1).

    Returns:
      ``(objectives (..., 2), n_failed (...) int32)``: ``[RMSE (m), TV]`` statistics over the
      seeds, ``inf`` where any of the S flights failed.
    """
    metrics = simulate(scenario, to_params(space, z), seeds)
    return objectives_from_metrics(metrics, tail)


def simulator_objective(scenario, space: SearchSpace, seeds, tail=None) -> Callable:
    """``z -> (objectives, n_failed)`` flying every point with every seed (one batched call).

    Batches of any shape are flattened to ``(n, n_free)`` first, so drivers with different
    batch shapes but the same number of points share one compiled simulation.
    """
    seeds = jnp.asarray(seeds)

    def fn(z):
        z = jnp.asarray(z)
        objs, n_failed = evaluate(scenario, space, z.reshape(-1, z.shape[-1]), seeds, tail)
        return objs.reshape(z.shape[:-1] + (2,)), n_failed.reshape(z.shape[:-1])

    return fn


def _float_dtype(x):
    dtype = jnp.result_type(x)
    return dtype if jnp.issubdtype(dtype, jnp.floating) else jnp.result_type(float)


def scalarise(objs, weights, ideal, nadir, method: str = "chebyshev", rho: float = AUGMENTATION):
    """One number per point from normalised objectives, for weight-sweeping optimisers.

    With ``f' = (f - ideal) / (nadir - ideal)`` (a span that is not positive counts as 1):

    - ``'chebyshev'``: ``max_i w_i f'_i + rho * sum_i f'_i``, the augmented weighted
      Chebyshev (Tchebycheff) scalarisation; every Pareto-optimal point, on convex and
      non-convex parts of the front alike, minimises it for some weights, and the small
      augmentation excludes weakly dominated minimisers;
    - ``'weighted_sum'``: ``sum_i w_i f'_i`` (reaches only the convex hull of the front).

    Args:
      objs: ``(..., M)`` objective values (minimised); a point with any non-finite value
        scores ``inf``.
      weights: ``(..., M)`` non-negative weights, broadcastable with ``objs``.
      ideal: ``(M,)`` (or broadcastable) the ideal point (per-objective best).
      nadir: ``(M,)`` (or broadcastable) the nadir point (per-objective worst on the front).
      method: ``'chebyshev'`` or ``'weighted_sum'``.
      rho: the augmentation coefficient of ``'chebyshev'``.

    Returns:
      ``(...)`` the scalarised values.

    Raises:
      ValueError: on an unknown ``method``.
    """
    if method not in SCALARISATIONS:
        raise ValueError(f"method={method!r} is not one of {', '.join(SCALARISATIONS)}")
    objs = jnp.asarray(objs)
    objs = objs.astype(_float_dtype(objs))
    weights, ideal, nadir = (jnp.asarray(a, objs.dtype) for a in (weights, ideal, nadir))
    objs, weights = jnp.broadcast_arrays(objs, weights)
    ideal, nadir = (jnp.broadcast_to(a, objs.shape) for a in (ideal, nadir))
    span = nadir - ideal
    span = jnp.where(span > 0, span, 1.0)
    # A point with a non-finite objective (a failed one) scores inf, also where its weight is
    # 0 (where 0 * inf would be nan); it is masked first so that gradients stay finite.
    finite = jnp.all(jnp.isfinite(objs), axis=-1)
    f = (jnp.where(finite[..., None], objs, ideal) - ideal) / span
    if method == "weighted_sum":
        value = jnp.sum(weights * f, axis=-1)
    else:
        value = jnp.max(weights * f, axis=-1) + rho * jnp.sum(f, axis=-1)
    return jnp.where(finite, value, jnp.inf)


def weights_on_simplex(n: int) -> np.ndarray:
    """``n`` weight vectors for two objectives whose Chebyshev optima spread along the front.

    The minimiser of ``max(w_1 f'_1, w_2 f'_2)`` lies on the ray ``w_1 f'_1 = w_2 f'_2`` from
    the ideal point (in normalised objectives); the weights here put those rays at equal
    angles ``theta_j = j pi / (2 (n - 1))`` from the f'_1 axis, ``w = (sin theta, cos theta)
    / (sin theta + cos theta)``. The first vector is ``(0, 1)`` (best TV), the last
    ``(1, 0)`` (best RMSE); ``n = 1`` gives ``(1/2, 1/2)``.

    Args:
      n: number of weight vectors, >= 1.

    Returns:
      ``(n, 2)`` float64 NumPy array, rows non-negative and summing to 1.
    """
    if not (isinstance(n, int | np.integer) and n >= 1):
        raise ValueError(f"n={n!r} must be an integer >= 1")
    if n == 1:
        return np.array([[0.5, 0.5]])
    theta = np.arange(n) * (math.pi / 2) / (n - 1)
    s, c = np.sin(theta), np.cos(theta)
    s[-1], c[-1] = 1.0, 0.0  # exact at pi / 2
    return np.stack([s, c], axis=-1) / (s + c)[:, None]
