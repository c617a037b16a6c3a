"""Tuning one controller by CMA-ES (evosax's ask/tell) against the goals of
:mod:`optimise.tune`: the same goal, budget, margin and choice of the returned point, searched
by a population instead of a gradient step.

One CMA-ES (Hansen, 2016, "The CMA Evolution Strategy: A Tutorial") starts at ``z0`` with step
size ``std_init``. A candidate's fitness is the goal ``f`` when it keeps the budget less its
margin (``margin_se`` standard errors of the budgeted objective's mean over the seeds, as the
projected step keeps it) and otherwise the excess over it, shifted above every feasible
fitness of its generation, so that a candidate within the budget always ranks first
(feasibility first; Deb, 2000, "An efficient constraint handling method for genetic
algorithms"). A failed flight ranks last. The path returned is each generation's chosen
candidate (:func:`optimise.tune.choose` of the generation), so the result's choice over the
path is the choice over every candidate evaluated.

On the lab's tune race (the default model, PS-5's own RMSE and TV as budgets) it reaches the
tuning targets (a TV within 10 % of the front's lowest at the RMSE budget, an RMSE within 1 %
of its best under the TV budget) and the committed front sooner than the projected gradient
step, and goes beyond the front where the step stalls.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from .cmaes import _evosax  # evosax traced as its own code needs, whatever the caller's
from .space import SearchSpace
from .tune import (
    Goal,
    TuneConfig,
    TuneResult,
    choose,
    goal_coefficients,
    goal_terms,
    objectives_and_se,
)

__all__ = ["CMAESTuneConfig", "feasibility_first", "tune_cmaes"]


@dataclasses.dataclass(frozen=True)
class CMAESTuneConfig:
    """Hyperparameters of :func:`tune_cmaes` (static).

    Attributes:
      generations: ask/tell generations (>= 1); 48 of 16 candidates fly as many flights as
        60 steps of 13-point smoothed differences (:class:`optimise.tune.TuneConfig` with
        ``mode='smoothed'``; its default forward mode flies one point a step).
      population_size: candidates a generation (>= 4).
      std_init: the first step size, in unconstrained coordinates (0 < std <= 10).
      seed: PRNG seed of the search.
      margin_se: as :class:`optimise.tune.TuneConfig`.
    """

    generations: int = 48
    population_size: int = 16
    std_init: float = 0.3
    seed: int = 0
    margin_se: float = TuneConfig.margin_se

    def __post_init__(self):
        for name, low in (("generations", 1), ("population_size", 4)):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= low):
                raise ValueError(f"{name}={v!r} must be an integer >= {low}")
        v = float(self.std_init)
        if not (math.isfinite(v) and 0.0 < v <= 10.0):
            raise ValueError(f"std_init={self.std_init!r} is outside its range (0, 10]")
        v = float(self.margin_se)
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"margin_se={self.margin_se!r} must be a finite number >= 0")


@functools.lru_cache(maxsize=8)
def _es(population_size: int, n_dims: int):
    """evosax's CMA-ES and its jitted init/ask/tell (cached per shape)."""
    from evosax.algorithms import CMA_ES  # imported here: evosax pulls in flax

    es = CMA_ES(population_size=population_size, solution=jnp.zeros(n_dims))
    return es, *(jax.jit(_evosax(f)) for f in (es.init, es.ask, es.tell))


def feasibility_first(f, excess):
    """CMA-ES fitness (lower is better) of candidates with goal ``f`` and budget ``excess``
    (``g + m``; inf for a failed flight): ``f`` within the budget, else above every feasible
    value by 1 plus the excess (bounded, so float32 keeps the order)."""
    feasible = excess <= 0.0
    top = np.max(np.where(feasible, f, -np.inf), initial=0.0)
    return np.where(feasible, f, top + 1.0 + np.minimum(excess, 1e6))


def tune_cmaes(
    scenario,
    space: SearchSpace,
    z0,
    seeds,
    goal: Goal,
    config: CMAESTuneConfig | None = None,
    report: Callable | None = None,
) -> TuneResult:
    """Minimise ``goal`` by CMA-ES from ``z0`` (``(n_free,)`` unconstrained coordinates).

    ``report(generation, generations, objectives (2,), goal value)`` is called with the start
    (generation 0) and after every generation with its chosen candidate; a report returning
    ``True`` (nothing else) stops the search there.
    """
    config = CMAESTuneConfig() if config is None else config
    seeds = jnp.asarray(seeds)
    z0 = np.asarray(z0, np.float32)
    es, init, ask, tell = _es(config.population_size, z0.size)
    params = _evosax(lambda: es.default_params)().replace(
        std_init=jnp.asarray(config.std_init, jnp.float32)
    )
    key, k_init = jax.random.split(jax.random.key(config.seed))
    objs, se = (
        np.asarray(a, np.float64)
        for a in objectives_and_se(jnp.asarray(z0)[None], scenario, seeds, space)
    )
    if not np.all(np.isfinite(objs)):
        raise ValueError(
            "the start controller fails on the optimisation seeds (a flight "
            "diverged or crashed); start from one that flies"
        )
    scale = (float(objs[0, 0]), float(objs[0, 1]))
    _, cg, _ = goal_coefficients(goal, scale)
    zs, path, margins = [z0], [objs[0]], [config.margin_se * float(cg @ se[0])]
    if report is not None:
        report(0, config.generations, objs[0], float(goal_terms(objs[0], goal, scale)[0]))
    with jax.numpy_rank_promotion("allow"):  # traced here: evosax broadcasts by rank promotion
        state = init(k_init, jnp.asarray(z0), params)
        for k in range(1, config.generations + 1):
            key, k_ask, k_tell = jax.random.split(key, 3)
            pop, state = ask(k_ask, state, params)
            objs, se = (
                np.asarray(a, np.float64) for a in objectives_and_se(pop, scenario, seeds, space)
            )
            finite = np.all(np.isfinite(objs), axis=1)
            objs = np.where(finite[:, None], objs, np.inf)
            f, g = goal_terms(objs, goal, scale)
            margin = config.margin_se * (se @ cg)
            excess = np.where(finite, g + margin, np.inf)
            state = tell(
                k_tell, pop, jnp.asarray(feasibility_first(f, excess), jnp.float32), state, params
            )[0]
            i = choose(objs, margin, goal, scale)[2]
            zs.append(np.asarray(pop[i]))
            path.append(objs[i])
            margins.append(float(margin[i]))
            if report is not None and report(k, config.generations, objs[i], float(f[i])) is True:
                break
    objectives, margins = np.stack(path), np.asarray(margins)
    f_all, g_all, best, feasible = choose(objectives, margins, goal, scale)
    return TuneResult(
        np.stack(zs), objectives, f_all, g_all, np.zeros(len(zs)), best, feasible, scale, margins
    )
