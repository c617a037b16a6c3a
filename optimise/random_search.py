"""Random search: uniform points of the box, in batches (the baseline every method must beat)."""

from __future__ import annotations

import jax
import numpy as np

from .archive import Archive
from .space import sample

__all__ = ["drive"]


def drive(problem, budget: int, population: int, seed: int):
    """The ``'random'`` driver: ``budget // (population * S)`` batches of ``population``
    points uniform in each parameter's box."""
    batches = budget // (population * problem.n_seeds)
    fn = problem.objective("random batch", batches - 1)
    key = jax.random.key(seed)
    archive = Archive()
    for b in range(batches):
        key, sub = jax.random.split(key)
        z = sample(problem.space, sub, population)
        objs, n_failed = fn(z)
        archive = archive.append(
            np.asarray(z),
            np.asarray(objs),
            {"n_failed": np.asarray(n_failed), "generation": np.full(population, b)},
        )
    return [("random", archive)], {"batches": batches}
