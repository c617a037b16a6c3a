"""CMA-ES on many Chebyshev scalarisations at once: one evosax CMA-ES (its ask/tell API) per
weight vector of :func:`optimise.weights_on_simplex`, vmapped over the weights, each
minimising the augmented Chebyshev scalarisation (:func:`optimise.scalarise`) of the
unconstrained ``z``. Ideal and nadir come from the first generation and are updated from the
archive after each one (:func:`optimise.gradient.ideal_nadir`). The ``W x P`` candidates of
a generation are one objective call; failed candidates score ``inf`` (evosax ranks them
last).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from .archive import Archive, EvolutionResult, hv_history
from .gradient import ideal_nadir
from .objectives import SCALARISATIONS, scalarise, weights_on_simplex

__all__ = ["CMAESConfig", "drive", "run_cmaes"]


@dataclasses.dataclass(frozen=True)
class CMAESConfig:
    """Hyperparameters of :func:`run_cmaes`.

    Attributes:
      n_weights: number ``W`` of weight vectors (one CMA-ES each).
      population_size: candidates per CMA-ES per generation (``P``).
      generations: number of ask/tell generations.
      std_init: initial step size in ``z`` (dimensionless).
      seed: PRNG seed.
      method: ``'chebyshev'`` or ``'weighted_sum'``.
    """

    n_weights: int = 8
    population_size: int = 8
    generations: int = 30
    std_init: float = 1.0
    seed: int = 0
    method: str = "chebyshev"

    def __post_init__(self):
        for name, low in (("n_weights", 1), ("population_size", 2), ("generations", 0)):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= low):
                raise ValueError(f"{name}={v!r} must be an integer >= {low}")
        if not float(self.std_init) > 0.0:
            raise ValueError(f"std_init={self.std_init!r} must be > 0")
        if self.method not in SCALARISATIONS:
            raise ValueError(f"method={self.method!r} is not one of {', '.join(SCALARISATIONS)}")


@functools.lru_cache(maxsize=16)
def _cmaes_fns(population_size: int, n_dims: int, method: str):
    """Vmapped, jitted init/ask/tell of one evosax CMA-ES per weight (cached per shape)."""
    from evosax.algorithms import CMA_ES  # imported here: evosax pulls in flax

    es = CMA_ES(population_size=population_size, solution=jnp.zeros(n_dims))
    init = jax.jit(jax.vmap(_evosax(es.init), in_axes=(0, 0, None)))
    ask = jax.jit(jax.vmap(_evosax(es.ask), in_axes=(0, 0, None)))
    es_tell = jax.vmap(_evosax(es.tell), in_axes=(0, 0, 0, 0, None))

    @jax.jit
    def tell(keys, population, objs, weights, ideal, nadir, state, params):
        # (W, P, M) objectives -> (W, P) fitness of each weight's own scalarisation
        fitness = scalarise(objs, weights[:, None, :], ideal, nadir, method)
        return es_tell(keys, population, fitness, state, params)[0]

    return es, init, ask, tell


def _evosax(f):
    """evosax's ``f`` traced with implicit rank promotion allowed and JAX's standard dtype
    promotion, whatever the caller asks of its own code (the tests refuse both): evosax
    broadcasts by rank and multiplies floats by booleans."""

    @functools.wraps(f)
    def call(*args):
        with jax.numpy_rank_promotion("allow"), jax.numpy_dtype_promotion("standard"):
            return f(*args)

    return call


def run_cmaes(
    objective_fn: Callable, n_dims: int, config: CMAESConfig, ref, mean0=None, dtype=jnp.float32
) -> EvolutionResult:
    """``W`` CMA-ES runs, one per Chebyshev scalarisation, vmapped over the weights.

    Args:
      objective_fn: ``x (W, P, n_dims) -> (objectives (W, P, M), n_failed (W, P))``.
      n_dims: length of the searched vector (``space.n_free`` for the simulator).
      config: the configuration.
      ref: ``(M,)`` reference point of the hypervolume history (M = 2).
      mean0: optional initial mean(s), ``(n_dims,)`` or ``(W, n_dims)`` (default 0, i.e. the
        middle of every box for the simulator's ``z``).
      dtype: float dtype of the searched vectors.

    Returns:
      :class:`EvolutionResult` with ``generations`` batches of ``W * P`` rows (params ``z``
      ``(n, n_dims)``; ``info['weight']`` the weight index of each row).
    """
    w, p = config.n_weights, config.population_size
    es, init, ask, tell = _cmaes_fns(p, n_dims, config.method)
    params = _evosax(lambda: es.default_params)().replace(
        std_init=jnp.asarray(config.std_init, dtype)
    )
    weights = jnp.asarray(weights_on_simplex(w), dtype)
    mean0 = jnp.zeros(n_dims, dtype) if mean0 is None else jnp.asarray(mean0, dtype)
    mean0 = jnp.broadcast_to(mean0, (w, n_dims))
    key = jax.random.key(config.seed)
    key, sub = jax.random.split(key)
    state = init(jax.random.split(sub, w), mean0, params)
    archive = Archive()
    for g in range(config.generations):
        key, k_ask, k_tell = jax.random.split(key, 3)
        population, state = ask(jax.random.split(k_ask, w), state, params)
        objs, n_failed = objective_fn(population)
        archive = archive.append(
            np.asarray(population),
            np.asarray(objs),
            {
                "n_failed": np.asarray(n_failed),
                "generation": np.full((w, p), g),
                "weight": np.broadcast_to(np.arange(w)[:, None], (w, p)),
            },
        )
        ideal, nadir = ideal_nadir(archive.objectives)
        state = tell(
            jax.random.split(k_tell, w),
            population,
            np.asarray(objs, dtype),
            weights,
            jnp.asarray(ideal, dtype),
            jnp.asarray(nadir, dtype),
            state,
            params,
        )
    return EvolutionResult(archive, hv_history(archive, ref))


def drive(problem, budget: int, population: int, seed: int):
    """The ``'cmaes'`` driver: ``population // 8`` scalarisations of ``population //
    (population // 8)`` candidates each, as many generations as ``budget`` pays for."""
    w = max(1, population // 8)
    p = population // w
    gens = budget // (w * p * problem.n_seeds)
    cfg = CMAESConfig(n_weights=w, population_size=p, generations=gens, seed=seed)
    res = run_cmaes(
        problem.objective("cmaes generation", gens), problem.space.n_free, cfg, problem.ref
    )
    return [("cmaes", res.archive)], {
        "generations": gens,
        "n_weights": w,
        "population_per_weight": p,
    }
