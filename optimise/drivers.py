"""The optimisers by name, behind one signature (``optimise.problem``), and what runs them.

``DRIVERS[method](problem, budget, population, seed) -> (phases, info)``; :func:`optimise`
runs one and merges its phases into one archive; :func:`warm_up` compiles every batch shape
a set of methods flies, so that timed runs measure search, not compilation.
"""

from __future__ import annotations

import time

import jax
import numpy as np

from . import cmaes, gradient, hybrid, nsga2, psl, pymoo_nsga2, random_search
from .archive import Archive
from .objectives import simulator_objective
from .space import sample

__all__ = ["DEFAULT_BUDGET", "DEFAULT_METHOD", "DEFAULT_POPULATION", "DEFAULT_SPACE",
           "DRIVERS", "GRADIENT_METHODS", "METHODS",
           "combine", "min_budget", "optimise", "warm_up"]

DRIVERS = {
    "hybrid": hybrid.drive,
    "nsga2": nsga2.drive_nsga2,
    "sms-emoa": nsga2.drive_sms_emoa,
    "cmaes": cmaes.drive,
    "gradient": gradient.drive,
    "psl": psl.drive,
    "random": random_search.drive,
    "pymoo-nsga2": pymoo_nsga2.drive,
}
METHODS = tuple(DRIVERS)
DEFAULT_METHOD = "sms-emoa"  # chosen by measurement: fpid bench pareto, results/pareto/compare.md
# The controller family fpid pareto searches unless told, chosen by measurement (fpid bench
# spaces, results/spaces/compare.md): no richer family's held-out hypervolume beat the paper's
# beyond two standard errors at equal wall time, and the paper's front is the one the lab's ROS
# parameters can carry.
DEFAULT_SPACE = "paper"
GRADIENT_METHODS = ("gradient", "psl")  # flights cost a derivative each
DEFAULT_BUDGET = {m: 2048 if m in GRADIENT_METHODS else 16384 for m in METHODS}  # flights
DEFAULT_POPULATION = 64


def min_budget(method: str, population: int, n_seeds: int) -> int:
    """The fewest flights ``method`` can spend: one generation (two gradient batches)."""
    if method == "gradient":
        return 2 * gradient.n_weights(population) * n_seeds
    if method == "psl":
        return 2 * population * n_seeds
    return population * n_seeds


def combine(phases) -> tuple[Archive, list[str]]:
    """One archive of every phase, one batch per generation/step, with the phase per row
    (info ``phase``), and the phase names."""
    out, names = Archive(), []
    for phase, (name, a) in enumerate(phases):
        for b in range(a.n_batches):
            rows = a.batch == b
            n = int(rows.sum())
            out = out.append(a.params[rows], a.objectives[rows],
                             {"n_failed": a.info["n_failed"][rows].reshape(n),
                              "generation": a.info["generation"][rows].reshape(n),
                              "phase": np.full(n, phase)})
        names.append(name)
    return out, names


def optimise(problem, method: str, budget: int, population: int, seed: int):
    """Run ``method``: ``(archive of every evaluation, phase names, driver info, wall s)``."""
    t0 = time.perf_counter()
    phases, info = DRIVERS[method](problem, budget, population, seed)
    wall = time.perf_counter() - t0
    archive, names = combine(phases)
    return archive, names, info, wall


def warm_up(problem, population: int, methods=METHODS) -> float:
    """Compile every batch shape the drivers of ``methods`` fly: forward batches of
    ``population`` points (NSGA-II, random, CMA-ES, pymoo, hybrid) and of the gradient
    method's weights, gradients of those weights and of the hybrid's polish points, and the
    generation pieces of NSGA-II and CMA-ES. Returns the seconds it took."""
    t0 = time.perf_counter()
    space = problem.space
    w_grad = gradient.n_weights(population)
    key = jax.random.key(0)
    fly = simulator_objective(problem.scenario, space, problem.seeds)  # the drivers' call
    forward = {population} if set(methods) - {"gradient"} else set()
    grads = {w_grad} if "gradient" in methods else set()
    if "psl" in methods:
        grads.add(population)
    forward |= grads  # the gradient method starts with a forward evaluation of its points
    if "hybrid" in methods:
        grads.add(hybrid.POLISH_POINTS)
    for n in sorted(forward):
        jax.block_until_ready(fly(sample(space, key, n)))

    def synthetic(z):  # the generation pieces of NSGA-II and CMA-ES, without flights
        z = np.asarray(z)
        return np.stack([np.sum(z**2, -1), np.sum((z - 1) ** 2, -1)], -1), \
            np.zeros(z.shape[:-1], np.int32)

    survivals = {"nsga2": "crowding", "hybrid": "crowding", "sms-emoa": "hypervolume"}
    for survival in sorted({survivals[m] for m in methods if m in survivals}):
        nsga2.run_nsga2(synthetic, space.n_free, nsga2.NSGA2Config(
            population_size=population, generations=2, survival=survival), (1e9, 1e9))
    w = max(1, population // 8)
    cmaes.run_cmaes(synthetic, space.n_free, cmaes.CMAESConfig(
        n_weights=w, population_size=population // w, generations=2), (1e9, 1e9))
    for w in sorted(grads):
        z = sample(space, key, w)
        cfg = gradient.GradientConfig(n_weights=w, steps=1)
        state = gradient.init(space, key, cfg, z)
        jax.block_until_ready(gradient.step(state, problem.scenario, space, problem.seeds,
                                            cfg)[1])
    return time.perf_counter() - t0
