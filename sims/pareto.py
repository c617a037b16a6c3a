"""``fpid pareto``: the trade-off between tracking error and control effort, robust over wind.

The two objectives, both minimised, are the mean over wind seeds of the RMSE (eq. 10, metres)
and of the total variation of the command (eq. 11, dimensionless) of the SI-IT2-FPID on the
paper's wind scenario by default (:func:`fpid_jax.paper_scenario` with ``wind=True``,
calibrated by ``results/paper/calibration.json`` when that file exists; ``trajectory``,
``waypoints`` and ``wind`` choose another trajectory, a waypoint file or calm air). The
search is over the three gains and the three FOU parameters (:class:`optimise.SearchSpace`,
some of them optionally frozen).

Seeds. The optimiser sees ``opt_seeds`` wind seeds ``0 .. opt_seeds - 1`` (common random
numbers: every candidate flies the same gusts). The front it finds is then flown again on
``eval_seeds`` held-out seeds ``1000 .. 1000 + eval_seeds - 1``, and so are the paper's eleven
configurations (PS-1..PS-9, PID, T1-FPID, with the paper's gains), so that the front and the
paper are compared on seeds neither was chosen on.

Budget. ``budget`` counts simulated flights of the optimisation (one candidate on S seeds is S
flights; a gradient evaluation is one flight with its adjoint, about four times the cost of a
forward flight). Methods:

- ``'nsga2'``: NSGA-II (:func:`optimise.run_nsga2`), population ``population`` (default 64),
  ``budget // (population * opt_seeds) - 1`` generations after the initial population.
- ``'sms-emoa'`` (default): the same generational loop with SMS-EMOA's hypervolume survival
  (``NSGA2Config(survival="hypervolume")``): the last front is cut by least exclusive
  hypervolume contribution against the run's reference point (below), and tournaments
  compare contributions. The reference point bounds the region of interest (controllers at
  most 1.1 x worse than the worst of the paper's in RMSE or in TV), so the population
  gathers inside it instead of spreading over controllers of 1.5 m RMSE that the
  hypervolume ignores. The reference point comes from the paper's configurations only; no
  candidate is flown on a held-out seed during the search.
- ``'hybrid'``: NSGA-II on 15/16 of the budget, then a gradient polish
  (:mod:`optimise.gradient`, augmented Chebyshev scalarisations) of up to 8 points spread along
  the NSGA-II front, one weight vector each, on the remaining 1/16. The polish is skipped
  (and the summary says so) when that share does not pay for one step.
- ``'cmaes'``: CMA-ES on ``population // 8`` Chebyshev scalarisations at once
  (:func:`optimise.run_cmaes`).
- ``'gradient'``: gradient descent on ``population // 4`` scalarisations from random points.
- ``'random'``: uniform random points of the box, in batches of ``population``.
- ``'pymoo-nsga2'``: pymoo's NSGA-II with the same population, generations, box and batched
  evaluator as ``'nsga2'`` (a cross-check and the baseline of ``fpid bench pareto``; needs the
  optional pymoo, ``pip install -e '.[compare]'``).

The default budget (16384 flights; 2048 for ``'gradient'``) runs the whole job in about a
minute on two CPU cores (measured 60 s for ``'sms-emoa'``: 39 s of search at about 650 flights
of 80 s per second, the rest compilation, the held-out flights and the figures).
``fpid bench pareto`` (``results/pareto/compare.md``) measures every method at equal budgets.

Hypervolume reference point: 1.1 times the worst finite RMSE and the worst finite TV of the
paper's eleven configurations on the held-out seeds (or of the optimisation front where none
is finite); it is written to ``summary.json``. The same point is used for the history (on the
optimisation seeds) and for the held-out comparison.

Outputs in ``out_dir`` (each written atomically): ``front.csv``, ``archive.csv``,
``pareto.png``, ``hv_history.png``, ``controllers.yaml``, ``controllers.json`` and
``summary.json`` (see :func:`run`).
"""

from __future__ import annotations

import csv
import io
import math
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import fpid_jax as fj
import optimise as op
from fpid_jax import trajectory as traj
from fpid_jax.fuzzy import curve_class
from optimise import gradient as gr

from .fly import build_reference
from .paper import CONTROLLERS, apply_calibration, load_calibration, paper_controllers
from .records import write_json_atomic, write_png_atomic, write_text_atomic

__all__ = ["DEFAULT_BUDGET", "DEFAULT_CALIBRATION", "EVAL_SEED_BASE", "METHODS", "Outcome",
           "Progress", "check_int", "dominance_of", "evaluate_bucketed", "optimise_and_evaluate",
           "paper_reference", "pareto_scenario", "run", "validate", "warm_up"]

DEFAULT_METHOD = "sms-emoa"  # chosen by measurement: results/pareto/compare.md
METHODS = ("hybrid", "nsga2", "sms-emoa", "cmaes", "gradient", "random", "pymoo-nsga2")
DEFAULT_BUDGET = {"hybrid": 16384, "nsga2": 16384, "sms-emoa": 16384, "cmaes": 16384,
                  "random": 16384, "gradient": 2048, "pymoo-nsga2": 16384}
DEFAULT_POPULATION = 64
DEFAULT_CALIBRATION = Path("results/paper/calibration.json")
EVAL_SEED_BASE = 1000  # held-out seeds are EVAL_SEED_BASE .. EVAL_SEED_BASE + eval_seeds - 1
POLISH_SHARE = 1 / 16  # share of the hybrid budget spent on the gradient polish
POLISH_POINTS = 8  # front points polished by the hybrid method
POLISH_LR = 0.05  # Adam step of the polish, in z units
HV_SCALE = 1.1  # reference point = HV_SCALE x worst finite objective of the paper's configs
CHOSEN = ("knee", "lowest_rmse", "lowest_tv")


def _fail(option: str, value, allowed: str):
    raise ValueError(f"{option}={value!r} is outside the allowed range {allowed}")


def check_int(option: str, value, low: int, high: int | None = None) -> int:
    ok = isinstance(value, int | np.integer) and not isinstance(value, bool)
    if not ok or value < low or (high is not None and value > high):
        _fail(option, value, f"[{low}, {'inf' if high is None else high}] (an integer)")
    return int(value)


def _min_budget(method: str, population: int, opt_seeds: int) -> int:
    if method == "gradient":
        return 2 * max(2, population // 4) * opt_seeds
    return population * opt_seeds


def validate(budget, method, opt_seeds, eval_seeds, seconds, frozen, population,
             reference=None):
    """All option checks, before anything is flown; returns the normalised values.
    ``seconds`` is checked against the length of ``reference`` (default: the paper's)."""
    if method not in METHODS:
        raise ValueError(f"method={method!r} is not allowed; allowed: {', '.join(METHODS)}")
    opt_seeds = check_int("opt_seeds", opt_seeds, 1, 1000)
    eval_seeds = check_int("eval_seeds", eval_seeds, 1, 1000)
    population = DEFAULT_POPULATION if population is None else population
    population = check_int("population", population, 4, 4096)
    if population % 2:
        _fail("population", population, "[4, 4096] (an even integer)")
    if budget is None:
        budget = DEFAULT_BUDGET[method]
    low = _min_budget(method, population, opt_seeds)
    budget = check_int("budget", budget, low)
    if seconds is not None:
        n_max = (traj.paper(dtype=jnp.float32) if reference is None else reference).p.shape[0]
        try:
            n = int(round(float(seconds) / fj.scenario.CONTROL_DT))
        except (TypeError, ValueError):
            n = -1
        if not 8 <= n <= n_max:
            _fail("seconds", seconds, f"[0.08, {n_max * fj.scenario.CONTROL_DT:g}] (the "
                  "trajectory's length)")
    if frozen is not None and not isinstance(frozen, Mapping):
        raise ValueError(f"frozen={frozen!r} must be a mapping {{name: value}} with names in "
                         f"{list(op.PARAM_NAMES)}")
    space = op.SearchSpace(frozen=dict(frozen or {}))  # raises on bad names and values
    if space.n_free == 0:
        raise ValueError("frozen freezes all six parameters; leave at least one of "
                         f"{list(op.PARAM_NAMES)} free")
    return budget, opt_seeds, eval_seeds, population, space


def pareto_scenario(calib: dict | None, seconds: float | None, reference=None,
                    wind: bool = True) -> fj.Scenario:
    """The paper's wind scenario, or another ``reference`` trajectory and/or calm air
    (optionally only the first ``seconds``), calibrated."""
    if reference is None and seconds is None:
        sc = fj.paper_scenario(wind=wind)
    else:
        ref = traj.paper(dtype=jnp.float32) if reference is None else reference
        if seconds is not None:
            ref = traj.first_seconds(ref, seconds, fj.scenario.CONTROL_DT)
        sc = fj.make_scenario(ref, wind, jnp.float32)
    return apply_calibration(sc, calib)


def pareto_reference(trajectory: str = "paper", waypoints: Path | None = None):
    """The reference trajectory of a run: None for the paper's (the default scenario), else
    :func:`sims.fly.build_reference` of ``trajectory`` or of a waypoint CSV file (it raises
    a one-line ``ValueError`` on an unknown name or a malformed file, ``FileNotFoundError``
    on a missing one)."""
    if waypoints is None and trajectory == "paper":
        return None
    return build_reference(trajectory, None if waypoints is None else Path(waypoints))


class Progress:
    """Counts flights and prints one line per generation/iteration to stderr."""

    def __init__(self, enabled: bool, budget: int):
        self.enabled, self.budget, self.done = enabled, budget, 0
        self.t0 = time.perf_counter()
        self.last = self.t0

    def tick(self, phase: str, it: int, total: int, flights: int):
        self.done += flights
        now = time.perf_counter()
        rate = flights / max(now - self.last, 1e-9)
        self.last = now
        if self.enabled:
            print(f"[fpid pareto] {phase} {it}/{total}: {self.done}/{self.budget} flights, "
                  f"{rate:.0f} flights/s ({now - self.t0:.1f} s)", file=sys.stderr, flush=True)


def _counting(objective_fn, progress: Progress, phase: str, total: int, n_seeds: int):
    state = {"it": 0}

    def fn(z):
        objs, n_failed = objective_fn(z)
        objs, n_failed = jax.block_until_ready((objs, n_failed))
        progress.tick(phase, state["it"], total, int(np.prod(objs.shape[:-1])) * n_seeds)
        state["it"] += 1
        return objs, n_failed

    return fn


# --- the optimisers ---------------------------------------------------------------------------

def _run_nsga2(sc, space, seeds, budget, population, seed, ref, progress,
               survival="crowding"):
    name = "nsga2" if survival == "crowding" else "sms-emoa"
    gens = budget // (population * len(seeds)) - 1
    fn = _counting(op.simulator_objective(sc, space, seeds), progress, f"{name} generation",
                   gens, len(seeds))
    cfg = op.NSGA2Config(population_size=population, generations=gens, seed=seed,
                         survival=survival)
    res = op.run_nsga2(fn, space.n_free, cfg, ref, decode=op.unit_to_z)
    return [(name, res.archive)], {"generations": gens}


def _run_sms_emoa(sc, space, seeds, budget, population, seed, ref, progress):
    return _run_nsga2(sc, space, seeds, budget, population, seed, ref, progress,
                      survival="hypervolume")


def _run_cmaes(sc, space, seeds, budget, population, seed, ref, progress):
    w = max(1, population // 8)
    p = population // w
    gens = budget // (w * p * len(seeds))
    fn = _counting(op.simulator_objective(sc, space, seeds), progress, "cmaes generation",
                   gens, len(seeds))
    cfg = op.CMAESConfig(n_weights=w, population_size=p, generations=gens, seed=seed)
    res = op.run_cmaes(fn, space.n_free, cfg, ref)
    return [("cmaes", res.archive)], {"generations": gens, "n_weights": w,
                                       "population_per_weight": p}


def _run_random(sc, space, seeds, budget, population, seed, ref, progress):
    batches = budget // (population * len(seeds))
    fn = _counting(op.simulator_objective(sc, space, seeds), progress, "random batch",
                   batches - 1, len(seeds))
    key = jax.random.key(seed)
    archive = op.Archive()
    for b in range(batches):
        key, sub = jax.random.split(key)
        z = op.sample(space, sub, population)
        objs, n_failed = fn(z)
        archive = archive.append(np.asarray(z), np.asarray(objs),
                                 {"n_failed": np.asarray(n_failed),
                                  "generation": np.full(population, b)})
    return [("random", archive)], {"batches": batches}


def _gradient_loop(sc, space, seeds, z0, steps, seed, progress, phase, base_objs=None):
    """``steps`` masked Adam steps of ``W`` Chebyshev scalarisations; every evaluation kept.

    The ideal and nadir are recomputed before every step from everything evaluated so far,
    including ``base_objs`` (the objectives of an earlier phase, e.g. the NSGA-II archive).
    """
    w = z0.shape[0]
    cfg = op.GradientConfig(n_weights=w, steps=steps, learning_rate=POLISH_LR, seed=seed)
    state = gr.init(space, jax.random.key(seed), cfg, z0)
    archive = op.Archive()
    if base_objs is None:  # a cold start: a forward evaluation of the initial points first
        objs, n_failed = op.simulator_objective(sc, space, seeds)(state.z)
        archive = archive.append(np.asarray(state.z), np.asarray(objs),
                                 {"n_failed": np.asarray(n_failed),
                                  "generation": np.full(w, -1)})
        progress.tick(phase, 0, steps, w * len(seeds))
    base = np.zeros((0, 2)) if base_objs is None else np.asarray(base_objs)
    for k in range(steps):
        seen = base if archive.objectives is None else np.concatenate([base, archive.objectives])
        ideal, nadir = op.ideal_nadir(seen)
        state = state._replace(ideal=jnp.asarray(ideal, state.z.dtype),
                               nadir=jnp.asarray(nadir, state.z.dtype))
        state, info = gr.step(state, sc, space, seeds, cfg)
        info = jax.block_until_ready(info)
        archive = archive.append(np.asarray(info["z"]), np.asarray(info["objectives"]),
                                 {"n_failed": np.asarray(info["n_failed"]),
                                  "generation": np.full(w, k)})
        progress.tick(phase, k + 1, steps, w * len(seeds))
    return archive


def _run_gradient(sc, space, seeds, budget, population, seed, ref, progress):
    w = max(2, population // 4)
    steps = budget // (w * len(seeds)) - 1  # the first batch is a forward evaluation
    z0 = op.sample(space, jax.random.key(seed), w)
    archive = _gradient_loop(sc, space, seeds, z0, steps, seed, progress, "gradient step")
    return [("gradient", archive)], {"steps": steps, "n_weights": w}


def _spread(front_objs: np.ndarray, n: int) -> np.ndarray:
    """Indices of up to ``n`` front points spread along it, highest RMSE (lowest TV) first."""
    order = np.argsort(-front_objs[:, 0], kind="stable")
    if order.size <= n:
        return order
    pick = np.unique(np.round(np.linspace(0, order.size - 1, n)).astype(int))
    return order[pick]


def _run_hybrid(sc, space, seeds, budget, population, seed, ref, progress):
    polish = int(budget * POLISH_SHARE)
    evo_budget = max(budget - polish, population * len(seeds))
    phases, info = _run_nsga2(sc, space, seeds, evo_budget, population, seed, ref, progress)
    evo = phases[0][1]
    mask = evo.front_mask()
    front_z, front_f = evo.params[mask], evo.objectives[mask]
    left = budget - evo.size * len(seeds)
    w = min(POLISH_POINTS, front_z.shape[0])
    steps = left // (w * len(seeds)) if w else 0
    info = dict(info, polish_points=w, polish_steps=steps)
    if steps < 1:
        info["polish"] = (f"skipped: {left} flights left after NSGA-II do not pay for one step "
                          f"of {w} points x {len(seeds)} seeds")
        return phases, info
    idx = _spread(front_f, w)
    archive = _gradient_loop(sc, space, seeds, jnp.asarray(front_z[idx]), steps, seed,
                             progress, "polish step", base_objs=evo.objectives)
    info["polish"] = (f"{steps} Adam steps (lr {POLISH_LR} in z) of {len(idx)} front points, "
                      "one augmented Chebyshev scalarisation each")
    return phases + [("polish", archive)], info


def _pad_rows(a: np.ndarray, size: int) -> np.ndarray:
    """``a`` with its last row repeated up to ``size`` rows (one compiled batch shape)."""
    return np.concatenate([a, np.repeat(a[-1:], size - a.shape[0], axis=0)])


def _pymoo():
    try:
        from pymoo.algorithms.moo.nsga2 import NSGA2
        from pymoo.core.problem import Problem
        from pymoo.optimize import minimize
    except ImportError as err:  # an optional dependency, for the comparison only
        raise ValueError("method='pymoo-nsga2' needs pymoo: pip install -e '.[compare]'"
                         ) from err
    return NSGA2, Problem, minimize


def _run_pymoo_nsga2(sc, space, seeds, budget, population, seed, ref, progress):
    """pymoo's NSGA-II (its defaults: random sampling, binary tournament, SBX eta 15 with
    probability 0.9, polynomial mutation eta 20, duplicates eliminated) over the same unit box,
    decoded by the same ``unit_to_z`` and flown by the same batched evaluator as ``'nsga2'``.
    A flight that fails is a violated constraint (pymoo's ``G = n_failed > 0``). Batches
    smaller than ``population`` (after duplicate elimination) are padded so that one compiled
    simulation serves every call; the padding is neither counted nor archived."""
    nsga2_cls, problem_cls, minimize = _pymoo()
    gens = budget // (population * len(seeds)) - 1
    objective = op.simulator_objective(sc, space, seeds)
    state = {"archive": op.Archive(), "it": 0}

    def evaluate_batch(u):
        u = np.asarray(u, np.float32)
        n = u.shape[0]
        objs, n_failed = [], []
        for lo in range(0, n, population):  # pymoo asks for at most one population at a time
            part = u[lo:lo + population]
            z = op.unit_to_z(jnp.asarray(_pad_rows(part, population)))
            o, f = jax.block_until_ready(objective(z))
            k = part.shape[0]
            objs.append(np.asarray(o)[:k])
            n_failed.append(np.asarray(f)[:k])
            state["archive"] = state["archive"].append(
                np.asarray(z)[:k], objs[-1], {"n_failed": n_failed[-1],
                                              "generation": np.full(k, state["it"])})
        progress.tick("pymoo-nsga2 generation", state["it"], gens, n * len(seeds))
        state["it"] += 1
        return np.concatenate(objs), np.concatenate(n_failed)

    class _Problem(problem_cls):
        def __init__(self):
            super().__init__(n_var=space.n_free, n_obj=2, n_ieq_constr=1, xl=0.0, xu=1.0)

        def _evaluate(self, x, out, *args, **kwargs):
            objs, n_failed = evaluate_batch(x)
            finite = np.all(np.isfinite(objs), axis=1)
            out["F"] = np.where(finite[:, None], objs, 1e9)  # pymoo ranks by G first
            out["G"] = n_failed.astype(np.float64)[:, None]

    minimize(_Problem(), nsga2_cls(pop_size=population), ("n_gen", gens + 1), seed=seed,
             verbose=False)
    return [("pymoo-nsga2", state["archive"])], {"generations": gens}


_DRIVERS = {"nsga2": _run_nsga2, "sms-emoa": _run_sms_emoa, "cmaes": _run_cmaes,
            "random": _run_random, "gradient": _run_gradient, "hybrid": _run_hybrid,
            "pymoo-nsga2": _run_pymoo_nsga2}


def warm_up(sc, space, seeds, population: int, methods=METHODS) -> float:
    """Compile every batch shape that the drivers of ``methods`` fly (so that timed runs
    measure search, not compilation): forward batches of ``population`` points (NSGA-II,
    random, CMA-ES, pymoo, hybrid) and of the gradient method's weights, gradients of those
    weights and of the hybrid's polish points. Returns the seconds it took."""
    t0 = time.perf_counter()
    w_grad = max(2, population // 4)
    key = jax.random.key(0)
    fly = op.simulator_objective(sc, space, seeds)  # the drivers' own call
    forward = {population} if set(methods) - {"gradient"} else set()
    grads = {w_grad} if "gradient" in methods else set()
    forward |= grads  # the gradient method starts with a forward evaluation of its points
    if "hybrid" in methods:
        grads.add(POLISH_POINTS)
    for n in sorted(forward):
        jax.block_until_ready(fly(op.sample(space, key, n)))

    def synthetic(z):  # the generation pieces of NSGA-II and CMA-ES, without flights
        z = np.asarray(z)
        return np.stack([np.sum(z**2, -1), np.sum((z - 1) ** 2, -1)], -1), \
            np.zeros(z.shape[:-1], np.int32)

    survivals = {"nsga2": "crowding", "hybrid": "crowding", "sms-emoa": "hypervolume"}
    for survival in sorted({survivals[m] for m in methods if m in survivals}):
        op.run_nsga2(synthetic, space.n_free, op.NSGA2Config(
            population_size=population, generations=2, survival=survival), (1e9, 1e9))
    w = max(1, population // 8)
    op.run_cmaes(synthetic, space.n_free, op.CMAESConfig(
        n_weights=w, population_size=population // w, generations=2), (1e9, 1e9))
    for w in sorted(grads):
        z = op.sample(space, key, w)
        cfg = op.GradientConfig(n_weights=w, steps=1)
        state = gr.init(space, key, cfg, z)
        jax.block_until_ready(gr.step(state, sc, space, seeds, cfg)[1])
    return time.perf_counter() - t0


# --- evaluation, selection and outputs --------------------------------------------------------

def _combine(phases) -> tuple[op.Archive, list[str]]:
    """One archive of every phase, one batch per generation/step, with the phase per row."""
    out, names = op.Archive(), []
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


class Outcome(NamedTuple):
    """One optimisation run and its front flown on the held-out seeds."""

    archive: op.Archive  # every evaluation of every phase (optimisation seeds)
    phase_names: list  # phase index of archive.info['phase'] -> name
    info: dict  # the driver's details (generations, steps, ...)
    opt_wall: float  # seconds of the optimisation (held-out evaluation excluded)
    ref: np.ndarray  # the hypervolume reference point used
    hv: np.ndarray  # hypervolume history of the archive front, optimisation seeds
    front: op.Archive  # the archive front, one row per point, by increasing RMSE
    eval_objs: np.ndarray  # (n, 2) float64 objectives of the front on the held-out seeds
    eval_failed: np.ndarray  # (n,) failed held-out flights per point
    eval_mask: np.ndarray  # (n,) bool: on the front of the held-out objectives
    hv_eval: float  # hypervolume of that held-out front


def paper_reference(sc, seeds_eval):
    """The paper's 11 configurations on the held-out seeds: ``(objectives (11, 2) float64,
    n_failed (11,), reference point (2,) or None when no configuration flew finite)``."""
    m = fj.simulate(sc, paper_controllers(), seeds_eval)
    paper_objs, paper_failed = (np.asarray(a) for a in op.objectives_from_metrics(m))
    paper_objs = paper_objs.astype(np.float64)
    finite = np.all(np.isfinite(paper_objs), axis=1)
    ref = _reference_point(paper_objs, np.zeros((0, 2))) if finite.any() else None
    return paper_objs, paper_failed, ref


def dominance_of(front_objs, paper_objs) -> dict:
    """Per paper configuration: is it strictly dominated (both objectives lower) by a point
    of ``front_objs``, and is it Pareto-dominated (no worse in both, better in one)? A
    configuration that failed (inf) counts as dominated."""
    fe = np.asarray(front_objs)
    out = {}
    for label, p in zip(CONTROLLERS, paper_objs, strict=True):
        if not np.all(np.isfinite(p)):
            out[label] = {"strictly": True, "pareto": True}
            continue
        strict = bool(np.any(np.all(fe < p, axis=1)))
        weak = bool(np.any(np.all(fe <= p, axis=1) & np.any(fe < p, axis=1)))
        out[label] = {"strictly": strict, "pareto": weak}
    return out


EVAL_BUCKET = 64  # held-out evaluations are padded to a multiple of this many points


def evaluate_bucketed(sc, space, z, seeds):
    """:func:`optimise.evaluate` of ``z (n, n_free)`` padded to a multiple of ``EVAL_BUCKET``
    points (repeating the last), so that fronts of different sizes share compiled programs."""
    z = np.asarray(z, np.float32)
    n = z.shape[0]
    objs, n_failed = op.evaluate(sc, space, jnp.asarray(_pad_rows(z, -(-n // EVAL_BUCKET)
                                                                  * EVAL_BUCKET)), seeds)
    return np.asarray(objs, np.float64)[:n], np.asarray(n_failed)[:n]


def optimise_and_evaluate(sc, space, seeds_opt, seeds_eval, method: str, budget: int,
                          population: int, seed: int, ref, progress: Progress) -> Outcome:
    """Run one optimiser (validated options), then fly its front on the held-out seeds.

    ``ref`` is the hypervolume reference point, or None to take it from the archive front.
    """
    t_opt = time.perf_counter()
    placeholder = np.array([1.0, 1000.0]) if ref is None else ref  # drivers' own histories
    phases, driver_info = _DRIVERS[method](sc, space, seeds_opt, budget, population, seed,
                                           placeholder, progress)
    opt_wall = time.perf_counter() - t_opt
    archive, phase_names = _combine(phases)
    if ref is None:
        ref = _reference_point(np.zeros((0, 2)), archive.objectives[archive.front_mask()])
    hv = op.hv_history(archive, ref)
    front = archive.front()
    # One row per point: a re-evaluated point (the polish's first step) appears once.
    _, first = np.unique(np.asarray(front.params), axis=0, return_index=True)
    front = front.select(np.sort(first))
    front = front.select(np.argsort(front.objectives[:, 0], kind="stable"))
    if front.size == 0:
        raise RuntimeError("every evaluation failed: no finite point to report (try a "
                           "smaller box with frozen=...)")
    eval_objs, eval_failed = evaluate_bucketed(sc, space, front.params, seeds_eval)
    eval_mask = op.non_dominated(eval_objs)
    hv_eval = op.hypervolume_2d(eval_objs[eval_mask], ref)
    return Outcome(archive, phase_names, driver_info, opt_wall, np.asarray(ref), hv, front,
                   eval_objs, eval_failed, eval_mask, hv_eval)


def _gains_table(space, z) -> np.ndarray:
    """``(n, 6)`` float64 parameters in ``PARAM_NAMES`` order of ``z (n, n_free)``."""
    g = op.to_params(space, jnp.asarray(z, jnp.float32))
    return np.stack([np.asarray(getattr(g, k), np.float64) for k in op.PARAM_NAMES], axis=-1)


def _reference_point(paper_objs, fallback_objs) -> np.ndarray:
    for objs in (paper_objs, fallback_objs):
        f = np.asarray(objs, np.float64)
        f = f[np.all(np.isfinite(f), axis=1)]
        if f.shape[0]:
            return HV_SCALE * f.max(axis=0)
    return np.array([1.0, 1000.0])  # nothing finite anywhere: a fixed point (m, TV)


def _csv(header, rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow([f"{v:.6g}" if isinstance(v, float) else v for v in r])
    return buf.getvalue()


def _pareto_figure(path, all_objs, front_opt, front_eval, eval_mask, paper_objs, chosen,
                   title):
    from .plots import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 6.5))
    fin = np.all(np.isfinite(all_objs), axis=1)
    ax.scatter(all_objs[fin, 0], all_objs[fin, 1], s=4, c="0.75", lw=0,
               label=f"all evaluations, optimisation seeds ({fin.sum()})")
    o = np.argsort(front_opt[:, 0])
    ax.plot(front_opt[o, 0], front_opt[o, 1], "-o", c="C0", ms=3, lw=1,
            label="front, optimisation seeds")
    fe = front_eval[eval_mask]
    o = np.argsort(fe[:, 0])
    ax.plot(fe[o, 0], fe[o, 1], "-s", c="C3", ms=4, lw=1.4, label="front, held-out seeds")
    pf = np.all(np.isfinite(paper_objs), axis=1)
    ax.scatter(paper_objs[pf, 0], paper_objs[pf, 1], marker="^", s=45, c="k", zorder=5,
               label="paper's configurations, held-out seeds")
    labels: dict = {}  # configurations flying identically (PID and T1-FPID) share a label
    for label, (x, y) in zip(CONTROLLERS, paper_objs, strict=True):
        if np.isfinite(x) and np.isfinite(y):
            labels.setdefault((f"{x:.4g}", f"{y:.4g}"), []).append((label, x, y))
    for group in labels.values():
        _, x, y = group[0]
        ax.annotate(" = ".join(g[0] for g in group), (x, y), textcoords="offset points",
                    xytext=(4, 4), fontsize=8)
    for name, (x, y) in chosen.items():
        if np.isfinite(x) and np.isfinite(y):
            ax.scatter([x], [y], marker="*", s=160, c="C2", zorder=6, edgecolors="k", lw=0.5)
            ax.annotate(name, (x, y), textcoords="offset points", xytext=(6, -12), fontsize=8,
                        color="C2")
    focus = np.concatenate([front_opt, fe, paper_objs[pf]])
    focus = focus[np.all(np.isfinite(focus), axis=1)]
    focus = focus[np.all(focus > 0, axis=1)]
    if focus.shape[0]:  # log axes around the fronts and the paper's points
        lo, hi = focus.min(axis=0), focus.max(axis=0)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(lo[0] / 1.1, hi[0] * 1.4)
        ax.set_ylim(lo[1] / 1.2, hi[1] * 1.6)
    ax.set(xlabel="RMSE [m] (eq. 10), mean over seeds", ylabel="TV (eq. 11), mean over seeds",
           title=title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    write_png_atomic(path, fig)
    plt.close(fig)
    return path


def _hv_figure(path, hv, flights, phases, ref, hv_paper, hv_eval):
    from .plots import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(flights, hv, "-o", ms=2.5, label="archive front, optimisation seeds")
    for p in np.unique(phases)[1:]:
        ax.axvline(flights[np.argmax(phases == p)], c="0.5", ls=":", lw=1)
    ax.axhline(hv_paper, c="k", ls="--", lw=1, label="paper's 11 configurations, held-out")
    ax.axhline(hv_eval, c="C3", ls="--", lw=1, label="front, held-out seeds")
    ax.set(xlabel="simulated flights", ylabel="hypervolume [m x TV]",
           title=f"Hypervolume per iteration, reference point (RMSE {ref[0]:.4g} m, "
           f"TV {ref[1]:.4g})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    write_png_atomic(path, fig)
    plt.close(fig)
    return path


def _yaml(chosen: dict, header: str) -> str:
    lines = [f"# {line}" for line in header.splitlines()]
    for name, params in chosen.items():
        lines.append(f"{name}:")
        lines += [f"  {k}: {v:.6g}" for k, v in params.items()]
    return "\n".join(lines) + "\n"


def run(out_dir: Path, budget: int | None = None, method: str = DEFAULT_METHOD, opt_seeds: int = 4,
        eval_seeds: int = 10, seconds: float | None = None,
        frozen: Mapping[str, float] | None = None, calibration: Path | None = None,
        seed: int = 0, progress: bool = True, population: int | None = None,
        trajectory: str = "paper", waypoints: Path | None = None, wind: bool = True) -> dict:
    """Optimise the RMSE/TV trade-off, evaluate the front on held-out seeds, write the results.

    Args:
      out_dir: output folder (created).
      budget: simulated flights for the optimisation (default ``DEFAULT_BUDGET[method]``).
      method: one of ``METHODS`` (see the module docstring).
      opt_seeds: wind seeds ``0 .. opt_seeds - 1`` of the optimisation, in [1, 1000].
      eval_seeds: held-out seeds ``1000 .. 1000 + eval_seeds - 1``, in [1, 1000].
      seconds: fly only the first ``seconds`` of the 80 s trajectory, in [0.08, 80].
      frozen: parameters held fixed, ``{name: value}`` (names in ``optimise.PARAM_NAMES``,
        values in their bounds: gains [0, 10], alphas [0.01, 0.99]).
      calibration: calibration JSON (default ``results/paper/calibration.json``, used if it
        exists; a path that does not exist means the uncalibrated simulator).
      seed: seed of the optimiser.
      progress: print one line per generation/iteration to stderr.
      population: NSGA-II/random batch size, CMA-ES and gradient weights derived from it
        (an even integer in [4, 4096], default 64).
      trajectory: the reference, one of ``sims.fly.TRAJECTORIES`` (default ``'paper'``).
      waypoints: a waypoint CSV file (x, y, z, hold seconds); overrides ``trajectory``.
      wind: the paper-like wind (default) or calm air (the seeds then vary the sensor noise
        only). The paper's eleven configurations are flown on the same scenario.

    Returns:
      The summary (also written to ``summary.json``).

    Writes:
      ``front.csv`` (one row per non-dominated point on the optimisation seeds: parameters,
      Remark 2's curve class of each alpha, mean RMSE and TV on the optimisation and the
      held-out seeds, held-out failures, whether it is on the held-out front),
      ``archive.csv`` (every evaluation), ``pareto.png``, ``hv_history.png``,
      ``controllers.yaml``/``controllers.json`` (knee, lowest RMSE and lowest TV points of the
      optimisation front, ranked on the optimisation seeds among the points with no failed
      held-out flight; keys ``k_p, k_i, k_d, alpha_p, alpha_i, alpha_d`` as in the
      authors' ROS dynamic_reconfigure) and ``summary.json``.

    Raises:
      ValueError: on a bad option (the message names it and its allowed range), before any
        flight.
    """
    if not isinstance(wind, bool):
        raise ValueError(f"wind={wind!r} must be True or False")
    reference = pareto_reference(trajectory, waypoints)
    budget, opt_seeds, eval_seeds, population, space = validate(
        budget, method, opt_seeds, eval_seeds, seconds, frozen, population, reference)
    seed = check_int("seed", seed, 0)
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    calib_path = Path(calibration) if calibration is not None else DEFAULT_CALIBRATION
    calib = load_calibration(calib_path)
    sc = pareto_scenario(calib, seconds, reference, wind)
    seeds_opt = jnp.arange(opt_seeds)
    seeds_eval = jnp.arange(EVAL_SEED_BASE, EVAL_SEED_BASE + eval_seeds)
    prog = Progress(progress, budget)

    # The paper's eleven configurations on the held-out seeds first: they set the reference.
    paper_objs, paper_failed, ref = paper_reference(sc, seeds_eval)

    out = optimise_and_evaluate(sc, space, seeds_opt, seeds_eval, method, budget, population,
                                seed, ref, prog)
    archive, phase_names, front, ref = out.archive, out.phase_names, out.front, out.ref
    eval_objs, eval_failed, eval_mask = out.eval_objs, out.eval_failed, out.eval_mask
    hv, hv_eval, opt_wall, driver_info = out.hv, out.hv_eval, out.opt_wall, out.info
    flights_used = archive.size * opt_seeds
    hv_paper = op.hypervolume_2d(paper_objs, ref)
    dominance = dominance_of(eval_objs[eval_mask], paper_objs)

    # Three chosen points, ranked on the optimisation seeds only, among the front points that
    # flew every held-out seed without failing (a controller for the vehicle must not crash).
    gains_front = _gains_table(space, front.params)
    f_opt = front.objectives
    ok = np.flatnonzero(eval_failed == 0)
    ok = ok if ok.size else np.arange(front.size)
    f_ok = f_opt[ok]
    picks = {"knee": int(ok[op.knee_point(f_ok)]), "lowest_rmse": int(ok[np.argmin(f_ok[:, 0])]),
             "lowest_tv": int(ok[np.argmin(f_ok[:, 1])])}
    chosen = {name: {k: float(gains_front[i, j]) for j, k in enumerate(op.PARAM_NAMES)}
              for name, i in picks.items()}
    chosen_metrics = {name: {"row_in_front_csv": i, "rmse_opt": float(f_opt[i, 0]),
                             "tv_opt": float(f_opt[i, 1]), "rmse_eval": float(eval_objs[i, 0]),
                             "tv_eval": float(eval_objs[i, 1]),
                             "n_failed_eval": int(eval_failed[i])}
                      for name, i in picks.items()}

    # front.csv and archive.csv
    classes = [curve_class(gains_front[:, j]) for j in (3, 4, 5)]
    header = list(op.PARAM_NAMES) + ["class_p", "class_i", "class_d", "rmse_opt", "tv_opt",
                                     "rmse_eval", "tv_eval", "n_failed", "heldout_front",
                                     "phase", "iteration"]
    rows = [[*map(float, gains_front[i]), classes[0][i], classes[1][i], classes[2][i],
             float(f_opt[i, 0]), float(f_opt[i, 1]), float(eval_objs[i, 0]),
             float(eval_objs[i, 1]), int(eval_failed[i]), int(eval_mask[i]),
             phase_names[int(front.info["phase"][i])], int(front.batch[i])]
            for i in range(front.size)]
    write_text_atomic(out_dir / "front.csv", _csv(header, rows))
    gains_all = _gains_table(space, archive.params)
    header = ["iteration", "phase", "generation"] + list(op.PARAM_NAMES) + ["rmse", "tv",
                                                                           "n_failed"]
    rows = [[int(archive.batch[i]), phase_names[int(archive.info["phase"][i])],
             int(archive.info["generation"][i]), *map(float, gains_all[i]),
             float(archive.objectives[i, 0]), float(archive.objectives[i, 1]),
             int(archive.info["n_failed"][i])] for i in range(archive.size)]
    write_text_atomic(out_dir / "archive.csv", _csv(header, rows))

    # controllers.yaml / controllers.json
    note = (f"fpid pareto ({method}, budget {budget} flights, {opt_seeds} optimisation seeds): "
            "three points of the optimisation front\n(knee, lowest RMSE, lowest TV, among those "
            "with no failed held-out flight); keys as in the\nauthors' ROS "
            "dynamic_reconfigure; k_e = k_de = 0.5.")
    write_text_atomic(out_dir / "controllers.yaml", _yaml(chosen, note))
    write_json_atomic(out_dir / "controllers.json", chosen)

    # figures
    where = (f"{Path(waypoints).name}" if waypoints is not None else
             "paper's" if trajectory == "paper" else trajectory)
    title = (f"RMSE against TV, {where} trajectory, {'wind' if wind else 'calm'} "
             f"({sc.duration:g} s), {method}, {flights_used} flights")
    _pareto_figure(out_dir / "pareto.png", archive.objectives, f_opt, eval_objs, eval_mask,
                   paper_objs, {k: tuple(eval_objs[i]) for k, i in picks.items()}, title)
    per_batch = np.bincount(archive.batch, minlength=archive.n_batches) * opt_seeds
    batch_phase = np.array([archive.info["phase"][np.argmax(archive.batch == b)]
                            for b in range(archive.n_batches)])
    _hv_figure(out_dir / "hv_history.png", hv, np.cumsum(per_batch), batch_phase, ref,
               hv_paper, hv_eval)

    wall = time.perf_counter() - t_start
    summary = {
        "command": "fpid pareto", "method": method, "budget": budget,
        "flights_used": int(flights_used), "population": population, **driver_info,
        "opt_seeds": [int(s) for s in seeds_opt], "eval_seeds": [int(s) for s in seeds_eval],
        "trajectory": str(waypoints) if waypoints is not None else trajectory,
        "wind": wind, "seconds": float(sc.duration),
        "frozen": dict(space.frozen), "calibration": calib,
        "calibration_file": str(calib_path) if calib else None,
        "objectives": "mean over seeds of RMSE (eq. 10, m) and TV (eq. 11)",
        "hv_reference": {"rmse": float(ref[0]), "tv": float(ref[1]),
                         "rule": f"{HV_SCALE} x the worst finite objective of the paper's 11 "
                                 "configurations on the held-out seeds"},
        "hv_history_final": float(hv[-1]) if hv.size else 0.0,
        "hv_heldout_front": hv_eval, "hv_paper": hv_paper,
        "hv_ratio_heldout_over_paper": hv_eval / hv_paper if hv_paper > 0 else math.inf,
        "n_front_opt": int(front.size), "n_front_heldout": int(eval_mask.sum()),
        "paper": {label: {"rmse": float(p[0]), "tv": float(p[1]), "n_failed": int(nf)}
                  for label, p, nf in zip(CONTROLLERS, paper_objs, paper_failed, strict=True)},
        "heldout_front_dominates": dominance,
        "heldout_front_strictly_dominates_all": all(d["strictly"] for d in dominance.values()),
        "chosen": chosen_metrics,
        "chosen_rule": "knee, lowest RMSE and lowest TV of the optimisation-seed objectives, "
                       "among the front points with no failed held-out flight",
        "optimisation_wall_s": round(opt_wall, 1), "wall_s": round(wall, 1),
    }
    write_json_atomic(out_dir / "summary.json", summary)
    if progress:
        n_dom = sum(d["strictly"] for d in dominance.values())
        print(f"[fpid pareto] {flights_used} flights in {opt_wall:.1f} s; held-out front "
              f"hypervolume {hv_eval:.4g} against the paper's {hv_paper:.4g}; strictly "
              f"dominates {n_dom}/11 paper configurations; wall {wall:.1f} s; wrote {out_dir}",
              file=sys.stderr)
    return summary
