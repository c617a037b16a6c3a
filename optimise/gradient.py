"""Many Chebyshev scalarisations minimised at once by gradient descent through the simulator.

Each of ``W`` weight vectors (:func:`optimise.weights_on_simplex`) owns one point ``z`` of the
unconstrained search space and minimises the augmented Chebyshev scalarisation of its
``[RMSE, TV]`` objectives (:func:`optimise.scalarise`), normalised by the ideal and nadir
points. All ``W`` flights batches are one :func:`optimise.evaluate` call; the ``W`` optimisers
are one optax transform (``clip_by_global_norm`` then ``adam``) vmapped over the weights, so
the clipping is per weight vector, not global.

Normalisation: the ideal is the per-objective minimum over every finite evaluation so far,
the nadir the per-objective maximum over the current archive front (see
:func:`ideal_nadir`); both are taken from the first batch of evaluations and updated from the
archive after every step. They are array leaves of the state, so updating them does not
recompile anything.

Failures: a point whose flights fail has ``inf`` objectives and a zero gradient (the
objective layer masks failed flights). Its optimiser state is not updated (no zero gradient
is fed to Adam) and the point backtracks half way towards the last point of that weight that
evaluated finite (``z_ok``), so a step into an unstable region is undone geometrically
instead of being stuck there.

The caller owns the loop: :func:`init`, then :func:`step` repeatedly (each returns the
evaluations it made, to be appended to an :class:`optimise.Archive`); :func:`run` is that
loop, returning the archive of every evaluation and its hypervolume history.
"""

from __future__ import annotations

import dataclasses
from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from fpid_jax.sensitivity import (
    DERIVATIVES,
    MODES,
    choose_derivative,
    for_gradients,
    value_and_jacobian,
)

from .archive import Archive, hv_history
from .indicators import non_dominated
from .objectives import SCALARISATIONS, evaluate, scalarise, weights_on_simplex
from .space import SearchSpace, sample

__all__ = [
    "GradientConfig",
    "GradientResult",
    "GradientState",
    "descend",
    "drive",
    "ideal_nadir",
    "init",
    "make_optimizer",
    "n_weights",
    "run",
    "scalarised_value_and_grad",
    "step",
]


@dataclasses.dataclass(frozen=True)
class GradientConfig:
    """Hyperparameters of the gradient driver (static: hashable, changing one recompiles).

    Attributes:
      n_weights: number ``W`` of weight vectors (scalarisations), >= 1.
      learning_rate: Adam step size, in units of ``z`` (dimensionless).
      steps: number of gradient steps of :func:`run`.
      clip_norm: maximum global norm of each weight vector's gradient (``clip_by_global_norm``).
      seed: seed of the initial points (when no ``z0`` is given).
      method: ``'chebyshev'`` (default) or ``'weighted_sum'``.
      tail: ``None`` (mean over seeds) or the CVaR level in [0, 1).
      backtrack: fraction of the way back to ``z_ok`` taken after a failed evaluation.
      mode: ``'forward'``, ``'reverse'`` or ``'smoothed'`` derivatives
        (``fpid_jax.sensitivity``); ``None`` picks by the number of free parameters
        (``fpid_jax.sensitivity.choose_derivative``).
      derivative: ``'exact'`` or ``'surrogate'``; ``None``: the surrogate on flights beyond
        ``fpid_jax.sensitivity.EXACT_MAX_FLIGHT_S``, the exact derivative on shorter ones.
    """

    n_weights: int = 8
    learning_rate: float = 0.05
    steps: int = 50
    clip_norm: float = 1.0
    seed: int = 0
    method: str = "chebyshev"
    tail: float | None = None
    backtrack: float = 0.5
    mode: str | None = None
    derivative: str | None = None

    def __post_init__(self):
        if not (isinstance(self.n_weights, int) and self.n_weights >= 1):
            raise ValueError(f"n_weights={self.n_weights!r} must be an integer >= 1")
        if not (isinstance(self.steps, int) and self.steps >= 0):
            raise ValueError(f"steps={self.steps!r} must be an integer >= 0")
        for name in ("learning_rate", "clip_norm"):
            if not float(getattr(self, name)) > 0.0:
                raise ValueError(f"{name}={getattr(self, name)!r} must be > 0")
        if not 0.0 < float(self.backtrack) <= 1.0:
            raise ValueError(f"backtrack={self.backtrack!r} must lie in (0, 1]")
        if self.method not in SCALARISATIONS:
            raise ValueError(f"method={self.method!r} is not one of {', '.join(SCALARISATIONS)}")
        if self.mode is not None and self.mode not in MODES:
            raise ValueError(f"mode={self.mode!r} is not one of {', '.join(MODES)}")
        if self.derivative is not None and self.derivative not in DERIVATIVES:
            raise ValueError(
                f"derivative={self.derivative!r} is not one of {', '.join(DERIVATIVES)}"
            )


class GradientState(NamedTuple):
    """State of the ``W`` gradient descents (a pytree of arrays).

    Attributes:
      z: ``(W, n_free)`` current points (to be evaluated by the next :func:`step`).
      z_ok: ``(W, n_free)`` last points of each weight whose evaluation was finite.
      opt_state: the optax state, every leaf with a leading ``(W,)`` axis.
      weights: ``(W, 2)`` weight vectors of the scalarisations.
      ideal: ``(2,)`` ideal point for normalisation (``[RMSE m, TV]``).
      nadir: ``(2,)`` nadir point for normalisation.
      count: ``()`` int32, number of steps taken.
    """

    z: jax.Array
    z_ok: jax.Array
    opt_state: Any
    weights: jax.Array
    ideal: jax.Array
    nadir: jax.Array
    count: jax.Array


class GradientResult(NamedTuple):
    """What :func:`run` returns.

    Attributes:
      state: the final :class:`GradientState`.
      archive: every evaluation (params ``z`` ``(n, n_free)``; info ``n_failed``,
        ``weight`` (index of the weight vector), ``step`` and ``flights``, those each row
        flew: ``S`` seeds times the derivative's ``flights_per_point``, twice in the first
        batch, which the first step flies again).
      hv: ``(n_batches,)`` hypervolume of the archive front after each batch (the first batch
        is the initial points); ``None`` when no reference point was given.
    """

    state: GradientState
    archive: Archive
    hv: np.ndarray | None


def make_optimizer(config: GradientConfig) -> optax.GradientTransformation:
    """``clip_by_global_norm(clip_norm)`` then ``adam(learning_rate)``, for one weight vector."""
    return optax.chain(
        optax.clip_by_global_norm(config.clip_norm), optax.adam(config.learning_rate)
    )


def ideal_nadir(objectives):
    """Ideal and nadir points of evaluated objectives (host NumPy).

    Args:
      objectives: ``(n, 2)`` objective values (inf for failures).

    Returns:
      ``(ideal (2,), nadir (2,))`` float64: the per-objective minimum of the finite rows and the
      per-objective maximum of the non-dominated ones. With no finite row, ``(0, 0)`` and
      ``(1, 1)`` (so that the normalisation is the identity).
    """
    f = np.asarray(objectives, np.float64)
    front = f[non_dominated(f)]
    if front.shape[0] == 0:
        return np.zeros(f.shape[-1]), np.ones(f.shape[-1])
    return front.min(axis=0), front.max(axis=0)


@partial(jax.jit, static_argnames=("space", "method", "tail", "mode", "derivative"))
def scalarised_value_and_grad(
    z,
    weights,
    ideal,
    nadir,
    scenario,
    seeds,
    space: SearchSpace,
    method: str = "chebyshev",
    tail=None,
    mode: str | None = None,
    derivative: str | None = None,
):
    """The scalarised objective of each point and its gradient, through the simulator.

    Jitted (``space``, ``method``, ``tail``, ``mode``, ``derivative`` static). The flights are
    flown in the blocks that suit derivatives, with the derivative
    ``fpid_jax.sensitivity.choose_derivative`` gives (``fpid_jax.sensitivity.for_gradients``).

    Args:
      z: ``(W, n_free)`` points, one per weight vector.
      weights: ``(W, 2)`` weight vectors.
      ideal, nadir: ``(2,)`` normalisation points.
      scenario: ``fpid_jax.Scenario``.
      seeds: ``(S,)`` integer seeds.
      space: the search space.
      method: the scalarisation (see :func:`optimise.scalarise`).
      tail: ``None`` or the CVaR level.
      mode: ``'forward'``, ``'reverse'``, ``'smoothed'`` or ``None`` (by the free
        parameters: ``fpid_jax.sensitivity.choose_derivative``).
      derivative: ``'exact'``, ``'surrogate'`` or ``None`` (by the flight's length).

    Returns:
      ``(values (W,), grads (W, n_free), objectives (W, 2), n_failed (W,) int32)``; ``values``
      is ``inf`` and ``grads`` zero where a flight failed (grads are always finite).
    """
    chosen = choose_derivative(space.n_free, scenario.duration, mode, derivative)
    scenario = for_gradients(scenario, chosen)

    def scalar(z):
        # Each value depends on its own row of z only (row-wise Jacobians). Smoothed
        # differences fly each point's 2n + 1 copies as consecutive rows: each copy takes its
        # point's weights.
        objs, n_failed = evaluate(scenario, space, z, seeds, tail)
        w = jnp.repeat(weights, z.shape[0] // weights.shape[0], axis=0)
        return scalarise(objs, w, ideal, nadir, method)[:, None], (objs, n_failed)

    values, jac, (objs, n_failed) = value_and_jacobian(scalar, z, mode=chosen.mode, has_aux=True)
    grads = jac[:, 0]
    grads = jnp.where(jnp.all(jnp.isfinite(grads), -1, keepdims=True), grads, 0.0)
    return values[:, 0], grads, objs, n_failed


def init(
    space: SearchSpace, key, config: GradientConfig, z0=None, dtype=jnp.float32
) -> GradientState:
    """Initial state: ``W`` points, a fresh optimiser state, and unit normalisation.

    The ideal and nadir are placeholders (0 and 1) until the first evaluations: :func:`run`
    sets them from its first batch (or call ``state._replace(ideal=..., nadir=...)`` with
    :func:`ideal_nadir` of that batch).

    Args:
      space: the search space.
      key: PRNG key for the initial points (used when ``z0`` is None).
      config: the driver's configuration.
      z0: optional ``(n_free,)`` or ``(W, n_free)`` initial points (broadcast to ``(W,)``).
      dtype: float dtype of the points.

    Returns:
      The :class:`GradientState`.
    """
    w = config.n_weights
    if z0 is None:
        z = sample(space, key, w, dtype)
    else:
        z = jnp.broadcast_to(jnp.asarray(z0, dtype), (w, space.n_free))
    opt_state = jax.vmap(make_optimizer(config).init)(z)
    return GradientState(
        z=z,
        z_ok=z,
        opt_state=opt_state,
        weights=jnp.asarray(weights_on_simplex(w), dtype),
        ideal=jnp.zeros(2, dtype),
        nadir=jnp.ones(2, dtype),
        count=jnp.zeros((), jnp.int32),
    )


@partial(jax.jit, static_argnames=("config",))
def _update(state: GradientState, grads, values, config: GradientConfig) -> GradientState:
    opt = make_optimizer(config)
    # optax's bias correction raises a Python float to the int32 step count: JAX's standard
    # promotion, whatever the caller asks of our code (the tests' strict promotion).
    with jax.numpy_dtype_promotion("standard"):
        updates, new_opt = jax.vmap(opt.update)(grads, state.opt_state, state.z)
    ok = jnp.isfinite(values)
    moved = state.z + updates
    back = state.z + config.backtrack * (state.z_ok - state.z)
    z = jnp.where(ok[:, None], moved, back).astype(state.z.dtype)
    keep = lambda new, old: jnp.where(  # noqa: E731
        jnp.reshape(ok, ok.shape + (1,) * (new.ndim - 1)), new, old
    )
    opt_state = jax.tree.map(keep, new_opt, state.opt_state)
    z_ok = jnp.where(ok[:, None], state.z, state.z_ok)
    return state._replace(z=z, z_ok=z_ok, opt_state=opt_state, count=state.count + 1)


def step(state: GradientState, scenario, space: SearchSpace, seeds, config: GradientConfig):
    """Evaluate the current points, then take one masked, clipped Adam step per weight.

    Two jitted pieces (the value and gradient, then the update); neither recompiles on a
    second call with the same shapes.

    Args:
      state: the current state (its ideal/nadir normalise the scalarisations).
      scenario: ``fpid_jax.Scenario``.
      space: the search space.
      seeds: ``(S,)`` integer seeds.
      config: the configuration.

    Returns:
      ``(state, info)``, ``info`` a dict of the evaluated batch: ``z`` ``(W, n_free)`` (the
      points evaluated, i.e. the input ``state.z``), ``objectives`` ``(W, 2)``, ``n_failed``
      ``(W,)``, ``values`` ``(W,)`` (scalarised, inf on failure), ``grads`` ``(W, n_free)``.
    """
    # Host copies of the (small) state: the previous step's outputs come back sharded over
    # the devices, and a committed sharding is part of jit's cache key, so feeding them back
    # as they are would compile both pieces a second time.
    state = jax.tree.map(np.asarray, state)
    values, grads, objs, n_failed = scalarised_value_and_grad(
        state.z,
        state.weights,
        state.ideal,
        state.nadir,
        scenario,
        seeds,
        space,
        config.method,
        config.tail,
        config.mode,
        config.derivative,
    )
    new = _update(state, grads, values, config)
    info = dict(z=state.z, objectives=objs, n_failed=n_failed, values=values, grads=grads)
    return new, info


def _append(archive: Archive, info, k: int, flights: int) -> Archive:
    w = info["z"].shape[0]
    return archive.append(
        np.asarray(info["z"]),
        np.asarray(info["objectives"]),
        {
            "n_failed": np.asarray(info["n_failed"]),
            "weight": np.arange(w),
            "step": np.full(w, k),
            "flights": np.full(w, flights),
        },
    )


def run(
    scenario,
    space: SearchSpace,
    seeds,
    config: GradientConfig,
    z0=None,
    ref=None,
    dtype=jnp.float32,
) -> GradientResult:
    """``config.steps`` gradient steps from ``W`` points, archiving every evaluation.

    The first batch (the initial points, evaluated without a step) sets the ideal and nadir;
    after each step they are recomputed from the whole archive (:func:`ideal_nadir`). The
    final points are evaluated too, so the archive holds ``steps + 1`` batches of ``W`` rows.

    Args:
      scenario: ``fpid_jax.Scenario``.
      space: the search space.
      seeds: ``(S,)`` integer seeds (the same at every step: common random numbers).
      config: the configuration.
      z0: optional initial point(s), ``(n_free,)`` or ``(W, n_free)``.
      ref: optional ``(2,)`` reference point for the hypervolume history.
      dtype: float dtype of the points.

    Returns:
      :class:`GradientResult`.
    """
    seeds = jnp.asarray(seeds)
    state = init(space, jax.random.key(config.seed), config, z0, dtype)
    chosen = choose_derivative(space.n_free, scenario.duration, config.mode, config.derivative)
    flights = int(seeds.shape[0]) * chosen.flights_per_point(space.n_free)  # a row's, a call

    def evaluated(state):  # objectives through the same compiled function as the steps
        _, _, objs, n_failed = scalarised_value_and_grad(
            state.z,
            state.weights,
            state.ideal,
            state.nadir,
            scenario,
            seeds,
            space,
            config.method,
            config.tail,
            config.mode,
            config.derivative,
        )
        return dict(z=state.z, objectives=objs, n_failed=n_failed)

    archive = _append(Archive(), evaluated(state), 0, flights * (1 + (config.steps > 0)))
    for k in range(config.steps):
        ideal, nadir = ideal_nadir(archive.objectives)
        state = state._replace(ideal=jnp.asarray(ideal, dtype), nadir=jnp.asarray(nadir, dtype))
        state, info = step(state, scenario, space, seeds, config)
        if k > 0:  # the first step re-evaluates the initial points: archived already
            archive = _append(archive, info, k, flights)
    archive = _append(archive, evaluated(state), config.steps, flights)
    hv = None if ref is None else hv_history(archive, ref)
    return GradientResult(state, archive, hv)


def descend(
    problem, z0, steps: int, seed: int, phase: str, learning_rate: float = 0.05, base_objs=None
) -> Archive:
    """``steps`` masked Adam steps of ``W = len(z0)`` Chebyshev scalarisations on
    ``problem``, every evaluation archived (info ``n_failed``, ``generation`` and ``flights``,
    those each row flew: S, times ``2 n + 1`` for a step of smoothed differences), with the
    problem's derivative (``Problem.gradient``).

    The ideal and nadir are recomputed before every step from everything evaluated so far,
    including ``base_objs`` (the objectives of an earlier phase, e.g. an NSGA-II archive);
    without them the initial points are evaluated first (generation -1).
    """
    w = z0.shape[0]
    seeds = problem.seeds
    cfg = GradientConfig(
        n_weights=w,
        steps=steps,
        learning_rate=learning_rate,
        seed=seed,
        mode=problem.mode,
        derivative=problem.derivative,
    )
    state = init(problem.space, jax.random.key(seed), cfg, z0)
    per_row = problem.n_seeds * problem.flights_per_point  # flights of a row of a step
    archive = Archive()
    if base_objs is None:  # a cold start: a forward evaluation of the initial points first
        objs, n_failed = problem.objective(phase, steps)(state.z)
        archive = archive.append(
            np.asarray(state.z),
            np.asarray(objs),
            {
                "n_failed": np.asarray(n_failed),
                "generation": np.full(w, -1),
                "flights": np.full(w, problem.n_seeds),
            },
        )
    base = np.zeros((0, 2)) if base_objs is None else np.asarray(base_objs)
    for k in range(steps):
        seen = base if archive.objectives is None else np.concatenate([base, archive.objectives])
        ideal, nadir = ideal_nadir(seen)
        state = state._replace(
            ideal=jnp.asarray(ideal, state.z.dtype), nadir=jnp.asarray(nadir, state.z.dtype)
        )
        state, info = problem.timed(step, state, problem.scenario, problem.space, seeds, cfg)
        archive = archive.append(
            np.asarray(info["z"]),
            np.asarray(info["objectives"]),
            {
                "n_failed": np.asarray(info["n_failed"]),
                "generation": np.full(w, k),
                "flights": np.full(w, per_row),
            },
        )
        problem.report(phase, k + 1, steps, w * per_row)
    return archive


def n_weights(population: int) -> int:
    """The ``'gradient'`` driver's scalarisations: one per member of the population (at least
    2), all flown and differentiated in one batched call."""
    return max(2, population)


def drive(problem, budget: int, population: int, seed: int):
    """The ``'gradient'`` driver: ``n_weights(population)`` scalarisations from random
    points (one forward evaluation), then as many steps as the rest of ``budget`` pays for in
    flights flown (``W S`` a step, ``(2 n + 1) W S`` with smoothed differences)."""
    w = n_weights(population)
    s = problem.n_seeds
    steps = max(0, (budget - w * s) // (w * s * problem.flights_per_point))
    z0 = sample(problem.space, jax.random.key(seed), w)
    archive = descend(problem, z0, steps, seed, "gradient step")
    info = {"steps": steps, "n_weights": w, "derivative": problem.gradient.record()}
    return [("gradient", archive)], info
