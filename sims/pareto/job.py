"""``fpid pareto``: the job that ties the search, the held-out flights and the files."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import optimise as op
from fpid_jax.controllers import PAPER_CELLS
from fpid_jax.fuzzy import curve_class

from ..files import write_json_atomic, write_text_atomic
from ..inputs import calibration_label, check_out, check_seed, resolve_calibration
from ..progress import Progress
from .outputs import csv_text, gains_table, hv_figure, pareto_figure, yaml_text
from .search import HV_SCALE, dominance_of, optimise_and_evaluate, paper_reference
from .setup import (
    DEFAULT_CALIBRATION,
    EVAL_SEED_BASE,
    pareto_reference,
    pareto_scenario,
    validate,
)

__all__ = ["progress_report", "run"]

CHOSEN = ("knee", "lowest_rmse", "lowest_tv")


def progress_report(progress: Progress):
    """The drivers' ``report`` callback feeding ``progress`` (flights, and the phase)."""
    def report(phase: str, iteration: int, total: int, flights: int) -> None:
        progress.update(flights, at=f"{phase} {iteration}/{total}")
    return report


def run(out_dir: Path, budget: int | None = None, method: str = op.DEFAULT_METHOD,
        opt_seeds: int = 4, eval_seeds: int = 10, seconds: float | None = None,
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
      calibration: calibration JSON (default: the one shipped in the package),
        or ``'none'`` for the literature values; a named file must exist.
      seed: seed of the optimiser.
      progress: a progress bar on stderr (on a terminal) and the closing line.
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
    seed = check_seed("seed", seed)
    out_dir = check_out("out", out_dir)
    t_start = time.perf_counter()
    calib, calib_path = resolve_calibration(calibration, DEFAULT_CALIBRATION)
    sc = pareto_scenario(calib, seconds, reference, wind)
    seeds_opt = jnp.arange(opt_seeds)
    seeds_eval = jnp.arange(EVAL_SEED_BASE, EVAL_SEED_BASE + eval_seeds)
    prog = Progress(budget, "fpid pareto", enabled=progress)

    # The paper's eleven configurations on the held-out seeds first: they set the reference.
    paper_objs, paper_failed, ref = paper_reference(sc, seeds_eval)

    out = optimise_and_evaluate(sc, space, seeds_opt, seeds_eval, method, budget, population,
                                seed, ref, progress_report(prog))
    prog.close()
    archive, phase_names, front, ref = out.archive, out.phase_names, out.front, out.ref
    eval_objs, eval_failed, eval_mask = out.eval_objs, out.eval_failed, out.eval_mask
    hv, hv_eval, opt_wall, driver_info = out.hv, out.hv_eval, out.opt_wall, out.info
    flights_used = archive.size * opt_seeds
    hv_paper = op.hypervolume_2d(paper_objs, ref)
    dominance = dominance_of(eval_objs[eval_mask], paper_objs)

    # Three chosen points, ranked on the optimisation seeds only, among the front points that
    # flew every held-out seed without failing (a controller for the vehicle must not crash).
    gains_front = gains_table(space, front.params)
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
    write_text_atomic(out_dir / "front.csv", csv_text(header, rows))
    gains_all = gains_table(space, archive.params)
    header = ["iteration", "phase", "generation"] + list(op.PARAM_NAMES) + ["rmse", "tv",
                                                                           "n_failed"]
    rows = [[int(archive.batch[i]), phase_names[int(archive.info["phase"][i])],
             int(archive.info["generation"][i]), *map(float, gains_all[i]),
             float(archive.objectives[i, 0]), float(archive.objectives[i, 1]),
             int(archive.info["n_failed"][i])] for i in range(archive.size)]
    write_text_atomic(out_dir / "archive.csv", csv_text(header, rows))

    # controllers.yaml / controllers.json
    note = (f"fpid pareto ({method}, budget {budget} flights, {opt_seeds} optimisation seeds): "
            "three points of the optimisation front\n(knee, lowest RMSE, lowest TV, among those "
            "with no failed held-out flight); keys as in the\nauthors' ROS "
            "dynamic_reconfigure; k_e = k_de = 0.5.")
    write_text_atomic(out_dir / "controllers.yaml", yaml_text(chosen, note))
    write_json_atomic(out_dir / "controllers.json", chosen)

    # figures
    where = (f"{Path(waypoints).name}" if waypoints is not None else
             "paper's" if trajectory == "paper" else trajectory)
    title = (f"RMSE against TV, {where} trajectory, {'wind' if wind else 'calm'} "
             f"({sc.duration:g} s), {method}, {flights_used} flights")
    pareto_figure(out_dir / "pareto.png", archive.objectives, f_opt, eval_objs, eval_mask,
                   paper_objs, {k: tuple(eval_objs[i]) for k, i in picks.items()}, title)
    per_batch = np.bincount(archive.batch, minlength=archive.n_batches) * opt_seeds
    batch_phase = np.array([archive.info["phase"][np.argmax(archive.batch == b)]
                            for b in range(archive.n_batches)])
    hv_figure(out_dir / "hv_history.png", hv, np.cumsum(per_batch), batch_phase, ref,
               hv_paper, hv_eval)

    wall = time.perf_counter() - t_start
    summary = {
        "command": "fpid pareto", "method": method, "budget": budget,
        "flights_used": int(flights_used), "population": population, **driver_info,
        "opt_seeds": [int(s) for s in seeds_opt], "eval_seeds": [int(s) for s in seeds_eval],
        "trajectory": str(waypoints) if waypoints is not None else trajectory,
        "wind": wind, "seconds": float(sc.duration),
        "frozen": dict(space.frozen), "calibration": calib,
        "calibration_file": calibration_label(calib_path),
        "objectives": "mean over seeds of RMSE (eq. 10, m) and TV (eq. 11)",
        "hv_reference": {"rmse": float(ref[0]), "tv": float(ref[1]),
                         "rule": f"{HV_SCALE} x the worst finite objective of the paper's 11 "
                                 "configurations on the held-out seeds"},
        "hv_history_final": float(hv[-1]) if hv.size else 0.0,
        "hv_heldout_front": hv_eval, "hv_paper": hv_paper,
        "hv_ratio_heldout_over_paper": hv_eval / hv_paper if hv_paper > 0 else math.inf,
        "n_front_opt": int(front.size), "n_front_heldout": int(eval_mask.sum()),
        "paper": {label: {"rmse": float(p[0]), "tv": float(p[1]), "n_failed": int(nf)}
                  for label, p, nf in zip(PAPER_CELLS, paper_objs, paper_failed, strict=True)},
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
