"""NSGA-II, then a gradient polish of points spread along its front.

NSGA-II (:func:`optimise.nsga2.drive_nsga2`) spends ``1 - POLISH_SHARE`` of the budget; up to
``POLISH_POINTS`` points spread along its front then take masked Adam steps
(:func:`optimise.gradient.descend`), one augmented Chebyshev scalarisation each, normalised by
everything NSGA-II evaluated. The polish is skipped (and the run's info says so) when its
share does not pay for one step. A step of the polish costs the flights it flies:
``POLISH_POINTS S``, or ``(2 n + 1) POLISH_POINTS S`` with smoothed differences
(``Problem.flights_per_point``).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .gradient import descend
from .nsga2 import drive_nsga2

__all__ = ["POLISH_LR", "POLISH_POINTS", "POLISH_SHARE", "drive", "spread"]

POLISH_SHARE = 1 / 16  # share of the budget spent on the gradient polish
POLISH_POINTS = 8  # front points polished
POLISH_LR = 0.05  # Adam step of the polish, in z units


def spread(front_objs: np.ndarray, n: int) -> np.ndarray:
    """Indices of up to ``n`` front points spread along it, highest RMSE (lowest TV) first."""
    order = np.argsort(-front_objs[:, 0], kind="stable")
    if order.size <= n:
        return order
    pick = np.unique(np.round(np.linspace(0, order.size - 1, n)).astype(int))
    return order[pick]


def drive(problem, budget: int, population: int, seed: int):
    """The ``'hybrid'`` driver (see the module docstring)."""
    s = problem.n_seeds
    polish = int(budget * POLISH_SHARE)
    evo_budget = max(budget - polish, population * s)
    phases, info = drive_nsga2(problem, evo_budget, population, seed)
    evo = phases[0][1]
    mask = evo.front_mask()
    front_z, front_f = evo.params[mask], evo.objectives[mask]
    left = budget - evo.size * s
    w = min(POLISH_POINTS, front_z.shape[0])
    per_step = POLISH_POINTS * s * problem.flights_per_point  # the flights a step flies
    steps = left // per_step if w else 0
    info = dict(info, polish_points=w, polish_steps=steps, derivative=problem.gradient.record())
    if steps < 1:
        info["polish"] = (
            f"skipped: {left} flights left after NSGA-II do not pay for one step "
            f"of {POLISH_POINTS} points x {s} seeds ({per_step} flights)"
        )
        return phases, info
    idx = spread(front_f, w)
    # Always POLISH_POINTS rows (a small front's points repeated), so that every run polishes
    # with the one program warm_up compiled, whatever the size of NSGA-II's front.
    idx = np.resize(idx, POLISH_POINTS)
    archive = descend(
        problem,
        jnp.asarray(front_z[idx]),
        steps,
        seed,
        "polish step",
        POLISH_LR,
        base_objs=evo.objectives,
    )
    info["polish"] = (
        f"{steps} Adam steps (lr {POLISH_LR} in z) of {w} front points "
        f"(in {POLISH_POINTS} rows), one augmented Chebyshev scalarisation each"
    )
    return phases + [("polish", archive)], info
