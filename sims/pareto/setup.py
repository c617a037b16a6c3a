"""``fpid pareto``'s options and scenario, checked before anything flies."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import jax.numpy as jnp

import fpid_jax as fj
import optimise as op
from fpid_jax import trajectory as traj
from fpid_jax.waypoints_io import load_reference

from ..inputs import check_fits, check_float, check_int, check_reachable, fail

__all__ = ["DEFAULT_CALIBRATION", "EVAL_SEED_BASE", "check_flights", "check_int",
           "pareto_reference",
           "pareto_scenario", "validate"]

DEFAULT_CALIBRATION = fj.calibration.SHIPPED  # the package's, the same from any folder
EVAL_SEED_BASE = 1000  # held-out seeds are EVAL_SEED_BASE .. EVAL_SEED_BASE + eval_seeds - 1
ARCHIVE_ROW_BYTES = 512  # one evaluation in the archive, its CSV row and the figures' copies


def check_flights(opt_seeds, eval_seeds, seconds, reference=None):
    """The seed counts and the flight length of a run that optimises on ``opt_seeds`` and
    re-flies on ``eval_seeds`` held-out seeds: ``(opt_seeds, eval_seeds)``; ``seconds`` is
    checked against the length of ``reference`` (default: the paper's)."""
    opt_seeds = check_int("opt_seeds", opt_seeds, 1, 1000)
    eval_seeds = check_int("eval_seeds", eval_seeds, 1, 1000)
    n_max = (traj.paper(dtype=jnp.float32) if reference is None else reference).p.shape[0]
    if seconds is not None:
        check_float("seconds", seconds, 0.08, n_max * fj.scenario.CONTROL_DT)
    return opt_seeds, eval_seeds


def validate(budget, method, opt_seeds, eval_seeds, seconds, frozen, population,
             reference=None, space_name: str = "paper"):
    """All option checks, before anything is flown; returns the normalised values.
    ``seconds`` is checked against the length of ``reference`` (default: the paper's)."""
    if method not in op.METHODS:
        raise ValueError(f"method={method!r} is not allowed; allowed: {', '.join(op.METHODS)}")
    opt_seeds, eval_seeds = check_flights(opt_seeds, eval_seeds, seconds, reference)
    population = op.DEFAULT_POPULATION if population is None else population
    population = check_int("population", population, 4, 4096)
    if population % 2:
        fail("population", population, "[4, 4096] (an even integer)")
    if budget is None:
        budget = op.DEFAULT_BUDGET[method]
    low = op.min_budget(method, population, opt_seeds)
    budget = check_int("budget", budget, low)
    # The archive keeps every evaluation (and archive.csv writes it): it must fit in memory.
    check_fits("budget", budget, budget / opt_seeds * ARCHIVE_ROW_BYTES,
               f"the archive of {budget / opt_seeds:.3g} evaluations")
    names = fj.families.family(space_name).names  # raises on an unknown space
    if frozen is not None and not isinstance(frozen, Mapping):
        raise ValueError(f"frozen={frozen!r} must be a mapping {{name: value}} with names in "
                         f"{list(names)}")
    # raises on bad names and values
    space = op.SearchSpace(frozen=dict(frozen or {}), family=space_name)
    if space.n_free == 0:
        raise ValueError(f"frozen freezes all {len(names)} parameters; leave at least one of "
                         f"{list(names)} free")
    return budget, opt_seeds, eval_seeds, population, space


def pareto_scenario(calib: dict | None, seconds: float | None, reference=None,
                    wind: bool = True) -> fj.Scenario:
    """The paper's wind scenario, or another ``reference`` trajectory and/or calm air
    (optionally only the first ``seconds``), calibrated."""
    ref = traj.paper(dtype=jnp.float32) if reference is None else reference
    if seconds is not None:
        ref = traj.first_seconds(ref, seconds, fj.scenario.CONTROL_DT)
    return fj.lab_scenario(ref, wind, calib, jnp.float32)


def pareto_reference(trajectory: str = "paper", waypoints: Path | None = None):
    """The reference trajectory of a run: None for the paper's (the default scenario), else
    the named trajectory or the one of a waypoint CSV file (a one-line ``ValueError`` on an
    unknown name or a malformed file, ``FileNotFoundError`` on a missing one)."""
    if waypoints is not None:
        ref = load_reference(Path(waypoints))
        check_reachable(ref, str(waypoints))
        return ref
    if trajectory == "paper":
        return None
    return traj.named(trajectory)


