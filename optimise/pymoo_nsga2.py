"""pymoo's NSGA-II on the same box and the same batched evaluator as ``optimise.nsga2``: a
cross-check of ours and the baseline of ``python -m lab pareto``. pymoo is optional
(``pip install -e '.[compare]'``).

pymoo's defaults: random sampling, binary tournament, SBX (eta 15, probability 0.9),
polynomial mutation (eta 20), duplicates eliminated. A candidate whose flights fail is a
violated constraint (``G = n_failed > 0``). Batches smaller than ``population`` (after
duplicate elimination) are padded so that one compiled simulation serves every call; the
padding is neither counted nor archived.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .archive import Archive
from .objectives import simulator_objective
from .space import unit_to_z

__all__ = ["drive", "pad_rows"]


def pad_rows(a: np.ndarray, size: int) -> np.ndarray:
    """``a`` with its last row repeated up to ``size`` rows (one compiled batch shape)."""
    return np.concatenate([a, np.repeat(a[-1:], size - a.shape[0], axis=0)])


def _pymoo():
    try:
        from pymoo.algorithms.moo.nsga2 import NSGA2
        from pymoo.core.problem import Problem
        from pymoo.optimize import minimize
    except ImportError as err:
        raise ValueError("method='pymoo-nsga2' needs pymoo: pip install -e '.[compare]'") from err
    return NSGA2, Problem, minimize


def drive(problem, budget: int, population: int, seed: int):
    """The ``'pymoo-nsga2'`` driver: the generations of ``'nsga2'`` at the same budget."""
    nsga2_cls, problem_cls, minimize = _pymoo()
    n_seeds = problem.n_seeds
    gens = budget // (population * n_seeds) - 1
    objective = simulator_objective(problem.scenario, problem.space, problem.seeds)
    state = {"archive": Archive(), "it": 0}

    def evaluate_batch(u):
        u = np.asarray(u, np.float32)
        n = u.shape[0]
        objs, n_failed = [], []
        for lo in range(0, n, population):  # pymoo asks for at most one population at a time
            part = u[lo : lo + population]
            z = unit_to_z(jnp.asarray(pad_rows(part, population)))
            o, f = problem.timed(objective, z)
            k = part.shape[0]
            objs.append(np.asarray(o)[:k])
            n_failed.append(np.asarray(f)[:k])
            state["archive"] = state["archive"].append(
                np.asarray(z)[:k],
                objs[-1],
                {"n_failed": n_failed[-1], "generation": np.full(k, state["it"])},
            )
        problem.report("pymoo-nsga2 generation", state["it"], gens, n * n_seeds)
        state["it"] += 1
        return np.concatenate(objs), np.concatenate(n_failed)

    class _Problem(problem_cls):
        def __init__(self):
            super().__init__(n_var=problem.space.n_free, n_obj=2, n_ieq_constr=1, xl=0.0, xu=1.0)

        def _evaluate(self, x, out, *args, **kwargs):
            objs, n_failed = evaluate_batch(x)
            finite = np.all(np.isfinite(objs), axis=1)
            out["F"] = np.where(finite[:, None], objs, 1e9)  # pymoo ranks by G first
            out["G"] = n_failed.astype(np.float64)[:, None]

    minimize(
        _Problem(), nsga2_cls(pop_size=population), ("n_gen", gens + 1), seed=seed, verbose=False
    )
    return [("pymoo-nsga2", state["archive"])], {"generations": gens}
