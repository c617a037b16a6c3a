"""Gradient-based tuning of one controller: a scalar goal over [RMSE, TV], minimised by Adam
through the simulator from a start point.

Goals (objectives are the means over the optimisation seeds; ``r0``, ``t0`` those of the
start, so every goal is dimensionless and starts near 1):

- ``weight`` w in [0, 1]: minimise ``(1 - w) RMSE / r0 + w TV / t0``;
- ``max_tv`` X: minimise ``RMSE / r0`` subject to ``TV <= X``;
- ``max_rmse`` X: minimise ``TV / t0`` subject to ``RMSE <= X``.

A budget is handled by an augmented Lagrangian (Nocedal and Wright, 2006, sec. 17.4, for an
inequality ``g <= 0`` with ``g`` the relative excess over the budget): the step minimises
``f + (mu / 2) (max(0, lambda / mu + g)^2 - (lambda / mu)^2)``, and every ``lagrange_every``
steps the multiplier becomes ``max(0, lambda + mu g)``. Only the gradient of that penalised
goal is needed: exact, through the simulator in forward or reverse mode, on flights up to
``EXACT_MAX_FLIGHT_S``, and by smoothed central differences on longer ones, where the exact
gradient of a flight follows its chaotic detail (``fpid_jax.sensitivity``,
``fpid bench gradient-quality``).

Every evaluated point is kept (the path); the result is the best point of the path on the
optimisation seeds: the lowest goal among the points within the budget (or, if none is, the
one closest to it, marked infeasible). Held-out evaluation is the caller's.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from fpid_jax.sensitivity import for_gradients, value_and_jacobian

from .gradient import pick_mode
from .objectives import evaluate
from .space import SearchSpace

__all__ = ["GOALS", "Goal", "TuneConfig", "TuneResult", "goal_coefficients", "goal_terms",
           "tune"]

GOALS = ("weight", "max_tv", "max_rmse")
MAX_LEARNING_RATE = 1.0  # one unit of the unconstrained (logit) coordinates per step


@dataclasses.dataclass(frozen=True)
class Goal:
    """What to minimise (see the module docstring).

    Attributes:
      kind: one of ``GOALS``.
      value: the weight (in [0, 1]) or the budget (TV, or RMSE in m; finite and > 0).
    """

    kind: str
    value: float

    def __post_init__(self):
        if self.kind not in GOALS:
            raise ValueError(f"goal {self.kind!r} is not one of {', '.join(GOALS)}")
        v = float(self.value)
        if self.kind == "weight" and not 0.0 <= v <= 1.0:
            raise ValueError(f"--weight {self.value!r} is outside its range [0, 1]")
        if self.kind != "weight" and not (math.isfinite(v) and v > 0):
            name = "--max-tv" if self.kind == "max_tv" else "--max-rmse"
            raise ValueError(f"{name} {self.value!r} is not allowed; allowed: a finite "
                             "number > 0")
        object.__setattr__(self, "value", v)

    @property
    def constrained(self) -> bool:
        return self.kind != "weight"


@dataclasses.dataclass(frozen=True)
class TuneConfig:
    """Hyperparameters of :func:`tune` (static).

    Attributes:
      steps: Adam steps (>= 1).
      learning_rate: Adam step size in units of the unconstrained coordinates.
      clip_norm: largest gradient norm per step.
      penalty: ``mu`` of the augmented Lagrangian (on the relative budget excess).
      lagrange_every: steps between multiplier updates.
      mode: ``'forward'``, ``'reverse'``, ``'smoothed'`` or None (by flight length and
        parameter count, ``optimise.gradient.pick_mode``).
    """

    steps: int = 60
    learning_rate: float = 0.05
    clip_norm: float = 1.0
    penalty: float = 10.0
    lagrange_every: int = 10
    mode: str | None = None

    def __post_init__(self):
        if not (isinstance(self.steps, int) and self.steps >= 1):
            raise ValueError(f"steps={self.steps!r} must be an integer >= 1")
        for name in ("learning_rate", "clip_norm", "penalty"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={getattr(self, name)!r} must be a finite number > 0")
        if self.learning_rate > MAX_LEARNING_RATE:
            raise ValueError(f"learning_rate={self.learning_rate!r} is outside the allowed range "
                             f"(0, {MAX_LEARNING_RATE:g}]: Adam's step is in the unconstrained "
                             "coordinates, where a step of more drives every parameter to the "
                             "edge of its box")
        if not (isinstance(self.lagrange_every, int) and self.lagrange_every >= 1):
            raise ValueError(f"lagrange_every={self.lagrange_every!r} must be an integer >= 1")


class TuneResult(NamedTuple):
    """What :func:`tune` returns (host NumPy).

    Attributes:
      z: ``(steps + 1, n_free)`` the path, the start first.
      objectives: ``(steps + 1, 2)`` [RMSE, TV] of each point on the optimisation seeds.
      goal: ``(steps + 1,)`` the goal's objective ``f`` of each point (inf on failure).
      excess: ``(steps + 1,)`` relative excess over the budget ``g`` (0 without one).
      multiplier: ``(steps + 1,)`` the Lagrange multiplier at each step.
      best: index of the chosen point in the path.
      feasible: whether the chosen point is within the budget.
      scale: ``(r0, t0)`` the start's objectives.
    """

    z: np.ndarray
    objectives: np.ndarray
    goal: np.ndarray
    excess: np.ndarray
    multiplier: np.ndarray
    best: int
    feasible: bool
    scale: tuple[float, float]


def goal_coefficients(goal: Goal, scale):
    """The goal and the budget excess are linear in [RMSE, TV]: ``(cf (2,), cg (2,), g0)``
    with ``f = cf . objs`` and ``g = cg . objs + g0`` (``cg = 0``, ``g0 = 0`` for a weight)."""
    r0, t0 = scale
    w = goal.value
    if goal.kind == "weight":
        return np.array([(1.0 - w) / r0, w / t0]), np.zeros(2), 0.0
    if goal.kind == "max_tv":
        return np.array([1.0 / r0, 0.0]), np.array([0.0, 1.0 / w]), -1.0
    return np.array([0.0, 1.0 / t0]), np.array([1.0 / w, 0.0]), -1.0


def goal_terms(objs, goal: Goal, scale):
    """``(f, g)`` of objectives ``objs (..., 2)`` (host arrays): the goal and the relative
    budget excess (0 for a weight); a failed objective (inf) the goal ignores stays out."""
    cf, cg, g0 = goal_coefficients(goal, scale)
    objs = np.asarray(objs, np.float64)

    def dot(c):
        with np.errstate(invalid="ignore"):
            return np.sum(np.where(c == 0, 0.0, objs * c), axis=-1)

    return dot(cf), dot(cg) + g0


@partial(jax.jit, static_argnames=("space", "mode"))
def _objectives_and_jacobian(z, scenario, seeds, space, mode):
    """[RMSE, TV] on the seeds and their Jacobian with respect to ``z``: the goal, its
    budget and the multiplier are applied on the host (they are linear in the objectives),
    so one compiled step serves every goal and the start's scales need no second call."""
    return value_and_jacobian(lambda z: evaluate(scenario, space, z, seeds), z, mode=mode,
                              has_aux=True)


def tune(scenario, space: SearchSpace, z0, seeds, goal: Goal, config: TuneConfig | None = None,
         report: Callable | None = None) -> TuneResult:
    """Minimise ``goal`` from ``z0`` (``(n_free,)`` unconstrained coordinates).

    ``report(step, steps, objectives (2,), goal value)`` is called after every evaluation.
    A failed evaluation (a flight not ok) has no gradient: the step backtracks half way to
    the last point that flew (the optimiser state is kept).
    """
    config = TuneConfig() if config is None else config
    seeds = jnp.asarray(seeds)
    sc = for_gradients(scenario)
    mode = pick_mode(space.n_free, config.mode, scenario.duration)
    opt = optax.chain(optax.clip_by_global_norm(config.clip_norm),
                      optax.adam(config.learning_rate))
    z = np.asarray(z0, np.float32)[None]
    state = opt.init(jnp.asarray(z))
    multiplier, scale = 0.0, None
    zs, objs_all, mults = [], [], []
    z_ok = z
    for k in range(config.steps + 1):
        objs, jac, _ = (np.asarray(a, np.float64) for a in _objectives_and_jacobian(
            jnp.asarray(z), sc, seeds, space, mode))
        if scale is None:  # the start's objectives set the scales
            if not np.all(np.isfinite(objs)):
                raise ValueError("the start controller fails on the optimisation seeds (a "
                                 "flight diverged or crashed); start from one that flies")
            scale = (float(objs[0, 0]), float(objs[0, 1]))
            cf, cg, _ = goal_coefficients(goal, scale)
        zs.append(z[0].copy())
        objs_all.append(objs[0])
        mults.append(multiplier)
        f, g = (float(a) for a in goal_terms(objs[0], goal, scale))
        # The augmented Lagrangian's gradient: f + (mu / 2)(max(0, lambda / mu + g)^2 - ...).
        pull = max(0.0, multiplier / config.penalty + g) if math.isfinite(g) else 0.0
        grad = ((cf + config.penalty * pull * cg) @ jac[0])[None].astype(np.float32)
        if report is not None:
            report(k, config.steps, objs[0], f)
        if k == config.steps:
            break
        if np.all(np.isfinite(objs)):
            z_ok = z
            updates, state = opt.update(jnp.asarray(grad), state, jnp.asarray(z))
            z = np.asarray(jnp.asarray(z) + updates, np.float32)
        else:
            z = (z + 0.5 * (z_ok - z)).astype(np.float32)
        if goal.constrained and (k + 1) % config.lagrange_every == 0 and math.isfinite(g):
            multiplier = max(0.0, multiplier + config.penalty * g)
    objectives = np.stack(objs_all)
    f_all, g_all = (np.asarray(a, np.float64) for a in goal_terms(objectives, goal, scale))
    finite = np.all(np.isfinite(objectives), axis=1)
    f_all = np.where(finite, f_all, np.inf)
    g_all = np.where(finite, g_all, np.inf)
    feasible = finite & (g_all <= 0.0)
    if feasible.any():
        best = int(np.argmin(np.where(feasible, f_all, np.inf)))
    else:
        best = int(np.argmin(g_all))
    return TuneResult(np.stack(zs), objectives, f_all, g_all, np.asarray(mults), best,
                      bool(feasible[best]), scale)
