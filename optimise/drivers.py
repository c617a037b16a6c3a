"""The optimisers by name, behind one signature (``optimise.problem``), and what runs them.

``DRIVERS[method](problem, budget, population, seed) -> (phases, info)``; :func:`optimise`
runs one and merges its phases into one archive, whose info ``flights`` holds the flights each
row flew (S seeds, or ``(2 n + 1) S`` for a step of smoothed differences; their sum is
:func:`flights_flown`); :func:`warm_up` compiles every batch shape a set of methods flies, so
that timed runs measure search, not compilation.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import jax
import numpy as np

from . import cmaes, gradient, hybrid, nsga2, psl, pymoo_nsga2, random_search
from .archive import Archive
from .objectives import simulator_objective
from .space import sample

__all__ = [
    "DEFAULT_BUDGET",
    "DEFAULT_METHOD",
    "DEFAULT_POPULATION",
    "DEFAULT_SPACE",
    "DERIVATIVE_BUDGET",
    "DRIVERS",
    "FORWARD_BUDGET",
    "GRADIENT_METHODS",
    "GRADIENT_USING",
    "METHODS",
    "Method",
    "TABLE",
    "combine",
    "flights_flown",
    "min_budget",
    "optimise",
    "warm_up",
]

FORWARD_BUDGET = 16384  # flights of a run by default
DERIVATIVE_BUDGET = 2048  # flights of a run whose every flight carries a derivative
DEFAULT_POPULATION = 64


@dataclasses.dataclass(frozen=True)
class Method:
    """One optimiser of ``fpid pareto``, and what the CLI, the benchmarks and the docs read of
    it.

    Attributes:
      name: its ``--method`` name.
      drive: ``(problem, budget, population, seed) -> (phases, info)``.
      doc: what it is, in a line.
      uses_gradients: it follows derivatives of the flights (all or part of its search).
      derivative_flights: every flight it counts carries a derivative (its default budget is
        ``DERIVATIVE_BUDGET``; else ``FORWARD_BUDGET``).
      generation: ``(population, n_seeds, per_point) -> flights`` of its smallest step (one
        generation; a forward batch and a gradient batch whose points fly ``per_point``
        flights a seed: ``Problem.flights_per_point``), the fewest a run can spend.
      forward_batch: ``population -> batch`` of points its forward flights evaluate, or None.
      gradient_batch: ``population -> batch`` of points it differentiates, or None.
      survival: its NSGA-II survival (``'crowding'``, ``'hypervolume'``), or None.
    """

    name: str
    drive: Callable
    doc: str
    uses_gradients: bool = False
    derivative_flights: bool = False
    generation: Callable[[int, int, int], int] = lambda population, n_seeds, per_point: (
        population * n_seeds
    )
    forward_batch: Callable[[int], int] | None = lambda population: population
    gradient_batch: Callable[[int], int] | None = None
    survival: str | None = None

    @property
    def default_budget(self) -> int:
        return DERIVATIVE_BUDGET if self.derivative_flights else FORWARD_BUDGET


TABLE: dict[str, Method] = {
    m.name: m
    for m in (
        Method(
            "hybrid",
            hybrid.drive,
            "NSGA-II, then a gradient polish of its front",
            uses_gradients=True,
            gradient_batch=lambda population: hybrid.POLISH_POINTS,
            survival="crowding",
        ),
        Method("nsga2", nsga2.drive_nsga2, "NSGA-II (our jitted one)", survival="crowding"),
        Method(
            "sms-emoa",
            nsga2.drive_sms_emoa,
            "NSGA-II with SMS-EMOA's hypervolume selection",
            survival="hypervolume",
        ),
        Method("cmaes", cmaes.drive, "CMA-ES (evosax) on Chebyshev scalarisations"),
        Method(
            "gradient",
            gradient.drive,
            "Adam on scalarisations, one per population member",
            uses_gradients=True,
            derivative_flights=True,
            generation=lambda population, n_seeds, per_point: (
                (1 + per_point) * gradient.n_weights(population) * n_seeds
            ),
            forward_batch=gradient.n_weights,
            gradient_batch=gradient.n_weights,
        ),
        Method(
            "psl",
            psl.drive,
            "Pareto set learning: a curve of controllers from a knob",
            uses_gradients=True,
            derivative_flights=True,
            generation=lambda population, n_seeds, per_point: (
                (1 + per_point) * population * n_seeds
            ),
            gradient_batch=lambda population: population,
        ),
        Method("random", random_search.drive, "random search"),
        Method("pymoo-nsga2", pymoo_nsga2.drive, "pymoo's NSGA-II on the same evaluator"),
    )
}
DRIVERS = {name: m.drive for name, m in TABLE.items()}
METHODS = tuple(TABLE)
DEFAULT_METHOD = "sms-emoa"  # chosen by measurement: results/pareto/compare.md (lab pareto)
# The controller family fpid pareto searches unless told, chosen by measurement (python -m lab
# spaces, results/spaces/compare.md): no richer family's held-out hypervolume beat the paper's
# beyond two standard errors at equal wall time, and the paper's front is the one the lab's ROS
# parameters can carry.
DEFAULT_SPACE = "paper"
GRADIENT_METHODS = tuple(m for m in METHODS if TABLE[m].derivative_flights)
GRADIENT_USING = tuple(m for m in METHODS if TABLE[m].uses_gradients)
DEFAULT_BUDGET = {m: TABLE[m].default_budget for m in METHODS}  # flights


def min_budget(method: str, population: int, n_seeds: int, per_point: int = 1) -> int:
    """The fewest flights ``method`` can spend: one generation (a forward and a gradient
    batch, ``per_point`` flights a seed for each differentiated point)."""
    return TABLE[method].generation(population, n_seeds, per_point)


def combine(phases, n_seeds: int) -> tuple[Archive, list[str]]:
    """One archive of every phase, one batch per generation/step, with the phase per row
    (info ``phase``) and the flights it flew (info ``flights``: the phase's own count where it
    keeps one, else ``n_seeds``), and the phase names."""
    out, names = Archive(), []
    for phase, (name, a) in enumerate(phases):
        for b in range(a.n_batches):
            rows = a.batch == b
            n = int(rows.sum())
            flights = a.info["flights"][rows] if "flights" in a.info else np.full(n, n_seeds)
            out = out.append(
                a.params[rows],
                a.objectives[rows],
                {
                    "n_failed": a.info["n_failed"][rows].reshape(n),
                    "generation": a.info["generation"][rows].reshape(n),
                    "phase": np.full(n, phase),
                    "flights": np.asarray(flights, np.int64).reshape(n),
                },
            )
        names.append(name)
    return out, names


def flights_flown(archive: Archive) -> int:
    """The flights a combined archive's rows flew (its info ``flights``, :func:`combine`)."""
    return int(np.sum(archive.info["flights"])) if archive.size else 0


def optimise(problem, method: str, budget: int, population: int, seed: int):
    """Run ``method``: ``(archive of every evaluation, phase names, driver info, wall s)``."""
    t0 = time.perf_counter()
    phases, info = DRIVERS[method](problem, budget, population, seed)
    wall = time.perf_counter() - t0
    archive, names = combine(phases, problem.n_seeds)
    return archive, names, info, wall


def warm_up(problem, population: int, methods=METHODS) -> float:
    """Compile every batch shape the drivers of ``methods`` fly (their table entries' forward
    and gradient batches, the gradient batches' forward evaluation first) and the generation
    pieces of NSGA-II and CMA-ES. Returns the seconds it took."""
    t0 = time.perf_counter()
    space = problem.space
    key = jax.random.key(0)
    fly = simulator_objective(problem.scenario, space, problem.seeds)  # the drivers' call
    rows = [TABLE[m] for m in methods]
    forward = {m.forward_batch(population) for m in rows if m.forward_batch is not None}
    # The gradient methods start with a forward evaluation of the points they differentiate.
    derivative = {m.gradient_batch(population) for m in rows if m.derivative_flights}
    grads = derivative | {
        m.gradient_batch(population) for m in rows if m.gradient_batch is not None
    }
    for n in sorted(forward | derivative):
        jax.block_until_ready(fly(sample(space, key, n)))

    def synthetic(z):  # the generation pieces of NSGA-II and CMA-ES, without flights
        z = np.asarray(z)
        return np.stack([np.sum(z**2, -1), np.sum((z - 1) ** 2, -1)], -1), np.zeros(
            z.shape[:-1], np.int32
        )

    for survival in sorted({m.survival for m in rows if m.survival is not None}):
        nsga2.run_nsga2(
            synthetic,
            space.n_free,
            nsga2.NSGA2Config(population_size=population, generations=2, survival=survival),
            (1e9, 1e9),
        )
    w = max(1, population // 8)
    cmaes.run_cmaes(
        synthetic,
        space.n_free,
        cmaes.CMAESConfig(n_weights=w, population_size=population // w, generations=2),
        (1e9, 1e9),
    )
    for w in sorted(grads):
        z = sample(space, key, w)
        cfg = gradient.GradientConfig(
            n_weights=w, steps=1, mode=problem.mode, derivative=problem.derivative
        )
        state = gradient.init(space, key, cfg, z)
        jax.block_until_ready(gradient.step(state, problem.scenario, space, problem.seeds, cfg)[1])
    return time.perf_counter() - t0
