"""Optimisers of the SI-IT2-FPID gains for RMSE against control variation (issue 6).

Foundation layer: the search space (:mod:`optimise.space`), objectives over wind seeds and
their scalarisations (:mod:`optimise.objectives`), and Pareto utilities with an archive of
every evaluation (:mod:`optimise.pareto`). Drivers: many Chebyshev scalarisations by gradient
descent through the simulator (:mod:`optimise.gradient`), by CMA-ES, NSGA-II and SMS-EMOA
(:mod:`optimise.evolution`). Space and objectives are JAX (jittable, vmappable,
differentiable); the Pareto utilities are NumPy, outside the jitted loop.
"""

from .evolution import (
    CMAESConfig,
    EvolutionResult,
    NSGA2Config,
    NSGA2State,
    crowding_distance,
    hv_contribution,
    non_dominated_rank,
    nsga2_ask,
    nsga2_init,
    nsga2_step,
    nsga2_tell,
    run_cmaes,
    run_nsga2,
    simulator_objective,
    unit_to_z,
)
from .gradient import GradientConfig, GradientResult, GradientState, ideal_nadir
from .gradient import run as run_gradient
from .objectives import (
    OBJECTIVE_NAMES,
    SCALARISATIONS,
    evaluate,
    objectives_from_metrics,
    scalarise,
    seed_statistic,
    weights_on_simplex,
)
from .pareto import Archive, hv_history, hypervolume_2d, knee_point, non_dominated
from .space import (
    ALPHA_BOUNDS,
    GAIN_BOUNDS,
    PARAM_NAMES,
    SearchSpace,
    from_params,
    n_free,
    sample,
    to_params,
)

__all__ = [
    "ALPHA_BOUNDS",
    "Archive",
    "CMAESConfig",
    "EvolutionResult",
    "GAIN_BOUNDS",
    "GradientConfig",
    "GradientResult",
    "GradientState",
    "NSGA2Config",
    "NSGA2State",
    "OBJECTIVE_NAMES",
    "PARAM_NAMES",
    "SCALARISATIONS",
    "SearchSpace",
    "crowding_distance",
    "evaluate",
    "from_params",
    "hv_contribution",
    "hv_history",
    "hypervolume_2d",
    "ideal_nadir",
    "knee_point",
    "n_free",
    "non_dominated",
    "non_dominated_rank",
    "nsga2_ask",
    "nsga2_init",
    "nsga2_step",
    "nsga2_tell",
    "objectives_from_metrics",
    "run_cmaes",
    "run_gradient",
    "run_nsga2",
    "sample",
    "scalarise",
    "seed_statistic",
    "simulator_objective",
    "to_params",
    "unit_to_z",
    "weights_on_simplex",
]
