"""Optimisers of the SI-IT2-FPID for tracking error (RMSE) against control variation (TV).

- :mod:`optimise.space`: the search space (box bounds from ``fpid_jax.params``, frozen
  parameters, unconstrained coordinates ``z``);
- :mod:`optimise.objectives`: ``[RMSE, TV]`` over wind seeds, failures, scalarisations;
- :mod:`optimise.indicators` and :mod:`optimise.archive`: non-domination, hypervolume, knee,
  and the archive of every evaluation (NumPy, outside the jitted loop);
- one module per optimiser, each with its driver behind the signature of
  :mod:`optimise.problem`: :mod:`optimise.nsga2` (NSGA-II and SMS-EMOA),
  :mod:`optimise.cmaes`, :mod:`optimise.gradient`, :mod:`optimise.random_search`,
  :mod:`optimise.hybrid`, :mod:`optimise.pymoo_nsga2`; :mod:`optimise.drivers` names them.

Space and objectives are JAX (jittable, vmappable, differentiable). Nothing here prints or
writes files: drivers report progress through a callback.
"""

from .archive import Archive, EvolutionResult, hv_history
from .cmaes import CMAESConfig, run_cmaes
from .drivers import (
    DEFAULT_BUDGET,
    DEFAULT_METHOD,
    DEFAULT_POPULATION,
    DEFAULT_SPACE,
    DERIVATIVE_BUDGET,
    DRIVERS,
    FORWARD_BUDGET,
    GRADIENT_USING,
    METHODS,
    TABLE,
    combine,
    flights_flown,
    min_budget,
    optimise,
    warm_up,
)
from .gradient import GradientConfig, GradientResult, GradientState, ideal_nadir
from .gradient import run as run_gradient
from .indicators import hypervolume_2d, knee_point, non_dominated
from .nsga2 import (
    NSGA2Config,
    NSGA2State,
    crowding_distance,
    hv_contribution,
    non_dominated_rank,
    nsga2_ask,
    nsga2_init,
    nsga2_step,
    nsga2_tell,
    run_nsga2,
)
from .objectives import (
    OBJECTIVE_NAMES,
    SCALARISATIONS,
    evaluate,
    objectives_from_metrics,
    scalarise,
    seed_statistic,
    simulator_objective,
    weights_on_simplex,
)
from .problem import Problem
from .space import (
    ALPHA_BOUNDS,
    GAIN_BOUNDS,
    PARAM_NAMES,
    SearchSpace,
    from_params,
    n_free,
    sample,
    to_params,
    unit_to_z,
)

__all__ = [
    "ALPHA_BOUNDS",
    "Archive",
    "CMAESConfig",
    "DEFAULT_BUDGET",
    "DEFAULT_METHOD",
    "DERIVATIVE_BUDGET",
    "FORWARD_BUDGET",
    "GRADIENT_USING",
    "TABLE",
    "DEFAULT_POPULATION",
    "DEFAULT_SPACE",
    "DRIVERS",
    "EvolutionResult",
    "GAIN_BOUNDS",
    "GradientConfig",
    "GradientResult",
    "GradientState",
    "METHODS",
    "NSGA2Config",
    "NSGA2State",
    "OBJECTIVE_NAMES",
    "PARAM_NAMES",
    "Problem",
    "SCALARISATIONS",
    "SearchSpace",
    "combine",
    "crowding_distance",
    "evaluate",
    "flights_flown",
    "from_params",
    "hv_contribution",
    "hv_history",
    "hypervolume_2d",
    "ideal_nadir",
    "knee_point",
    "min_budget",
    "n_free",
    "non_dominated",
    "non_dominated_rank",
    "nsga2_ask",
    "nsga2_init",
    "nsga2_step",
    "nsga2_tell",
    "objectives_from_metrics",
    "optimise",
    "run_cmaes",
    "run_gradient",
    "run_nsga2",
    "sample",
    "scalarise",
    "seed_statistic",
    "simulator_objective",
    "to_params",
    "unit_to_z",
    "warm_up",
    "weights_on_simplex",
]
