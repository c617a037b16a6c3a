"""``fpid pareto``'s options and scenario, checked before anything flies."""

from __future__ import annotations

from collections.abc import Mapping

import fpid_jax as fj
import optimise as op

from ..inputs import check_fits, check_int, fail
from ..options import check_options, declared

__all__ = ["EVAL_SEED_BASE", "check_flights", "check_int", "validate"]

EVAL_SEED_BASE = 1000  # held-out seeds are EVAL_SEED_BASE .. EVAL_SEED_BASE + eval_seeds - 1
ARCHIVE_ROW_BYTES = 512  # one evaluation in the archive, its CSV row and the figures' copies


def check_flights(opt_seeds, eval_seeds):
    """The seed counts of a run that optimises on ``opt_seeds`` and re-flies on ``eval_seeds``
    held-out seeds, as ``fpid pareto`` declares them."""
    return tuple(check_options("pareto", opt_seeds=opt_seeds, eval_seeds=eval_seeds).values())


def validate(budget, method, opt_seeds, eval_seeds, frozen, population, space_name: str = "paper"):
    """The search's option checks, before anything is flown (the flight's are
    ``sims.flight``'s); returns the normalised values."""
    method, opt_seeds, eval_seeds, population, budget = check_options(
        "pareto",
        method=method,
        opt_seeds=opt_seeds,
        eval_seeds=eval_seeds,
        population=population,
        budget=budget,
    ).values()
    population = op.DEFAULT_POPULATION if population is None else population
    if population % 2:
        fail(
            "population",
            population,
            "an even integer in " + declared("pareto")["population"].range_text,
        )
    if budget is None:
        budget = op.DEFAULT_BUDGET[method]
    low = op.min_budget(method, population, opt_seeds)
    budget = check_int("budget", budget, low)
    # The archive keeps every evaluation (and archive.csv writes it): it must fit in memory.
    check_fits(
        "budget",
        budget,
        budget / opt_seeds * ARCHIVE_ROW_BYTES,
        f"the archive of {budget / opt_seeds:.3g} evaluations",
    )
    fam = fj.control.family(space_name)  # raises on an unknown space
    names = fam.names
    if frozen is not None and not isinstance(frozen, Mapping):
        raise ValueError(
            f"frozen={frozen!r} must be a mapping {{name: value}} with names in {list(names)}"
        )
    # raises on bad names and values
    space = op.SearchSpace(frozen=dict(frozen or {}), family=fam)
    if space.n_free == 0:
        raise ValueError(
            f"frozen freezes all {len(names)} parameters; leave at least one of {list(names)} free"
        )
    return budget, opt_seeds, eval_seeds, population, space
