"""NSGA-II (Deb et al. 2002) and its SMS-EMOA selection, in JAX.

Fast non-dominated sorting, crowding distance, binary tournament on (rank, crowding), SBX
crossover and polynomial mutation in the unit box ``[0, 1]^n``. :func:`nsga2_step` (survival
of parents plus offspring, then variation) is one jitted function; :func:`run_nsga2` is the
host loop, one batched objective call per generation. For the simulator the unit box is
mapped to ``z`` by ``logit`` (:func:`optimise.unit_to_z`), i.e. uniform in each parameter's
box.

The same loop with SMS-EMOA's survival (Beume, Naujoks & Emmerich 2007), selected by
``NSGA2Config(survival="hypervolume")``: the last front that does not fit is truncated by
removing, one point at a time, the point of least exclusive hypervolume contribution against
the driver's reference point (:func:`hv_contribution`, exact for two objectives), and
tournaments compare (rank, contribution). SMS-EMOA proper is steady-state (one offspring per
generation); this is its batched (mu + mu) form, so that a generation is one batched objective
call.

Failed evaluations (any non-finite objective) rank behind every finite point.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .archive import Archive, EvolutionResult, append_generation, hv_history
from .space import unit_to_z

__all__ = [
    "NSGA2Config",
    "NSGA2State",
    "SURVIVALS",
    "crowding_distance",
    "drive_nsga2",
    "drive_sms_emoa",
    "hv_contribution",
    "non_dominated_rank",
    "nsga2_ask",
    "nsga2_init",
    "nsga2_step",
    "nsga2_tell",
    "run_nsga2",
]


SURVIVALS = ("crowding", "hypervolume")


# --- NSGA-II --------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class NSGA2Config:
    """Hyperparameters of NSGA-II (static).

    Attributes:
      population_size: ``N`` parents (and ``N`` offspring per generation), even.
      generations: number of generations after the initial population.
      eta_c: distribution index of SBX crossover.
      eta_m: distribution index of polynomial mutation.
      p_crossover: probability that a pair of parents is crossed.
      p_mutation: per-coordinate mutation probability (``None``: ``1 / n_dims``).
      survival: ``"crowding"`` (NSGA-II: the last front is cut by crowding distance) or
        ``"hypervolume"`` (SMS-EMOA: cut by least hypervolume contribution, two objectives).
      seed: PRNG seed.
    """

    population_size: int = 32
    generations: int = 30
    eta_c: float = 15.0
    eta_m: float = 20.0
    p_crossover: float = 0.9
    p_mutation: float | None = None
    survival: str = "crowding"
    seed: int = 0

    def __post_init__(self):
        n = self.population_size
        if not (isinstance(n, int) and n >= 4 and n % 2 == 0):
            raise ValueError(f"population_size={n!r} must be an even integer >= 4")
        if not (isinstance(self.generations, int) and self.generations >= 0):
            raise ValueError(f"generations={self.generations!r} must be an integer >= 0")
        if self.survival not in SURVIVALS:
            raise ValueError(f"survival={self.survival!r} is not one of {SURVIVALS}")

    def operators(self) -> NSGA2Config:
        """This configuration with the seed and the generation count normalised out: the
        static argument of the jitted ask/step, so that runs with another seed or length
        reuse the compiled programs."""
        return dataclasses.replace(self, generations=0, seed=0)


class NSGA2State(NamedTuple):
    """NSGA-II population (a pytree of arrays).

    Attributes:
      x: ``(N, n)`` parents in the unit box.
      f: ``(N, M)`` their objectives (minimised; inf for failures).
      rank: ``(N,)`` int32 non-domination rank (0 = first front; failures rank ``N``).
      crowding: ``(N,)`` the diversity score within the rank, larger is better: crowding
        distance (inf at a front's extremes), or under ``survival="hypervolume"`` the
        hypervolume contribution (:func:`hv_contribution`).
      key: PRNG key.
    """

    x: jax.Array
    f: jax.Array
    rank: jax.Array
    crowding: jax.Array
    key: jax.Array


def non_dominated_rank(f):
    """Fast non-dominated sorting: the front index of every point (minimisation).

    O(N^2 M) domination matrix, then fronts peeled one at a time (a ``while_loop``).

    Args:
      f: ``(N, M)`` objectives.

    Returns:
      ``(N,)`` int32: 0 for the first front, 1 for the next, ...; ``N`` for rows with a
      non-finite value (they are placed behind every finite row).
    """
    f = jnp.asarray(f)
    n = f.shape[0]
    finite = jnp.all(jnp.isfinite(f), axis=-1)
    le = jnp.all(f[:, None, :] <= f[None, :, :], axis=-1)
    lt = jnp.any(f[:, None, :] < f[None, :, :], axis=-1)
    dom = le & lt & finite[:, None] & finite[None, :]  # dom[i, j]: i dominates j
    rank0 = jnp.where(finite, -1, n).astype(jnp.int32)

    def cond(c):
        rank, _ = c
        return jnp.any(rank < 0)

    def body(c):
        rank, r = c
        left = rank < 0
        dominated = jnp.any(dom & left[:, None], axis=0)
        rank = jnp.where(left & ~dominated, r, rank)
        return rank, r + 1

    rank, _ = jax.lax.while_loop(cond, body, (rank0, jnp.int32(0)))
    return rank


class _FrontNeighbours(NamedTuple):
    order: jax.Array  # permutation sorting the rows by front, then by the keys
    rank: jax.Array  # the sorted rows' front labels
    v: jax.Array  # the sorted rows
    prev: jax.Array  # each sorted row's predecessor (itself for the first)
    nxt: jax.Array  # each sorted row's successor (itself for the last)
    has_prev: jax.Array  # the predecessor is in the same front
    has_next: jax.Array  # the successor is in the same front


def _front_neighbours(v, rank, keys) -> _FrontNeighbours:
    """Rows of ``v`` sorted by front label, then by ``keys`` (least significant first, as
    ``jnp.lexsort``), with their neighbours along that order and whether those are in the
    same front: the common part of crowding distance and hypervolume contribution."""
    order = jnp.lexsort((*keys, rank))
    r, v = rank[order], v[order]
    same = r[1:] == r[:-1]
    return _FrontNeighbours(
        order,
        r,
        v,
        jnp.concatenate([v[:1], v[:-1]]),
        jnp.concatenate([v[1:], v[-1:]]),
        jnp.r_[False, same],
        jnp.r_[same, False],
    )


def crowding_distance(f, rank):
    """Crowding distance of every point within its front (Deb et al. 2002).

    Per objective, sorted within the front: the extremes get ``inf``, the others the gap
    between their neighbours divided by the front's range of that objective; summed over
    objectives. Non-finite rows get 0.

    Args:
      f: ``(N, M)`` objectives.
      rank: ``(N,)`` int front indices (:func:`non_dominated_rank`).

    Returns:
      ``(N,)`` crowding distances.
    """
    f = jnp.asarray(f)
    n, m = f.shape
    finite = jnp.all(jnp.isfinite(f), axis=-1)
    g = jnp.where(finite[:, None], f, 0.0)
    dist = jnp.zeros(n, f.dtype)
    for k in range(m):
        s = _front_neighbours(g[:, k], rank, (g[:, k],))
        lo = jax.ops.segment_min(s.v, s.rank, num_segments=n + 1)[s.rank]
        hi = jax.ops.segment_max(s.v, s.rank, num_segments=n + 1)[s.rank]
        span = jnp.where(hi > lo, hi - lo, 1.0)
        d = jnp.where(s.has_prev & s.has_next, (s.nxt - s.prev) / span, jnp.inf)
        dist = dist.at[s.order].add(d)
    return jnp.where(finite, dist, 0.0)


def hv_contribution(f, rank, ref=None):
    """Exclusive hypervolume contribution of every point to its own front (two objectives).

    Within a front sorted by the first objective (so the second decreases), a point's
    contribution is the rectangle between it and its two neighbours,
    ``(f1[next] - f1[i]) * (f2[prev] - f2[i])``; a duplicate gets 0. Without ``ref`` the two
    extremes of a front get ``inf``. With a reference point ``ref`` the contribution is the
    exact one to the front's hypervolume against ``ref`` (a missing neighbour is the
    reference point, a neighbour beyond it is cut at it), and a point outside the box
    ``f < ref`` gets minus its relative excess ``sum(max(f / ref - 1, 0))`` (the farther out,
    the lower). Non-finite rows get 0.

    Args:
      f: ``(N, 2)`` objectives.
      rank: ``(N,)`` int front indices (:func:`non_dominated_rank`); any integer labels
        work, points are compared only with points of the same label.
      ref: optional ``(2,)`` positive reference point.

    Returns:
      ``(N,)`` contributions.
    """
    f = jnp.asarray(f)
    if f.shape[-1] != 2:
        raise ValueError(f"hv_contribution needs two objectives, got f of shape {f.shape}")
    finite = jnp.all(jnp.isfinite(f), axis=-1)
    g = jnp.where(finite[:, None], f, 0.0)
    s = _front_neighbours(g, rank, (-g[:, 1], g[:, 0]))
    v, prev, nxt = s.v, s.prev, s.nxt
    if ref is None:
        c = jnp.where(
            s.has_prev & s.has_next, (nxt[:, 0] - v[:, 0]) * (prev[:, 1] - v[:, 1]), jnp.inf
        )
    else:
        ref = jnp.asarray(ref, f.dtype)
        right = jnp.where(s.has_next, jnp.minimum(nxt[:, 0], ref[0]), ref[0])
        up = jnp.where(s.has_prev, jnp.minimum(prev[:, 1], ref[1]), ref[1])
        inside = (v[:, 0] < ref[0]) & (v[:, 1] < ref[1])
        scale = jnp.broadcast_to(jnp.abs(ref), v.shape)
        excess = jnp.sum(jnp.maximum(v / scale - 1.0, 0.0), axis=-1)
        c = jnp.where(inside, (right - v[:, 0]) * (up - v[:, 1]), -excess)
    out = jnp.zeros(f.shape[0], f.dtype).at[s.order].set(c.astype(f.dtype))
    return jnp.where(finite, out, 0.0)


def _hv_truncate(f, rank, n, ref):
    """Indices of the ``n`` survivors of SMS-EMOA's selection from ``f (2n, 2)``: every front
    that fits whole, then the critical front cut by removing its least contributor (its
    contributions recomputed after each removal)."""
    m = f.shape[0]
    crit = jnp.sort(rank)[n - 1]
    n_remove = jnp.sum(rank <= crit) - n
    removed_label = jnp.int32(m + 1)  # removed points leave the front (their own label)

    def body(i, label):
        contrib = hv_contribution(f, label, ref)
        cand = jnp.where(label == crit, contrib, jnp.inf)
        worst = jnp.argmin(cand)
        return jnp.where((i < n_remove) & (jnp.arange(m) == worst), removed_label, label)

    label = jax.lax.fori_loop(0, m - n, body, rank.astype(jnp.int32))
    return jnp.argsort(label, stable=True)[:n]


def _diversity(f, rank, survival: str, ref):
    if survival == "hypervolume":
        return hv_contribution(f, rank, ref)
    return crowding_distance(f, rank)


def _better(rank, crowd, i, j):
    return (rank[i] < rank[j]) | ((rank[i] == rank[j]) & (crowd[i] > crowd[j]))


def _tournament(key, rank, crowd, n):
    a, b = jax.random.randint(key, (2, n), 0, rank.shape[0])
    return jnp.where(_better(rank, crowd, a, b), a, b)


def _sbx(key, p1, p2, eta, prob):
    """SBX crossover (Deb & Agrawal 1995) of parent pairs in the unit box, clipped to it."""
    k1, k2, k3 = jax.random.split(key, 3)
    u = jax.random.uniform(k1, p1.shape, p1.dtype)
    beta = jnp.where(u <= 0.5, (2 * u) ** (1 / (eta + 1)), (1 / (2 * (1 - u))) ** (1 / (eta + 1)))
    mean, half = 0.5 * (p1 + p2), 0.5 * jnp.abs(p2 - p1)
    c1, c2 = mean - beta * half * jnp.sign(p2 - p1), mean + beta * half * jnp.sign(p2 - p1)
    swap = jax.random.bernoulli(k2, 0.5, p1.shape)  # which child gets which side
    c1, c2 = jnp.where(swap, c2, c1), jnp.where(swap, c1, c2)
    cross = jax.random.bernoulli(k3, prob, p1.shape[:1])[:, None]
    c1, c2 = jnp.where(cross, c1, p1), jnp.where(cross, c2, p2)
    return jnp.clip(c1, 0.0, 1.0), jnp.clip(c2, 0.0, 1.0)


def _polynomial_mutation(key, x, eta, prob):
    """Bounded polynomial mutation (Deb & Goyal 1996) in the unit box."""
    k1, k2 = jax.random.split(key)
    u = jax.random.uniform(k1, x.shape, x.dtype)
    mut = 1.0 / (eta + 1.0)
    lo = (2 * u + (1 - 2 * u) * (1 - x) ** (eta + 1)) ** mut - 1
    hi = 1 - (2 * (1 - u) + 2 * (u - 0.5) * x ** (eta + 1)) ** mut
    delta = jnp.where(u < 0.5, lo, hi)
    do = jax.random.bernoulli(k2, prob, x.shape)
    return jnp.clip(jnp.where(do, x + delta, x), 0.0, 1.0)


def _host(state: NSGA2State) -> NSGA2State:
    """Host copies of the arrays of a state (its key stays a device key)."""
    return state._replace(
        **{k: np.asarray(getattr(state, k)) for k in ("x", "f", "rank", "crowding")}
    )


@partial(jax.jit, static_argnames=("survival",))
def nsga2_init(key, x, f, survival: str = "crowding", ref=None) -> NSGA2State:
    """State of an evaluated initial population ``x (N, n)`` with objectives ``f (N, M)``
    (``ref``: the reference point of the hypervolume survival, see :func:`nsga2_tell`)."""
    f = jnp.asarray(f, x.dtype)
    rank = non_dominated_rank(f)
    return NSGA2State(x, f, rank, _diversity(f, rank, survival, ref), key)


@partial(jax.jit, static_argnames=("config",))
def nsga2_ask(state: NSGA2State, config: NSGA2Config):
    """``N`` offspring by binary tournament, SBX and polynomial mutation.

    Returns:
      ``(offspring (N, n), state)`` (the state's key advanced).
    """
    n, d = state.x.shape
    key, k_sel, k_sbx, k_mut = jax.random.split(state.key, 4)
    idx = _tournament(k_sel, state.rank, state.crowding, n)
    p1, p2 = state.x[idx[0::2]], state.x[idx[1::2]]
    c1, c2 = _sbx(k_sbx, p1, p2, config.eta_c, config.p_crossover)
    children = jnp.concatenate([c1, c2])
    prob = 1.0 / d if config.p_mutation is None else config.p_mutation
    children = _polynomial_mutation(k_mut, children, config.eta_m, prob)
    return children.astype(state.x.dtype), state._replace(key=key)


@partial(jax.jit, static_argnames=("survival",))
def nsga2_tell(state: NSGA2State, x, f, survival: str = "crowding", ref=None) -> NSGA2State:
    """Elitist survival of the best ``N`` of parents and offspring: by (rank, -crowding), or
    under ``survival="hypervolume"`` by SMS-EMOA's least-contributor truncation
    (:func:`hv_contribution`; against the reference point ``ref`` when given, so that the
    population gathers inside the box ``f < ref``; without it a front's extremes are kept)."""
    n = state.x.shape[0]
    x_all = jnp.concatenate([state.x, x.astype(state.x.dtype)])
    f_all = jnp.concatenate([state.f, jnp.asarray(f, state.f.dtype)])
    rank = non_dominated_rank(f_all)
    if survival == "hypervolume":
        keep = _hv_truncate(f_all, rank, n, ref)
    else:
        keep = jnp.lexsort((-crowding_distance(f_all, rank), rank))[:n]
    x_new, f_new = x_all[keep], f_all[keep]
    # Survival keeps whole fronts and part of the last one, so each survivor keeps its rank
    # (failures are relabelled from 2N to N, as non_dominated_rank does for N rows).
    rank_new = jnp.where(rank[keep] == rank.shape[0], n, rank[keep])
    return NSGA2State(x_new, f_new, rank_new, _diversity(f_new, rank_new, survival, ref), state.key)


@partial(jax.jit, static_argnames=("config",))
def nsga2_step(state: NSGA2State, x, f, config: NSGA2Config, ref=None):
    """One generation: survival of parents plus evaluated offspring, then new offspring.

    Args:
      state: the parents.
      x: ``(N, n)`` evaluated offspring (unit box).
      f: ``(N, M)`` their objectives.
      config: the configuration (static).
      ref: optional ``(M,)`` reference point of the hypervolume survival.

    Returns:
      ``(state, offspring (N, n))``: the survivors and the next offspring to evaluate.
    """
    state = nsga2_tell(state, x, f, config.survival, ref)
    children, state = nsga2_ask(state, config)
    return state, children


def run_nsga2(
    objective_fn: Callable,
    n_dims: int,
    config: NSGA2Config,
    ref,
    decode: Callable | None = None,
    dtype=jnp.float32,
) -> EvolutionResult:
    """NSGA-II in the unit box, one batched objective call per generation.

    Args:
      objective_fn: ``y (N, n_dims) -> (objectives (N, M), n_failed (N,))`` with
        ``y = decode(u)`` (e.g. :func:`simulator_objective` with ``decode=unit_to_z``).
      n_dims: number of searched coordinates.
      config: the configuration.
      ref: ``(M,)`` reference point of the hypervolume history; under
        ``survival="hypervolume"`` also the reference point of the selection (the search
        gathers inside the box it bounds, the region the hypervolume measures).
      decode: map from the unit box to the objective's input (default: identity); the
        archive stores the decoded vectors.
      dtype: float dtype of the population.

    Returns:
      :class:`EvolutionResult` with ``generations + 1`` batches of ``N`` rows.
    """
    decode = decode or (lambda u: u)
    operators = config.operators()
    key = jax.random.key(config.seed)
    key, sub = jax.random.split(key)
    u = jax.random.uniform(sub, (config.population_size, n_dims), dtype)
    y = decode(u)
    objs, n_failed = objective_fn(y)
    archive = append_generation(Archive(), y, objs, n_failed, 0)
    sel_ref = np.asarray(ref, np.dtype(dtype)) if config.survival == "hypervolume" else None
    state = nsga2_init(key, u, np.asarray(objs), config.survival, sel_ref)
    children, state = nsga2_ask(state, operators)
    for g in range(1, config.generations + 1):
        y = decode(children)
        objs, n_failed = objective_fn(y)
        archive = append_generation(archive, y, objs, n_failed, g)
        # host copies: sharded objectives would be a new cache key of the jitted step
        state, children = nsga2_step(
            _host(state), np.asarray(children), np.asarray(objs), operators, sel_ref
        )
    return EvolutionResult(archive, hv_history(archive, ref))


def drive_nsga2(problem, budget: int, population: int, seed: int, survival: str = "crowding"):
    """The ``'nsga2'`` driver (``'sms-emoa'`` with ``survival="hypervolume"``): a population
    of ``population``, ``budget // (population * S) - 1`` generations after the first."""
    name = "nsga2" if survival == "crowding" else "sms-emoa"
    gens = budget // (population * problem.n_seeds) - 1
    cfg = NSGA2Config(population_size=population, generations=gens, seed=seed, survival=survival)
    res = run_nsga2(
        problem.objective(f"{name} generation", gens),
        problem.space.n_free,
        cfg,
        problem.ref,
        decode=unit_to_z,
    )
    return [(name, res.archive)], {"generations": gens}


def drive_sms_emoa(problem, budget: int, population: int, seed: int):
    """The ``'sms-emoa'`` driver: :func:`drive_nsga2` with the hypervolume survival."""
    return drive_nsga2(problem, budget, population, seed, survival="hypervolume")
