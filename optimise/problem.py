"""What every driver optimises: the problem, the driver signature and the counting objective.

A driver is ``drive(problem, budget, population, seed) -> (phases, info)``: it spends at most
``budget`` simulated flights (one point on S seeds is S flights; a point differentiated by
smoothed differences flies its ``2 n + 1`` copies: ``(2 n + 1) S``) and returns its evaluations as
a list of ``(phase name, Archive)`` (NSGA-II then a gradient polish, say) and a dict of its
details (generations, steps, ...). Each optimiser module (``optimise.nsga2``,
``optimise.cmaes``, ``optimise.gradient``, ``optimise.random_search``, ``optimise.hybrid``,
``optimise.pymoo_nsga2``) has its drivers; ``optimise.drivers`` names them.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import jax
import numpy as np

from fpid_jax.sensitivity import Derivative, choose_derivative

from .objectives import simulator_objective
from .space import SearchSpace

__all__ = ["Problem", "no_report"]


def no_report(phase: str, iteration: int, total: int, flights: int) -> None:
    """The default progress callback: says nothing."""


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """An optimisation problem on the simulator.

    Attributes:
      scenario: the ``fpid_jax.Scenario`` every candidate flies.
      space: the search space.
      seeds: (S,) integer seeds every candidate flies (common random numbers).
      ref: (2,) hypervolume reference point (SMS-EMOA's selection and the histories).
      report: ``(phase, iteration, total, flights)`` called after every batch of flights
        (progress bars; the optimisers themselves print nothing).
      clock: ``{"sim_s": seconds, "calls": n}`` spent inside simulator calls (flights and
        their derivatives, waited for) by the drivers, for the share of a search's wall time
        the simulator gets (``python -m lab spaces``).
      mode, derivative: how the gradient drivers differentiate the flights
        (``fpid_jax.sensitivity.choose_derivative``; None: its policy).
    """

    scenario: object
    space: SearchSpace
    seeds: object
    ref: np.ndarray
    report: Callable = no_report
    clock: dict = dataclasses.field(default_factory=lambda: {"sim_s": 0.0, "calls": 0})
    mode: str | None = None
    derivative: str | None = None

    def __post_init__(self):
        _ = self.gradient  # an unknown mode or derivative is refused before any flight

    @property
    def gradient(self) -> Derivative:
        """The derivative the gradient drivers take on this problem."""
        return choose_derivative(
            self.space.n_free, self.scenario.duration, self.mode, self.derivative
        )

    @property
    def flights_per_point(self) -> int:
        """Flights per seed of a differentiated point (``2 n + 1`` smoothed, else 1)."""
        return self.gradient.flights_per_point(self.space.n_free)

    def timed(self, fn: Callable, *args):
        """``fn(*args)`` waited for, its seconds added to ``clock``."""
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        self.clock["sim_s"] += time.perf_counter() - t0
        self.clock["calls"] += 1
        return out

    @property
    def n_seeds(self) -> int:
        return int(np.shape(self.seeds)[0])

    def objective(self, phase: str, total: int) -> Callable:
        """``z -> (objectives, n_failed)`` (:func:`optimise.simulator_objective`) that waits
        for each batch and reports it as iteration ``0, 1, ...`` of ``total`` in ``phase``."""
        fn = simulator_objective(self.scenario, self.space, self.seeds)
        count = {"it": 0}

        def counted(z):
            objs, n_failed = self.timed(fn, z)
            self.report(phase, count["it"], total, int(np.prod(objs.shape[:-1])) * self.n_seeds)
            count["it"] += 1
            return objs, n_failed

        return counted
